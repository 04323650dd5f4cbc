# Goals that jump during the run (as a script would set them): the hand follows each one on
# a velocity-, acceleration- and jerk-limited path (ruckig) instead of snapping to it.
robot: panda
duration: 4.0
tasks:
  - type: frame
    name: hand
    frame: panda_hand
    gain: 0.3
    target: {relative: true, position: [0.10, 0.0, 0.0]}
    motion:
      type: online
      max_velocity: [0.25, 0.25, 0.25, 1.0, 1.0, 1.0]      # m/s, rad/s
      max_acceleration: [1.0, 1.0, 1.0, 4.0, 4.0, 4.0]
      max_jerk: 10.0
      goals:
        - {time: 1.2, relative: true, position: [0.10, 0.15, -0.05]}
        - {time: 2.4, relative: true, position: [0.0, 0.0, 0.0], rotation_vector: [0, 0, 0.5]}
  - {type: posture, weight: 1.0e-6}
