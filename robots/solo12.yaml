description: ODRI Solo-12 quadruped, free-flyer base, nv = 18.
source:
  example_robot_data: solo12
frames:
  front_left_foot: FL_FOOT
  front_right_foot: FR_FOOT
  hind_left_foot: HL_FOOT
  hind_right_foot: HR_FOOT
  base: base_link
postures:
  standing: {}
default_posture: standing
