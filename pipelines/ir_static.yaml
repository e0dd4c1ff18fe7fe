# The IR array (3.4.3) on a vehicle standing still in front of a wall and two boxes. Backend
# `emulator`: the controller emulator runs in-process on a pseudo-terminal and the real
# pyserial driver talks to it, 100 scans of the eight sensors (one every 300 ms).
name: ir_static
description: "Eight Pentax IR sensors, vehicle still, a wall and two boxes (backend emulator)"
world: worlds/ir_static.yaml

grid:
  resolution_m: 0.1
  width_cells: 50
  height_cells: 60
  origin_m: [-1.0, -3.0]
  prior: 0.5

vehicle:
  kind: static
  pose: [0.0, 0.0, 0.0]        # x m, y m, heading deg: facing the wall along +x

sensors:
  - name: pose
    kind: true_pose
    period_s: 0.3
  - name: ir
    kind: ir_pentax
    backend: emulator          # or sim (no line), or serial with serial: {port: /dev/ttyUSB0}
    period_s: 0.3
    conversion: interpolate    # or lookup_table (the thesis's 32 us table)
    fusion_rays_per_beam: 5    # each reading spread across its 6 degree beam

fusion:
  kind: global_grid
  rasterizer: center_point     # the thesis's method (fig. 3.31)
  rule: bayes

decision:
  kind: map

run:
  duration_s: 30.0
  seed: 0

recording:
  maps_every_n_steps: 5
