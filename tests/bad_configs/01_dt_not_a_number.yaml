# expect: :3: dt: input should be a valid number
robot: ur5
dt: fast
tasks: [{type: posture}]
