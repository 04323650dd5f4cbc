# TALOS (floating base) reaches 15 cm forward and 10 cm up with its left hand while both feet
# stay where they are and the CoM stays over its start.
robot: talos
duration: 3.0
tasks:
  - {type: frame, name: left_foot, frame: left_sole_link, position_weight: 1.0e+4, orientation_weight: 1.0e+4}
  - {type: frame, name: right_foot, frame: right_sole_link, position_weight: 1.0e+4, orientation_weight: 1.0e+4}
  - type: com
    weight: [1, 1, 0.01]   # x-y over the feet matters, height barely
  - type: frame
    name: left_hand
    frame: gripper_left_base_link
    orientation_weight: 0.1
    gain: 0.05   # 5 % of the error per 5 ms tick: a time constant of 0.1 s
    target:
      relative: true
      position: [0.15, 0.0, 0.10]
  - type: posture
    weight: 1.0e-6
