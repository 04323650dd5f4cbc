description: PAL TIAGo mobile manipulator (fixed base here; mobile_base puts it on a planar base), torso lift and 7-DoF arm; the hand's finger joints are locked.
source:
  example_robot_data: tiago
locked_joints: ["hand_*", "wheel_*"]
frames:
  end_effector: hand_palm_link
  grasp: hand_grasping_frame
  head: head_2_link
postures:
  ready: {torso_lift_joint: 0.15, arm_1_joint: 0.2, arm_2_joint: -0.3, arm_4_joint: 1.5}
default_posture: ready
