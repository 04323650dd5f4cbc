# expect: initial.joints: unknown joint 'elbow' of robot 'ur5'
# expect: elbow_joint
robot: ur5
initial: {joints: {elbow: 1.0}}
tasks: [{type: posture}]
