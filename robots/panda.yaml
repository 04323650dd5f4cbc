description: Franka Emika Panda, 7-DoF arm; the gripper fingers are locked (nv = 7).
source:
  example_robot_data: panda
locked_joints: [panda_finger_joint1, panda_finger_joint2]
frames:
  end_effector: panda_hand
  tcp: panda_hand_tcp
postures:
  ready: {}   # the SRDF "default" posture
  elbow_high: {panda_joint2: -0.3, panda_joint4: -1.8}
default_posture: ready
