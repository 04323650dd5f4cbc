# expect: tasks: field required
robot: ur5
dt: 0.01
