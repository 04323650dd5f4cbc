description: PAL TALOS humanoid (reduced model), free-flyer base, nv = 38.
source:
  example_robot_data: talos
frames:
  left_foot: left_sole_link
  right_foot: right_sole_link
  left_hand: gripper_left_base_link
  right_hand: gripper_right_base_link
  head: head_2_link
postures:
  half_sitting: {}
  arms_forward: {arm_left_2_joint: 0.3, arm_right_2_joint: -0.3, arm_left_4_joint: -1.2, arm_right_4_joint: -1.2}
default_posture: half_sitting
