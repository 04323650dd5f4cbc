# expect: tasks[0].motion.waypoints: expected at least 1 item, got 0
robot: ur5
tasks:
  - type: frame
    frame: tool0
    motion: {type: waypoints, waypoints: []}
