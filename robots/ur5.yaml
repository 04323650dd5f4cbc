description: Universal Robots UR5, 6-DoF arm.
source:
  example_robot_data: ur5
frames:
  end_effector: tool0
postures:
  # q = 0 is singular (stretched arm); this elbow-up posture is the benchmark start.
  ready: {shoulder_lift_joint: -1.0, elbow_joint: 1.5, wrist_1_joint: -2.0708, wrist_2_joint: -1.5708}
default_posture: ready
