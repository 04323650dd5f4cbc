# expect: tasks[0].target: give one rotation, not quat_wxyz and rpy
robot: ur5
tasks:
  - type: frame
    frame: tool0
    target: {quat_wxyz: [1, 0, 0, 0], rpy: [0, 0, 0.1]}
