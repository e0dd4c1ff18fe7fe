# Thesis fig. 3.34: the robot at the centre of a hollow cylinder, IR rangefinders all round.
name: cylinder
description: "Hollow cylinder of inner radius 1 m, wall 0.05 m, around the origin (thesis fig. 3.34)"
bounds_m: [-3.0, -3.0, 3.0, 3.0]
obstacles:
  - kind: circle
    center_m: [0.0, 0.0]
    radius_m: 1.0
    thickness_m: 0.05
