# expect: :6: tasks[0].target.positon: unknown key
robot: ur5
tasks:
  - type: position
    frame: tool0
    target: {positon: [0.3, 0, 0.3]}
