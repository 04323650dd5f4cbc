# expect: tasks: task names must be unique; repeated: tool0
robot: ur5
tasks:
  - {type: frame, frame: tool0}
  - {type: position, frame: tool0}
