# expect: tasks[0].priority: input should be greater than or equal to 0
robot: ur5
tasks:
  - {type: posture, priority: -1}
