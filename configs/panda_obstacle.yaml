# Panda reaches for a point 25 cm ahead of its hand, just behind a wall: the hand stops at
# the safety distance from the wall instead of going through it (velocity-damper rows on
# every pair within the influence distance, distances from Coal on convex hulls).
robot: panda
dt: 0.005
duration: 2.0
tasks:
  - type: frame
    name: hand
    frame: panda_hand
    orientation_weight: 0.1
    gain: 0.2
    target: {relative: true, position: [0.25, 0.0, 0.0]}
  - {type: posture, weight: 1.0e-4}
collisions:
  self: true
  safety_distance: 0.01     # m
  influence_distance: 0.05  # m
  gain: 1.0                 # m/s allowed at the influence distance
  obstacles:
    - {name: wall, type: box, size: [0.04, 0.6, 0.6], position: [0.52, 0.0, 0.55]}
    - {name: table, type: plane, position: [0.0, 0.0, 0.0]}
    - {name: post, type: cylinder, radius: 0.03, length: 0.8, position: [0.0, 0.45, 0.4]}
