# expect: tasks[0].motion: a AlignmentTask target cannot follow a motion
robot: ur5
tasks:
  - type: alignment
    frame: tool0
    motion: {type: interpolate, duration: 1}
