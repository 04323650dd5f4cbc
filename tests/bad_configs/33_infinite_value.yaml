# expect: :4: tasks[0].offset[2]: expected a finite number, got inf
robot: ur5
tasks:
  - {type: position, frame: tool0, offset: [0, 0, .inf]}
