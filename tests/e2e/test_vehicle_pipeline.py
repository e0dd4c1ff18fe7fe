"""The car-like vehicle inside a pipeline: it drives into a box, stops, and the collision is
an event in the summary and the recording."""

from __future__ import annotations

import textwrap
from pathlib import Path

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.recording import Recorder
from framework.recording_readback import read_entity_rows
from framework.runner import Runner


def test_driving_into_a_box_stops_the_vehicle_and_records_the_event(plugins, tmp_path: Path):
    (tmp_path / "box.yaml").write_text(
        "name: box\nbounds_m: [-2, -3, 8, 3]\n"
        "obstacles:\n  - {kind: box, center_m: [3.0, 0.0], size_m: [0.4, 2.0]}\n"
    )
    path = tmp_path / "drive.yaml"
    path.write_text(
        textwrap.dedent(
            """\
            name: drive
            world: box.yaml
            grid: {resolution_m: 0.1, width_cells: 100, height_cells: 60, origin_m: [-2, -3]}
            vehicle:
              kind: car_like
              start_pose: [0.0, 0.0, 0.0]
              route:
                kind: script
                commands:
                  - {at_s: 0.1, command: speed_up}
                  - {at_s: 0.2, command: speed_up}
                  - {at_s: 0.3, command: speed_up}
            sensors:
              - {name: pose, kind: true_pose, period_s: 0.1}
            fusion: {kind: global_grid}
            run: {duration_s: 20.0}
            """
        )
    )
    cfg = load_pipeline(path, plugins.registry)
    rec = Recorder("t", path=tmp_path / "drive.rrd")
    runner = Runner(assemble(cfg, plugins.registry, path), rec, None)
    try:
        summary = runner.run()
    finally:
        rec.close()
    assert len(summary.events) == 1 and "collision" in summary.events[0]
    vehicle = runner.asm.vehicle
    front = vehicle.true_pose(runner.poses.last_stamp).x + 1.10  # rear axle to front bumper
    assert 2.79 < front <= 2.8 + 1e-6  # stopped at the box face (x = 2.8)
    assert read_entity_rows(tmp_path / "drive.rrd", "log/events") >= 2  # start line + collision
