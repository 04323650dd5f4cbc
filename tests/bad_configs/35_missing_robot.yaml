# expect: robot: field required
tasks: [{type: posture}]
