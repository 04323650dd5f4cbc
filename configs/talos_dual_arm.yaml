# TALOS carries a virtual box with both hands: the right hand is held in the left hand's
# frame (relative frame task) while the left hand moves the box up and sideways; the feet
# stay put and the CoM over them.
robot: talos
duration: 3.0
tasks:
  - {type: frame, name: left_foot, frame: left_sole_link, position_weight: 1.0e+4, orientation_weight: 1.0e+4}
  - {type: frame, name: right_foot, frame: right_sole_link, position_weight: 1.0e+4, orientation_weight: 1.0e+4}
  - {type: com, axes: xy, weight: 10}
  - type: relative_frame
    name: box_grip
    frame: gripper_right_base_link
    reference: gripper_left_base_link
    position_weight: 10
    orientation_weight: 1
  - type: frame
    name: box
    frame: gripper_left_base_link
    orientation_weight: 0.1
    gain: 0.2
    motion:
      type: waypoints
      relative: true
      waypoints:
        - {position: [0.05, 0.0, 0.10], duration: 1.2}
        - {position: [0.05, -0.05, 0.10], duration: 1.0}
  - {type: posture, weight: 1.0e-5}
