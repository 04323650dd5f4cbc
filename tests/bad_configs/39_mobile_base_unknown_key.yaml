# expect: :5: robot.mobile_base.max_speed: unknown key
robot:
  name: tiago
  mobile_base:
    max_speed: 0.5
tasks: [{type: posture}]
