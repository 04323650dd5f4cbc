# Panda hand tracks a 10 cm-radius circle in the vertical y-z plane, 2 s per lap, with
# feed-forward velocity plus feedback (the seeds' kinematic trajectory control).
robot: panda
duration: 4.0
tasks:
  - type: frame
    name: hand
    frame: panda_hand
    gain: 0.2
    motion: {type: circle, radius: 0.10, period: 2.0, normal: [1, 0, 0], ramp: 0.5}
  - {type: posture, weight: 1.0e-6}
