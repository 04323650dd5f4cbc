# Unitree G1 takes a step: it shifts its weight over the right foot, lifts the left foot
# 10 cm, puts it down 10 cm ahead, and brings its CoM back between its feet. The feet are hard
# surface contacts with phases; the left one lets go at 1.2 s and holds again, where it
# landed, from 2.4 s. The CoM stays inside the support polygon of the feet that hold.
robot: g1
duration: 3.6
contacts:
  - name: left_foot
    frame: left_foot              # registry role: left_ankle_roll_link
    phases: [{start: 0.0, end: 1.2}, {start: 2.4}]
  - {name: right_foot, frame: right_foot}
support_polygon: {margin: 0.01}
tasks:
  - type: com
    axes: xy
    weight: 10.0
    motion:
      type: waypoints
      relative: true
      waypoints:
        - {position: [0.0, -0.115, 0.0], duration: 1.0}    # over the right foot
        - {position: [0.0, -0.115, 0.0], duration: 1.4}    # stay there while the left swings
        - {position: [0.05, 0.0, 0.0], duration: 1.0}      # back between the feet
  - type: frame
    name: left_swing
    frame: left_ankle_roll_link
    position_weight: 100.0
    orientation_weight: 100.0
    motion:
      type: waypoints
      relative: true
      waypoints:
        - {position: [0.0, 0.0, 0.0], duration: 1.2}       # on the ground (the contact holds)
        - {position: [0.05, 0.0, 0.10], duration: 0.6}     # up 10 cm
        - {position: [0.10, 0.0, 0.0], duration: 0.6}      # down, 10 cm ahead
  - {type: orientation, name: pelvis, frame: pelvis}   # stays upright
  - {type: posture, weight: 1.0e-3}
  - {type: damping, weight: 1.0e-3}
