# Solo-12 keeps its four feet exactly on the ground (hard point contacts: each foot's position
# held, its orientation free) and moves its body along a small figure-eight (3 cm, 2 s per
# lap) in the horizontal plane, its CoM inside the feet's support polygon.
robot: solo12
duration: 4.0
contacts:
  - {name: FL, frame: FL_FOOT, type: point}
  - {name: FR, frame: FR_FOOT, type: point}
  - {name: HL, frame: HL_FOOT, type: point}
  - {name: HR, frame: HR_FOOT, type: point}
support_polygon: {margin: 0.03}
tasks:
  - type: frame
    name: body
    frame: base_link
    gain: 0.2
    motion: {type: figure_eight, radius: 0.03, period: 2.0, normal: [0, 0, 1], ramp: 0.5}
  - {type: posture, weight: 1.0e-4}
