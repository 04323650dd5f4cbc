# expect: tasks[0].motion: unknown motion profile 'cubic'
# expect: minimum_jerk
robot: ur5
tasks:
  - type: frame
    frame: tool0
    target: {relative: true, position: [0.1, 0, 0]}
    motion: {type: interpolate, duration: 1.0, profile: cubic}
