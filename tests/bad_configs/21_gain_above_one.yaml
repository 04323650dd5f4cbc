# expect: tasks[0].gain: input should be less than or equal to 1
robot: ur5
tasks:
  - {type: posture, gain: 2}
