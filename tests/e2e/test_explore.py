"""The room explored autonomously (issue 9 items 3 and 5): ``pipelines/room_explore.yaml``
(IR array on the emulator backend, odometry, the avoidance reflex on), seeded, recorded.

Must show: no collision, at least 90 % of the room's free cells observed (the ground truth of
``framework/sim/ground_truth.py`` inside the walls, the grid's ``observed`` mask), the
thresholded map meeting the room experiment's accuracy bar (0.95 of the decided observed
cells); the time, the path length and the accuracy are printed. The pipeline as shipped
(seed 0: ends at about 179 s of its 240 s limit)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.map_quality import assembly_map_quality
from framework.recording import Recorder
from framework.recording_readback import read_entity_rows
from framework.runner import Runner
from framework.sim.ground_truth import ground_truth_raster
from tests.conftest import PIPELINES

ROOM_INSIDE_M = (9.4, 7.3, 15.6, 12.7)  # x_min, y_min, x_max, y_max (pipelines/worlds/room.yaml)


def _room_free_cells(runner: Runner) -> np.ndarray:
    asm = runner.asm
    geo = asm.geometry
    truth = ground_truth_raster(asm.world, geo)
    xs = geo.origin_x_m + (np.arange(geo.width) + 0.5) * geo.resolution_m
    ys = geo.origin_y_m + (np.arange(geo.height) + 0.5) * geo.resolution_m
    x0, y0, x1, y1 = ROOM_INSIDE_M
    inside = ((ys > y0) & (ys < y1))[:, None] & ((xs > x0) & (xs < x1))[None, :]
    free: np.ndarray = inside & ~truth
    return free


def test_the_room_is_explored_without_collision(plugins, tmp_path: Path, capsys):
    doc = yaml.safe_load((PIPELINES / "room_explore.yaml").read_text())
    doc["world"] = str((PIPELINES / doc["world"]).resolve())
    path = tmp_path / "room_explore.yaml"
    path.write_text(yaml.safe_dump(doc))
    asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
    rrd = tmp_path / "explore.rrd"
    rec = Recorder("t", path=rrd)
    runner = Runner(asm, rec, None)
    try:
        runner.run()
    finally:
        rec.close()
    vehicle, route = asm.vehicle, asm.vehicle.route
    collisions = [e for e in runner.events if "collision" in e]
    assert collisions == [] and not vehicle.stopped_by_collision
    free = _room_free_cells(runner)
    seen = free & asm.fusion.global_map.observed
    coverage = seen.sum() / free.sum()
    quality = assembly_map_quality(asm)
    assert quality is not None and quality.accuracy_observed is not None
    with capsys.disabled():
        end = route.finished_ns * 1e-9 if route.finished_ns is not None else float("nan")
        print(
            f"\nexplored: {route.finish_reason or 'not finished'} at t = {end:.1f} s, path "
            f"{route.path_length_m:.2f} m, {int(seen.sum())} of {int(free.sum())} free cells "
            f"observed ({100 * coverage:.1f} %), thresholded map accuracy "
            f"{quality.accuracy_observed:.3f}; {route.replans} replans "
            f"({route.plan_time_s:.2f} s), {route.goals_reached} goals reached, "
            f"{route.goals_abandoned} abandoned, {route.reversals} reversals, "
            f"{vehicle.reflex.interventions} reflex and {route.guard_stops} map-guard actions"
        )
    assert coverage >= 0.90
    assert quality.accuracy_observed >= 0.95
    assert route.finished and route.finish_reason == "no reachable frontier"
    for leaf in ("plan", "goal", "frontier", "path"):
        assert read_entity_rows(rrd, f"world/navigation/{leaf}") >= 1, leaf
