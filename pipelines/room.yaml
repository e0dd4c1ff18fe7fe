# The room experiment (thesis 3.4.6, fig. 3.35-3.37): the car-like vehicle drives a loop
# through a furnished room of about 6 x 5 m with the eight IR sensors (backend emulator: the
# real driver over a pty) and dead reckoning from the wheel encoder and steering
# potentiometer; views fused into the global map at 0.1 m, thresholded at 60 %.
# Three departures from the thesis, each measured in the README (room_thesis.yaml has
# none of them; same seed, same raw data):
# - fusion.inverse_model: surface: the windows end at the reading's bin, which starts at
#   the reading (RangeSensorModel.surface_windows): no occupied band behind the walls;
# - fusion.wheel_scale: the views are fused under 13 candidate wheel scale errors (-1.5 %
#   to +1.5 %) and the global map of the candidate whose views contradict each other
#   least is published (framework/fusion/wheel_scale.py): the odometry's one constant
#   error, estimated from the IR views alone;
# - fusion.occupied_max_range_m {ir: 2.0}: readings beyond 2 m are fused as free space only,
#   up to where their window starts (RangeSensorModel.free_space_windows). The emulator's
#   range noise follows Table 3.1 (std 7 mm at 1.5 m, 27 mm at 2 m, 66 mm at 3 m, 219 mm at
#   4.8 m; plugins/ir_pentax/emulator.py): beyond 2 m two std exceed half a 0.1 m cell, and
#   a surface placed from there lands behind the wall face as often as on it.
name: room
description: "Car-like robot with the IR array and odometry in a furnished room (thesis 3.4.6)"
world: worlds/room.yaml

grid:
  resolution_m: 0.1
  width_cells: 250            # 25 x 20 m, as Appendix C's global map
  height_cells: 200
  origin_m: [0.0, 0.0]

vehicle:
  kind: car_like
  start_pose: [12.5, 8.25, 0.0]
  route:
    kind: waypoints           # a loop of radius 1.75 m around the room's centre
    points_m: [[13.17, 8.383], [13.737, 8.763], [14.117, 9.33], [14.25, 10.0],
               [14.117, 10.67], [13.737, 11.237], [13.17, 11.617], [12.5, 11.75],
               [11.83, 11.617], [11.263, 11.237], [10.883, 10.67], [10.75, 10.0],
               [10.883, 9.33], [11.263, 8.763], [11.83, 8.383], [12.5, 8.25]]
    speed_m_s: 0.3
    lookahead_m: 1.0
    loop: true

sensors:
  - {name: wheel, kind: wheel_encoder, period_s: 0.02}
  - {name: steer, kind: steering_pot, period_s: 0.02}
  - {name: odo, kind: odometry, start: true_pose}
  - name: ir
    kind: ir_pentax
    backend: emulator
    period_s: 0.3

fusion:
  kind: global_grid
  rasterizer: center_point
  rule: bayes
  inverse_model: surface      # the windows end at the reading's bin (see the header)
  wheel_scale: {}             # span 1.5 %, step 0.25 % (see the header)
  occupied_max_range_m: {ir: 2.0}   # far readings: free space only (see the header)

decision:
  kind: threshold
  threshold: 0.6

run:
  duration_s: 45.0            # one loop (about 37 s) and a little: drift grows with every turn
  seed: 0

recording:                    # a step is 20 ms here (the encoders' period)
  maps_every_n_steps: 50      # maps every simulated second
  objects_every_n_maps: 5     # objects every 5 s (~25 ms each to find)
  local_map_every_n_steps: 10 # the operator's local map every 0.2 s
  depth_of_view_m: 5.0        # fig. 3.27: 3 or 5 m ahead
