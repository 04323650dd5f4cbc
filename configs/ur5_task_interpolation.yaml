# Task-space interpolation: the tool's target moves along the straight line (and the
# shortest rotation) from its start pose to the goal in 2 s, and each tick projects it
# through the solver.
robot: ur5
duration: 2.5
tasks:
  - type: frame
    name: tool
    frame: tool0
    gain: 0.3
    target: {relative: true, position: [0.15, -0.10, 0.10], rotation_vector: [0.0, 0.3, 0.0]}
    motion: {type: interpolate, duration: 2.0, profile: minimum_jerk}
  - {type: posture, weight: 1.0e-6}
