# expect: tasks[0].target: a quaternion needs 4 finite numbers
robot: ur5
tasks:
  - type: frame
    frame: tool0
    target: {quat_wxyz: [0, 0, 0, 0]}
