# TALOS squats: its CoM goes 15 cm down over 2 s while both feet stay exactly where they are
# (hard surface contacts, not weighted tasks) and the CoM stays over the feet.
robot: talos
duration: 2.5
contacts:
  - {name: left_foot, frame: left_sole_link}     # surface contacts, held where they start
  - {name: right_foot, frame: right_sole_link}
support_polygon: {margin: 0.02}
tasks:
  - type: com
    target: {relative: true, position: [0.0, 0.0, -0.15]}
    motion: {type: interpolate, duration: 2.0}
  - {type: orientation, name: torso, frame: torso_2_link}   # stays upright
  - {type: posture, weight: 1.0e-5}
