# The seeds' classical closed forms (no QP): the hand's pose at priority 0 by the damped
# pseudo-inverse, the posture at priority 1 in its null space (dq = sum_i N_i dq_i). The
# step is clipped into the joint limits afterwards.
robot: panda
duration: 2.0
solver: {type: classical, damping: 1.0e-3}
tasks:
  - type: frame
    name: hand
    frame: panda_hand
    gain: 0.3
    target: {relative: true, position: [0.10, -0.10, 0.10]}
  - {type: posture, weight: 1.0, gain: 0.05, priority: 1}
