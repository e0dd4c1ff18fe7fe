"""Commensuration through the runner: a sensor view is registered with the pose interpolated
at its own stamp, whatever the rates, and nothing is fused without a pose."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import pytest

from framework.assembly import assemble
from framework.clock import WallClock
from framework.config.pipeline import load_pipeline
from framework.geometry import Pose2D
from framework.hookspecs import hookimpl
from framework.plugin_manager import load_plugins
from framework.recording import Recorder
from framework.runner import Runner
from tests.conftest import PIPELINES
from tests.line_vehicle import LineVehicle


class LinePlugin:
    @hookimpl
    def gridfuse_register_vehicles(self, registry: Any) -> None:
        registry.add(LineVehicle)


PIPELINE = """\
name: line
world: {world}
grid: {{resolution_m: 0.1, width_cells: 41, height_cells: 41, origin_m: [-2.05, -2.05]}}
vehicle: {{kind: test_line, speed_m_s: 0.5}}
sensors:
  - {{name: pose, kind: true_pose, period_s: 0.1, phase_s: 0.0}}
  - name: ir
    kind: ir_rotary
    period_s: 0.01
    angle_step_deg: 5.0
    model: {{kind: histogram, masses: [0.25, 0.5, 0.25]}}
fusion: {{kind: global_grid}}
run: {{duration_s: 1.0}}
"""


@pytest.fixture
def line_runner(tmp_path: Path):
    plugins = load_plugins(strict=True, extra=[("line", LinePlugin())])
    path = tmp_path / "line.yaml"
    path.write_text(PIPELINE.format(world=PIPELINES / "worlds" / "cylinder.yaml"))
    cfg = load_pipeline(path, plugins.registry)
    asm = assemble(cfg, plugins.registry, path)
    seen: list[tuple[int, Pose2D]] = []
    integrate = asm.fusion.integrate

    def spy(obs, pose):  # type: ignore[no-untyped-def]
        seen.append((obs.stamp_ns, pose))
        return integrate(obs, pose)

    asm.fusion.integrate = spy  # type: ignore[method-assign]
    runner = Runner(asm, Recorder("t", path=None), progress=None)
    return runner, seen


def test_views_use_the_pose_interpolated_at_their_own_stamp(line_runner):
    runner, seen = line_runner
    runner.run()
    # poses at 0.0, 0.1, ..., 0.9 s; IR every 0.01 s: views up to 0.9 s are registered,
    # those after the last pose cannot be and are dropped as no_pose.
    assert len(seen) == 91
    for stamp, pose in seen:
        assert pose.x == pytest.approx(-0.5 + 0.5 * stamp * 1e-9, abs=1e-12)
    stamps = [s for s, _ in seen]
    assert stamps == sorted(stamps)
    assert runner.asm.drops.by_reason() == {"no_pose": 9}
    assert runner.counters.observations["ir"]["range"] == 100


def test_wall_clock_paces_to_real_time(monkeypatch):
    waits: list[float] = []
    now = [0]
    monkeypatch.setattr("framework.clock.time.perf_counter_ns", lambda: now[0])
    monkeypatch.setattr("framework.clock.time.sleep", waits.append)
    clock = WallClock()  # started at wall time 0
    now[0] = 200_000_000
    clock.advance_to(500_000_000)  # 0.3 s ahead of the wall: sleep 0.3 s
    now[0] = 800_000_000
    clock.advance_to(900_000_000)  # 0.1 s ahead
    now[0] = 2_000_000_000
    clock.advance_to(1_500_000_000)  # behind the wall: no sleep
    assert waits == [pytest.approx(0.3), pytest.approx(0.1)]
    with pytest.raises(ValueError, match="cannot go back"):
        clock.advance_to(1)


def test_assembly_error_names_the_sensor(tmp_path: Path, plugins):
    path = tmp_path / "noworld.yaml"
    path.write_text(
        textwrap.dedent(
            """\
            name: noworld
            sensors:
              - {name: pose, kind: true_pose, period_s: 0.1}
              - name: ir
                kind: ir_rotary
                model: {kind: gaussian, sigma_m: 0.1}
            fusion: {kind: global_grid}
            run: {duration_s: 1.0}
            """
        )
    )
    from framework.assembly import AssemblyError

    cfg = load_pipeline(path, plugins.registry)
    with pytest.raises(AssemblyError, match=r"sensors\.1 \('ir', kind 'ir_rotary'\).*world"):
        assemble(cfg, plugins.registry, path)
