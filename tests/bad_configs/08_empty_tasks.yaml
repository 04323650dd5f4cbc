# expect: :3: tasks: expected at least 1 item, got 0
robot: ur5
tasks: []
