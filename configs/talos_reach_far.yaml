# TALOS reaches far forward and down with its left hand, feet held by hard contacts. Nothing
# holds the CoM but the support polygon: the reach pulls the CoM forward until the polygon's
# rows stop it 2 cm inside the feet's footprint; the hand gets as far as balance allows.
robot: talos
duration: 3.0
contacts:
  - {name: left_foot, frame: left_sole_link}
  - {name: right_foot, frame: right_sole_link}
support_polygon: {margin: 0.02}
tasks:
  - type: position
    name: left_hand
    frame: gripper_left_base_link
    target: {relative: true, position: [0.5, 0.0, -0.3]}
    motion: {type: interpolate, duration: 2.0}
  - {type: posture, weight: 1.0e-4}
  - {type: damping, weight: 1.0e-3}   # damps the step where only the polygon rows bind
