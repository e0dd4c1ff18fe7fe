"""pipelines/ir_static.yaml (backend emulator: the real driver over a pty): the decided map
shows the wall where the beams reach it and empty space in front of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.assembly import assemble
from framework.beam_update import free_cells
from framework.config.pipeline import load_pipeline
from framework.decisions import EMPTY, OCCUPIED
from framework.recording import Recorder
from framework.runner import Runner
from plugins.ir_pentax.emulator import range_sigma_m
from tests.conftest import PIPELINES

STATIC = PIPELINES / "ir_static.yaml"
WALL_FACE_X = 2.0


@pytest.fixture(scope="module")
def static_run(plugins):
    cfg = load_pipeline(STATIC, plugins.registry)
    runner = Runner(assemble(cfg, plugins.registry, STATIC), Recorder("t", path=None), None)
    runner.run()
    return runner


def cone_rays(runner: Runner, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` rays across each of the eight beams, (8*n) rows, vehicle at the origin."""
    sensor = next(s for s in runner.asm.sensors if s.name == "ir")
    half = math.radians(sensor.config.beam_width_deg) / 2
    offsets = np.linspace(-half, half, n)
    origins = np.repeat(sensor.origins, n, axis=0)
    return origins, (sensor.headings[:, None] + offsets[None, :]).ravel()


def test_the_emulator_backend_ran_through_the_real_driver(static_run):
    sensor = next(s for s in static_run.asm.sensors if s.name == "ir")
    counters = sensor.counters()
    assert counters["driver.scans_ok"] == 100
    assert counters["failed_scans"] == 0
    assert static_run.counters.observations["ir"]["raw"] == 100


def test_wall_cells_in_reach_are_occupied_and_the_space_before_them_empty(static_run):
    """A beam reaches the wall when the nearest return in its 6-degree cone (what the
    emulator reports) comes from the wall: the wall cell of that return must be decided
    occupied, and every cell each fused ray of that beam crosses well before the return
    (3 sigma of Table 3.1 plus the model's half-window) decided empty."""
    asm = static_run.asm
    labels = asm.decision.decide(asm.fusion.global_map)
    geo = asm.geometry
    sensor = next(s for s in asm.sensors if s.name == "ir")
    cone_o, cone_a = cone_rays(static_run, 41)
    d = asm.world.raycast(cone_o, cone_a, 5.0).reshape(8, 41)
    nearest = d.argmin(axis=1)
    fused_o, fused_a = cone_rays(static_run, sensor.config.fusion_rays_per_beam)
    k = sensor.config.fusion_rays_per_beam
    reached, checked = 0, 0
    for beam in range(8):
        j = beam * 41 + nearest[beam]
        r = d[beam, nearest[beam]]
        hit = cone_o[j] + r * np.array([math.cos(cone_a[j]), math.sin(cone_a[j])])
        if not (np.isfinite(r) and hit[0] >= WALL_FACE_X - 1e-6):
            continue
        reached += 1
        ix, iy = geo.world_to_cell(hit + [1e-6, 0.0])[0]
        assert labels[iy, ix] == OCCUPIED, (beam, ix, iy)
        margin = 3 * float(range_sigma_m(r)) + 0.3
        for o, a in zip(
            fused_o[beam * k : (beam + 1) * k], fused_a[beam * k : (beam + 1) * k], strict=True
        ):
            for cx, cy in free_cells(geo, o, a, r - margin):
                assert labels[cy, cx] == EMPTY, (beam, cx, cy)
                checked += 1
    assert reached >= 3
    assert checked > 50


def test_the_boxes_are_decided_occupied_where_a_beam_returns_from_them(static_run):
    asm = static_run.asm
    labels = asm.decision.decide(asm.fusion.global_map)
    geo = asm.geometry
    cone_o, cone_a = cone_rays(static_run, 41)
    d = asm.world.raycast(cone_o, cone_a, 5.0).reshape(8, 41)
    sides = set()
    for beam in range(8):
        j = beam * 41 + int(d[beam].argmin())
        r = d[beam].min()
        hit = cone_o[j] + r * np.array([math.cos(cone_a[j]), math.sin(cone_a[j])])
        if not np.isfinite(r) or hit[0] >= WALL_FACE_X - 1e-6:
            continue
        sides.add(hit[1] > 0)  # the nearest return is a box: y < 0 one box, y > 0 the other
        inside = hit + 1e-6 * np.array([math.cos(cone_a[j]), math.sin(cone_a[j])])
        ix, iy = geo.world_to_cell(inside)[0]
        assert labels[iy, ix] == OCCUPIED, (beam, ix, iy)
    assert sides == {True, False}  # both boxes return a beam, and both are decided occupied
