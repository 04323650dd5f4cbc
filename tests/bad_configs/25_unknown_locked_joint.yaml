# expect: robot: unknown joint 'arm_left_9_joint'
# expect: (locked_joints)
robot: {name: talos, locked_joints: [arm_left_9_joint]}
tasks: [{type: posture}]
