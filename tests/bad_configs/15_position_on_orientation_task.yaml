# expect: tasks[0].target: a OrientationTask target takes rotation, not position
robot: ur5
tasks:
  - type: orientation
    frame: tool0
    target: {position: [0.3, 0, 0.3]}
