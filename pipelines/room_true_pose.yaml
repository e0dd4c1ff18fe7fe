# The room experiment of room.yaml with the vehicle's true pose in place of dead reckoning:
# the same vehicle, route, encoders and IR array (same seed, so the same raw data) and the
# same surface windows and far-reading limit, but every view is registered at the simulated
# true pose (so no wheel-scale calibration either). The difference to room.yaml is what the
# odometry's drift still costs the map after the calibration; to room_thesis.yaml, all three
# departures.
name: room_true_pose
description: "The room experiment registered at the true pose (no dead-reckoning drift)"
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
  - {name: odo, kind: true_pose, period_s: 0.02}
  - name: ir
    kind: ir_pentax
    backend: emulator
    period_s: 0.3

fusion:
  kind: global_grid
  rasterizer: center_point
  rule: bayes
  inverse_model: surface      # as room.yaml
  occupied_max_range_m: {ir: 2.0}   # as room.yaml: far readings free space only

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
