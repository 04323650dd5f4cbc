# expect: :3: dt: input should be greater than 0
robot: ur5
dt: -0.005
tasks: [{type: posture}]
