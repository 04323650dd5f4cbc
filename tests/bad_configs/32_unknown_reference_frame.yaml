# expect: tasks[0]: unknown frame 'tool1'
robot: ur5
tasks:
  - {type: relative_frame, frame: tool0, reference: tool1}
