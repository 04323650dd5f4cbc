# TALOS with strict priorities: feet and CoM first, then both hands, then the posture.
# The hands reach what they can without moving the feet.
robot: talos
duration: 10.0
solver:
  type: hierarchical
  backend: daqp
tasks:
  - {type: frame, name: left_foot, frame: left_sole_link, priority: 0}
  - {type: frame, name: right_foot, frame: right_sole_link, priority: 0}
  - {type: com, weight: [1, 1, 0], priority: 0}   # x-y over the feet; height free
  - type: frame
    name: left_hand
    frame: gripper_left_base_link
    orientation_weight: 0.1
    gain: 0.004   # small steps: the feet drift by the square of the step (second order)
    priority: 1
    target: {relative: true, position: [0.20, 0.05, 0.15]}
  - type: frame
    name: right_hand
    frame: gripper_right_base_link
    orientation_weight: 0.1
    gain: 0.004   # small steps: the feet drift by the square of the step (second order)
    priority: 1
    target: {relative: true, position: [0.20, -0.05, -0.10]}
  - {type: posture, weight: 1.0, gain: 0.01, priority: 2}
