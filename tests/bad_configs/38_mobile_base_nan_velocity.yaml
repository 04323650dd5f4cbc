# expect: :2: robot.mobile_base.max_velocity: expected one finite number > 0 or three (got nan)
robot: {name: tiago, mobile_base: {max_velocity: .nan}}
tasks: [{type: posture}]
