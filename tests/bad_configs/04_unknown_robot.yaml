# expect: robot: unknown robot 'pnada': did you mean 'panda'
robot: pnada
tasks: [{type: posture}]
