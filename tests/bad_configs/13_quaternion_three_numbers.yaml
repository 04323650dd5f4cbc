# expect: tasks[0].target.quat_wxyz: expected 4 numbers, got 3
robot: ur5
tasks:
  - type: frame
    frame: tool0
    target: {quat_wxyz: [1, 0, 0]}
