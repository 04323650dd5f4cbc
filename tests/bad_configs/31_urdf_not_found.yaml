# expect: robot: URDF file not found:
# expect: no/such/robot.urdf
robot: {urdf: no/such/robot.urdf}
tasks: [{type: posture}]
