# expect: initial.posture: unknown posture 'redy' of robot 'panda'
# expect: ready
robot: panda
initial: {posture: redy}
tasks: [{type: posture}]
