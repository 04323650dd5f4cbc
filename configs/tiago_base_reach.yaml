# TIAGo on a mobile base (a planar root joint: x, y, yaw) reaches across a table for a point
# 1.4 m ahead, 60 cm past the table's near edge: far beyond its arm (with the base locked the
# hand ends 0.5 m short). The hand rises from beside the base, then the base drives up to
# the table (to 4 cm of it; the base's collision hull is watched against the box like every
# link's), the torso lifts and the arm reaches over the table top; the hand ends < 0.1 mm
# from the point. base_motion (mobile_base.weight) makes base motion cost more than arm
# motion. No floor plane: the wheels and casters touch the floor, and the base's geometry
# now moves relative to world obstacles.
robot:
  name: tiago
  mobile_base:
    max_velocity: [0.5, 0.5, 1.0]  # vx, vy (m/s), wz (rad/s), in the base's own axes
    weight: 0.1                    # the damping task base_motion on the base's velocity
dt: 0.01
duration: 4.0
tasks:
  - type: position
    name: hand
    frame: hand_palm_link
    gain: 0.2
    motion:
      type: waypoints
      waypoints:
        - {position: [0.35, -0.3, 0.95], duration: 1.0}  # m, world: up, beside the base
        - {position: [1.4, -0.2, 0.9], duration: 2.5}    # across the table, 20 cm over it
  - {type: posture, weight: 1.0e-6}
collisions:
  self: true
  safety_distance: 0.01     # m
  influence_distance: 0.05  # m
  obstacles:  # a table 0.8 m deep, 1 m wide, 0.7 m high, its near edge 0.8 m ahead
    - {name: table, type: box, size: [0.8, 1.0, 0.7], position: [1.2, 0.0, 0.35]}
