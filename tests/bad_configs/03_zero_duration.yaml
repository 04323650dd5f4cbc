# expect: duration: input should be greater than 0
robot: ur5
duration: 0
tasks: [{type: posture}]
