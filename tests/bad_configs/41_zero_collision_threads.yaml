# expect: collisions.threads: input should be greater than or equal to 1
# expect: :8:
robot: panda
tasks:
  - {type: frame, frame: panda_hand}
collisions:
  self: true
  threads: 0
