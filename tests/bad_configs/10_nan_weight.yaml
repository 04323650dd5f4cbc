# expect: tasks[0].weight: expected a finite number, got nan
robot: ur5
tasks:
  - {type: posture, weight: .nan}
