# expect: tasks[0].target: an alignment target is a cosine in [-1, 1], got 2.0
robot: ur5
tasks:
  - {type: alignment, frame: tool0, target: {value: 2}}
