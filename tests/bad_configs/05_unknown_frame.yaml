# expect: :5: tasks[0]: unknown frame 'panda_hnd'
# expect: panda_hand
robot: panda
tasks:
  - {type: frame, frame: panda_hnd}
