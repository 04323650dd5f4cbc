# The seeds' joint-space interpolation: converged IK finds the final q for the hand's
# target, then the joints move there on a straight minimum-jerk path in 2 s.
robot: panda
duration: 2.5
joint_interpolation: {duration: 2.0, profile: minimum_jerk}
tasks:
  - type: frame
    name: hand
    frame: panda_hand
    target: {relative: true, position: [0.15, -0.20, 0.10], rpy: [0.0, 0.3, 0.0]}
