description: Unitree G1 humanoid, free-flyer base, nv = 35.
source:
  example_robot_data: g1
frames:
  left_foot: left_ankle_roll_link
  right_foot: right_ankle_roll_link
  left_hand: left_rubber_hand
  right_hand: right_rubber_hand
postures:
  # knees bent, arms slightly out: the benchmark start
  stand:
    left_hip_pitch_joint: -0.3
    right_hip_pitch_joint: -0.3
    left_knee_joint: 0.6
    right_knee_joint: 0.6
    left_ankle_pitch_joint: -0.3
    right_ankle_pitch_joint: -0.3
    left_shoulder_pitch_joint: -0.3
    right_shoulder_pitch_joint: -0.3
    left_shoulder_roll_joint: 0.25
    right_shoulder_roll_joint: -0.25
    left_elbow_joint: 0.6
    right_elbow_joint: 0.6
default_posture: stand
# each foot touches the ground with four spheres (radius 5 mm) of its collision model: their
# lowest points, in the ankle roll link's axes, span its support polygon
contact_points:
  left_foot: [[-0.05, 0.025, -0.035], [-0.05, -0.025, -0.035], [0.12, 0.03, -0.035], [0.12, -0.03, -0.035]]
  right_foot: [[-0.05, 0.025, -0.035], [-0.05, -0.025, -0.035], [0.12, 0.03, -0.035], [0.12, -0.03, -0.035]]
