# The room explored autonomously (issue 9): the car-like vehicle starts in the middle of the
# furnished room (thesis 3.4.6) knowing nothing, and drives to the nearest reachable
# frontier of its own decided global map (plugins/vehicle/explore.py) until none is left
# or the time limit; the reflex on the IR ranges (plugins/vehicle/avoidance.py) slows and
# stops it before anything it sees. Each goal is a viewpoint: a cell the path arrives at with
# the IR array aimed at the frontier, not the frontier itself (plugins/vehicle/frontiers.py).
# Fusion as pipelines/room.yaml: the surface windows, the readings beyond 2 m as free space
# only, the wheel-scale calibration (the exploring car turns through about two net turns in
# a run, so the wheel's scale error turns into heading: without the calibration 6 of seeds
# 0-9 meet the accuracy bar, with it 9; plugins/vehicle/README.md).
# The plan, the goal, the frontier and the vehicle's path go to rerun under world/navigation.
name: room_explore
description: "Frontier-based exploration of the furnished room with IR avoidance (issue 9)"
world: worlds/room.yaml

grid:
  resolution_m: 0.1
  width_cells: 250
  height_cells: 200
  origin_m: [0.0, 0.0]

vehicle:
  kind: car_like
  start_pose: [12.5, 10.0, 0.0]
  route:
    kind: explore
    sensor: ir
    speed_m_s: 0.3
    lookahead_m: 0.8
    bounds_m: [9.4, 7.3, 15.6, 12.7]   # the room's inside: the door leads out into the world
    time_limit_s: 240.0               # seeds 0-19 finish in 129-227 s but one (plugins/vehicle/README.md)
  avoidance:
    sensor: ir
    margin_m: 0.15
    lateral_margin_m: 0.10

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
  inverse_model: surface            # as room.yaml
  occupied_max_range_m: {ir: 2.0}   # as room.yaml: far readings free space only
  wheel_scale: {}                   # as room.yaml

decision:
  kind: threshold
  threshold: 0.6

run:
  duration_s: 245.0
  seed: 0

recording:
  maps_every_n_steps: 50
  objects_every_n_maps: 5
  local_map_every_n_steps: 10
  depth_of_view_m: 5.0
