# expect: :6: tasks[0].target.position: expected 3 numbers, got 2
robot: ur5
tasks:
  - type: position
    frame: tool0
    target: {position: [0.3, 0.1]}
