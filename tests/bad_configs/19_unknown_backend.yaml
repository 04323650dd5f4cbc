# expect: solver.backend: unknown QP solver 'dapq'
# expect: daqp
robot: ur5
tasks: [{type: posture}]
solver: {backend: dapq}
