# expect: :5: robot.mobile_base.max_velocity[1]: input should be greater than 0
robot:
  name: tiago
  mobile_base:
    max_velocity: [0.5, -0.5, 1.0]
tasks: [{type: posture}]
