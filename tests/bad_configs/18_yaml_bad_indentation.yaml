# expect: YAML syntax error
robot: ur5
tasks:
  - type: posture
     weight: 1
