# TALOS is told to push its hands through each other and into its torso, feet and CoM held:
# the self-collision rows stop every enabled pair at the safety distance (pairs from the
# shipped SRDF, minus those already closer than the safety distance at half sitting).
robot: talos
dt: 0.005
duration: 3.0
tasks:
  - {type: frame, name: left_foot, frame: left_sole_link, position_weight: 1.0e+5, orientation_weight: 1.0e+5}
  - {type: frame, name: right_foot, frame: right_sole_link, position_weight: 1.0e+5, orientation_weight: 1.0e+5}
  - {type: com, weight: [1, 1, 0.01]}
  - type: frame
    name: left_hand
    frame: gripper_left_base_link
    orientation_weight: 0.0
    gain: 0.1
    target: {relative: true, position: [-0.05, -0.6, 0.05]}
    motion: {type: interpolate, duration: 2.0}
  - type: frame
    name: right_hand
    frame: gripper_right_base_link
    orientation_weight: 0.0
    gain: 0.1
    target: {relative: true, position: [-0.05, 0.6, 0.0]}
    motion: {type: interpolate, duration: 2.0}
  - {type: posture, weight: 1.0e-4}
constraints:
  # at full speed the arms whip round each other and the base swings: 30 % keeps each tick's
  # step small, so the rows' linearisation and the feet's hold both stay accurate
  velocity_limits: {scale: 0.3}
collisions:
  self: true
  safety_distance: 0.01
  influence_distance: 0.05
  gain: 1.0
