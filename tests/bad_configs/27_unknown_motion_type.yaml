# expect: tasks[0].motion: unknown motion type 'spiral'
robot: ur5
tasks:
  - type: frame
    frame: tool0
    motion: {type: spiral, radius: 0.1}
