# TIAGo (hand fingers locked) lifts its torso, reaches with the arm and keeps its head
# looking at the hand's goal.
robot: tiago
duration: 3.0
tasks:
  - type: position
    name: hand
    frame: hand_palm_link
    gain: 0.2
    target: {relative: true, position: [0.10, -0.10, 0.15]}
  - type: look_at
    name: gaze
    frame: head_2_link
    axis: [1, 0, 0]
    weight: 0.1
    gain: 0.2
    target: {position: [0.8, -0.2, 0.9]}
  - {type: posture, weight: 1.0e-4}
