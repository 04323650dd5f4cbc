# Panda reaches a pose 10 cm forward, 10 cm left and 10 cm down of its "ready" pose, with the
# hand turned 0.3 rad about its own z axis.
robot: panda
dt: 0.005
duration: 2.0
tasks:
  - type: frame
    name: hand
    frame: panda_hand
    position_weight: 1.0
    orientation_weight: 1.0
    gain: 0.5
    target:
      relative: true
      position: [0.10, 0.10, -0.10]
      rotation_vector: [0.0, 0.0, 0.3]
  - type: posture
    weight: 1.0e-6
constraints:
  joint_limits: {margin: 0.0}
  velocity_limits: {scale: 1.0}
solver:
  backend: daqp
