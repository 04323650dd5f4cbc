description: Kinova Jaco 2 (j2s6s200), 6-DoF arm with three continuous joints (nq 9, nv 6).
source:
  example_robot_data: kinova
frames:
  end_effector: j2s6s200_end_effector
postures:
  # the SRDF's arm_up, with joint 3 turned by 2 pi into its limits [0.33, 5.95] (same pose)
  arm_up: {j2s6s200_joint_3: 4.712388980384690}
default_posture: arm_up
