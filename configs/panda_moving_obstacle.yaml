# A ball crosses the panda's workspace straight through its hand at 0.27 m/s. The hand is
# told to stay where it is; the collision rows (which anticipate the ball's motion) make the
# arm give way and come back once the ball has passed.
robot: panda
dt: 0.005
duration: 4.0
tasks:
  - {type: frame, name: hand, frame: panda_hand, orientation_weight: 0.1, gain: 0.1}
  - {type: posture, weight: 1.0e-3}
collisions:
  self: true
  safety_distance: 0.01
  influence_distance: 0.08
  gain: 1.0
  obstacles:
    - name: ball
      type: sphere
      radius: 0.05
      position: [0.31, -0.4, 0.62]
      motion:
        type: waypoints
        profile: ramp
        waypoints:
          - {position: [0.31, -0.4, 0.62], duration: 0.5}   # wait
          - {position: [0.31, 0.4, 0.62], duration: 3.0}    # cross
