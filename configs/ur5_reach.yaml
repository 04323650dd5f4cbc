# UR5 moves its tool 15 cm up and 10 cm sideways, orientation kept.
robot: ur5
duration: 2.0
tasks:
  - type: frame
    name: tool
    frame: tool0
    gain: 0.5
    target:
      relative: true
      position: [0.0, 0.10, 0.15]
  - type: posture
    weight: 1.0e-6
