name: ir_static
description: "A wall 2 m ahead of the vehicle and two boxes in front of it"
bounds_m: [-1.0, -3.0, 4.0, 3.0]
obstacles:
  - kind: wall
    points_m: [[2.05, -2.5], [2.05, 2.5]]
    thickness_m: 0.1          # face at x = 2.0 m
  - kind: box
    center_m: [1.35, -0.72]
    size_m: [0.3, 0.3]
  - kind: box
    center_m: [1.10, 0.62]
    size_m: [0.3, 0.3]
    angle_deg: 20
