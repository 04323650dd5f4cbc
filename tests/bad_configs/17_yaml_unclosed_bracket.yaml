# expect: :4: YAML syntax error
robot: ur5
tasks:
  - {type: posture, weight: [1, 2}
dt: 0.01
