# The room experiment (thesis 3.4.6) with the robot's second exteroceptor (3.4.1): the IR
# array of pipelines/room.yaml and the monocular camera with structured light, fused into
# one global map. Everything else (world, route, encoders, odometry, IR, fusion, decision,
# run) is room.yaml's, so `gridfuse compare pipelines/room.yaml pipelines/room_vision.yaml`
# runs both on identical raw data. The camera's frame period (1 s) is a multiple of the
# encoders' 20 ms, so it adds no clock step and the vehicle moves exactly as in room.yaml.
name: room_vision
description: "The room experiment with the IR array and the structured-light camera fused (3.4.1, 3.4.6)"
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
  - name: cam
    kind: sl_camera             # camera + light-plane projector (plugins/vision), rendered
    period_s: 1.0
    lighting: {obstacle_height_m: 1.0}
  - name: vision
    kind: structured_light      # stripes -> ranges; model from the triangulation geometry
    camera: cam
    max_range_m: 5.0
    detector: {column_step_px: 32}   # 20 bearings per frame (see plugins/vision/README.md)
    composite:                  # fig. 3.38: the snapshots of each vantage point stitched;
      vantage_radius_m: 0.7     # 0.3 m between frames: three snapshots, about 20 degrees of turn

fusion:
  kind: global_grid
  rasterizer: center_point
  rule: bayes
  inverse_model: surface      # as room.yaml: the windows end at the reading's bin
  wheel_scale: {}             # as room.yaml: the wheel's scale calibrated by the views' conflict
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
