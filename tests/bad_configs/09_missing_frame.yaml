# expect: :4: tasks[0].frame: field required
robot: ur5
tasks:
  - {type: frame, gain: 0.5}
