# expect: tasks[0]: unknown task type 'pose'; valid types: frame
robot: ur5
tasks:
  - {type: pose, frame: tool0}
