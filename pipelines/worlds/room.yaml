name: room
description: >
  A furnished room of about 6 x 5 m (thesis 3.4.6, fig. 3.35): walls 0.1 m thick with a door
  in the west wall, a table, two boxes and a cylinder; inside a 25 x 20 m map.
bounds_m: [0.0, 0.0, 25.0, 20.0]
obstacles:
  # walls: the inside spans x 9.4..15.6, y 7.3..12.7 (6.2 x 5.4 m); door y 9.5..10.5 (west)
  - kind: wall
    points_m: [[9.35, 9.5], [9.35, 7.25], [15.65, 7.25], [15.65, 12.75], [9.35, 12.75], [9.35, 10.5]]
    thickness_m: 0.1
  # the furniture stands about 0.5 m off the walls (so that a map at 0.1 m can show it
  # apart from them) and clear of the vehicle's loop (radius 1.75 m around (12.5, 10))
  - kind: box            # the table, north-west
    center_m: [10.4, 11.95]
    size_m: [0.8, 0.5]
  - kind: box            # a box, south-east
    center_m: [14.8, 8.1]
    size_m: [0.4, 0.4]
  - kind: box            # a box, north-east, turned
    center_m: [14.8, 11.9]
    size_m: [0.4, 0.4]
    angle_deg: 30
  - kind: circle         # a cylinder, south-west
    center_m: [10.1, 8.0]
    radius_m: 0.2
