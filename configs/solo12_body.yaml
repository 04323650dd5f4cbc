# Solo-12 keeps its four feet on the ground and moves its body along a small figure-eight
# (3 cm, 2 s per lap) in the horizontal plane.
robot: solo12
duration: 4.0
tasks:
  - {type: position, name: FL, frame: FL_FOOT, weight: 1.0e+4}
  - {type: position, name: FR, frame: FR_FOOT, weight: 1.0e+4}
  - {type: position, name: HL, frame: HL_FOOT, weight: 1.0e+4}
  - {type: position, name: HR, frame: HR_FOOT, weight: 1.0e+4}
  - type: frame
    name: body
    frame: base_link
    gain: 0.2
    motion: {type: figure_eight, radius: 0.03, period: 2.0, normal: [0, 0, 1], ramp: 0.5}
  - {type: posture, weight: 1.0e-4}
