"""The ir_pentax logical sensor: records that are not readings never reach the fusion, and
each is counted with its reason (sim and emulator backends)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.observations import RangeObservation
from framework.recording import Recorder
from framework.runner import Runner
from plugins.ir_pentax.protocol import Mode, SensorStatus

WORLD = "name: w\nbounds_m: [-10, -10, 10, 10]\nobstacles:\n{obstacles}"
WALL = "  - {kind: wall, points_m: [[2.0, -5.0], [2.0, 5.0]], thickness_m: 0.1}\n"


def pipeline(tmp_path: Path, obstacles: str, ir_extra: str = "", duration_s: float = 3.0):
    (tmp_path / "w.yaml").write_text(WORLD.format(obstacles=obstacles))
    path = tmp_path / "p.yaml"
    path.write_text(
        textwrap.dedent(
            f"""\
            name: p
            world: w.yaml
            grid: {{resolution_m: 0.1, width_cells: 100, height_cells: 100, origin_m: [-5, -5]}}
            sensors:
              - {{name: pose, kind: true_pose, period_s: 0.3}}
              - {{name: ir, kind: ir_pentax, period_s: 0.3{ir_extra}}}
            fusion: {{kind: global_grid}}
            run: {{duration_s: {duration_s}}}
            """
        )
    )
    return path


def run(plugins, path: Path) -> Runner:
    cfg = load_pipeline(path, plugins.registry)
    asm = assemble(cfg, plugins.registry, path)
    fused: list[RangeObservation] = []
    integrate = asm.fusion.integrate

    def spy(obs, pose):  # type: ignore[no-untyped-def]
        fused.append(obs)
        return integrate(obs, pose)

    asm.fusion.integrate = spy  # type: ignore[method-assign]
    runner = Runner(asm, Recorder("t", path=None), None)
    runner.run()
    runner.fused = fused  # type: ignore[attr-defined]
    return runner


def test_nothing_in_reach_is_no_echo_for_every_sensor_and_nothing_is_fused(plugins, tmp_path):
    far = "  - {kind: circle, center_m: [-9.0, -9.0], radius_m: 0.1}\n"  # behind the vehicle
    runner = run(plugins, pipeline(tmp_path, far))
    assert runner.fused == []
    assert runner.asm.drops.by_reason() == {"no_echo": 8 * 10}
    assert runner.counters.observations["ir"] == {"raw": 10}


def test_a_stalled_sensor_is_counted_and_never_fused(plugins, tmp_path):
    extra = ", backend: emulator, emulator: {faults: {stalled_sensor: 3}}"
    runner = run(plugins, pipeline(tmp_path, WALL, extra))
    drops = runner.asm.drops.by_reason()
    assert drops.get("stalled") == 10
    sensor = next(s for s in runner.asm.sensors if s.name == "ir")
    stalled_origin = sensor.origins[3]
    assert len({tuple(o) for o in sensor.origins}) == 8  # each sensor's origin is its own
    assert runner.fused
    for obs in runner.fused:  # sensor 3's beams never reach the fusion
        assert not np.any(np.all(np.isclose(obs.origins_m, stalled_origin), axis=1))
        assert np.all(np.isfinite(obs.ranges_m)) and np.all(obs.ranges_m >= 0)


@pytest.mark.parametrize(
    "raw, status, reason",
    [
        (0, SensorStatus.NO_ECHO, "no_echo"),
        (0, SensorStatus.TOO_NEAR, "too_near"),
        (0, SensorStatus.SATURATED, "saturated"),
        (0, SensorStatus.NOT_SAMPLED, "not_sampled"),
        (100, SensorStatus(0), "below_table"),  # under every sensor's first raw (158)
        (65000, SensorStatus(0), "beyond_table"),
    ],
)
def test_each_status_and_out_of_table_reading_is_dropped_with_its_reason(
    plugins, tmp_path, raw, status, reason
):
    cfg = load_pipeline(pipeline(tmp_path, WALL), plugins.registry)
    asm = assemble(cfg, plugins.registry, tmp_path / "p.yaml")
    sensor = next(s for s in asm.sensors if s.name == "ir")
    values = np.full(8, 7000, dtype=np.uint16)  # in every sensor's table
    st = np.zeros(8, dtype=np.uint8)
    values[2], st[2] = raw, int(status)
    ranges, valid = sensor._to_ranges(values, st)
    assert valid.tolist() == [True, True, False, True, True, True, True, True]
    assert np.all(np.isfinite(ranges[valid]))
    assert asm.drops.by_reason() == {reason: 1}


def test_calibrated_frames_carry_millimetres(plugins, tmp_path):
    cfg = load_pipeline(pipeline(tmp_path, WALL), plugins.registry)
    asm = assemble(cfg, plugins.registry, tmp_path / "p.yaml")
    sensor = next(s for s in asm.sensors if s.name == "ir")
    ranges, valid = sensor._to_ranges(
        np.full(8, 2500, dtype=np.uint16), np.zeros(8, dtype=np.uint8), Mode.CALIBRATED
    )
    assert valid.all() and np.allclose(ranges, 2.5)
