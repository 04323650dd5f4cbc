# expect: solver.type: input should be 'weighted', 'hierarchical' or 'classical'
robot: ur5
tasks: [{type: posture}]
solver: {type: lexicographic}
