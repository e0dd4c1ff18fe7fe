# Thesis fig. 3.34 (3.4.5): a rotary IR sensor at the centre of a hollow cylinder of radius
# 1 m, one sample every 5 degrees, exact readings (the thesis's "imagined" sensor), the
# symmetric 9-bin model below, prior 0.5, grid 0.1 m. The summary prints the radial
# occupancy profile after 2 and after 10 turns.
name: cylinder
description: "Rotary IR sensor inside a hollow cylinder of radius 1 m (thesis fig. 3.34)"
world: worlds/cylinder.yaml

grid:
  resolution_m: 0.1
  width_cells: 41
  height_cells: 41
  origin_m: [-2.05, -2.05]     # the sensor sits at the centre of cell (20, 20)
  prior: 0.5
  clamp: [0.001, 0.999]

vehicle:
  kind: static
  pose: [0.0, 0.0, 0.0]

sensors:
  - name: pose
    kind: true_pose
    period_s: 0.01
  - name: ir
    kind: ir_rotary
    backend: sim
    period_s: 0.01             # 72 samples a turn: one turn every 0.72 s
    angle_step_deg: 5.0
    max_range_m: 5.0
    noise_sigma_m: 0.0         # exact readings
    model:
      kind: histogram
      masses: [0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01]

fusion:
  kind: global_grid
  rasterizer: center_point     # the thesis's proposed method (fig. 3.31)
  rule: bayes                  # or: thesis (Appendix C)

decision:
  kind: map

run:
  duration_s: 7.2              # 10 turns
  clock: simulated
  seed: 0

recording:
  maps_every_n_steps: 8        # 90 map rows over the 720 steps (plus none extra: 720 % 8 == 0)

report:
  radial_profile:
    center_m: [0.0, 0.0]
    ring_width_m: 0.1
    max_radius_m: 2.0
    snapshots:
      - {label: "2 turns", at_s: 1.44}
      - {label: "10 turns", at_s: 7.2}
