description: The seeds' three-link planar arm (unit links, base offset l0 = 0.5 m), for analytic tests.
source:
  urdf: planar3.urdf
frames:
  end_effector: ee
postures:
  seeds_example: {joint1: 0.5235987755982988, joint2: 1.0471975511965976, joint3: 1.0471975511965976}
  bent: {joint1: 0.3, joint2: 0.6, joint3: 0.6}
default_posture: bent
