# UR5 tool through three waypoints (offsets from its start pose, world axes) and back,
# minimum-jerk segments; the last one turns the tool 0.4 rad about its own z axis.
robot: ur5
duration: 4.5
tasks:
  - type: frame
    name: tool
    frame: tool0
    gain: 0.3
    motion:
      type: waypoints
      relative: true
      profile: minimum_jerk
      waypoints:
        - {position: [0.10, 0.0, 0.0], duration: 1.0}
        - {position: [0.10, 0.15, 0.05], duration: 1.0, profile: sine}
        - {position: [0.0, 0.15, 0.10], rotation_vector: [0, 0, 0.4], duration: 1.0}
        - {position: [0.0, 0.0, 0.0], duration: 1.0}
  - {type: posture, weight: 1.0e-6}
