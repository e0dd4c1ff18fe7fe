"""Registration by dead reckoning under fast motion (thesis 3.4.6: the room views are
registered by dead reckoning; DESIGN "Blackboard": the pose at an observation's stamp is
interpolated from the pose track, never "latest pose").

The fake vehicle drives straight at 5 m/s; wheel encoder and steering pot at 10 Hz feed the
odometry (so odometry poses are 0.5 m apart) and a rotary IR sensor samples at 100 Hz. Every
view is fused with the pose interpolated at its own stamp between the two odometry poses that
bracket it, which differs from the latest odometry pose by 5 cm to 45 cm."""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path
from typing import Any

import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.geometry import Pose2D, interpolate_pose
from framework.hookspecs import hookimpl
from framework.observations import PoseObservation
from framework.plugin_manager import ENTRY_POINT_GROUP, Plugins, load_plugins
from framework.recording import Recorder
from framework.runner import Runner
from plugins.encoders import plugin as encoders_plugin
from tests.plugins.encoders import ArcVehicle

SPEED_M_S = 5.0
ODOMETRY_PERIOD_S = 0.1
RANGE_PERIOD_S = 0.01

WORLD = """\
name: corridor
bounds_m: [-4.0, -3.0, 6.0, 3.0]
obstacles:
  - {kind: wall, points_m: [[-3.5, 1.5], [5.5, 1.5]], thickness_m: 0.1}
  - {kind: wall, points_m: [[-3.5, -1.5], [5.5, -1.5]], thickness_m: 0.1}
"""

PIPELINE = f"""\
name: fast_motion
world: world.yaml
grid: {{resolution_m: 0.1, width_cells: 100, height_cells: 40, origin_m: [-4.0, -2.0]}}
vehicle: {{kind: test_arc, speed_m_s: {SPEED_M_S}, steering_deg: 0.0, start: [-2.5, 0.0, 0.0]}}
sensors:
  - name: wheel
    kind: wheel_encoder
    period_s: {ODOMETRY_PERIOD_S}
    slip_sigma: 0.0
    slip_walk_sigma_m: 0.0
  - {{name: steer, kind: steering_pot, period_s: {ODOMETRY_PERIOD_S}, noise_lsb: 0.0}}
  - {{name: odo, kind: odometry, start: true_pose}}
  - name: ir
    kind: ir_rotary
    period_s: {RANGE_PERIOD_S}
    angle_step_deg: 30.0
    start_angle_deg: 90.0
    model: {{kind: histogram, masses: [0.25, 0.5, 0.25]}}
fusion: {{kind: global_grid}}
run: {{duration_s: 1.0}}
recording: {{beams: false, raw: false}}
"""


class FakeVehiclePlugin:
    @hookimpl
    def gridfuse_register_vehicles(self, registry: Any) -> None:
        registry.add(ArcVehicle)


def load_with_encoders() -> Plugins:
    """The installed plugins, the fake vehicle and (until pyproject.toml lists it) the
    encoders plugin."""
    extra: list[tuple[str, object]] = [("test_arc_vehicle", FakeVehiclePlugin())]
    installed = {ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    if encoders_plugin.__name__ not in installed:
        extra.append(("encoders", encoders_plugin))
    return load_plugins(strict=True, extra=extra)


@pytest.fixture
def fast(tmp_path: Path):
    """The assembled pipeline, with spies on the fusion (stamp and pose of every view fused)
    and on the odometry (every pose it posts)."""
    plugins = load_with_encoders()
    try:
        (tmp_path / "world.yaml").write_text(WORLD)
        path = tmp_path / "fast.yaml"
        path.write_text(PIPELINE)
        asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
        fused: list[tuple[int, Pose2D]] = []
        integrate = asm.fusion.integrate

        def spy(obs, pose):  # type: ignore[no-untyped-def]
            fused.append((obs.stamp_ns, pose))
            return integrate(obs, pose)

        asm.fusion.integrate = spy  # type: ignore[method-assign]
        odometry = next(s for s in asm.sensors if s.name == "odo")
        posted: list[PoseObservation] = []
        consume = odometry.consume

        def tap(topic, obs):  # type: ignore[no-untyped-def]
            out = consume(topic, obs)
            posted.extend(o for _, o in out if isinstance(o, PoseObservation))
            return out

        odometry.consume = tap  # type: ignore[method-assign]
        yield asm, fused, posted
    finally:
        for name in ("test_arc_vehicle", "encoders"):
            if plugins.manager.get_plugin(name) is not None:
                plugins.manager.unregister(name=name)


def bracketing(poses: list[PoseObservation], stamp_ns: int) -> tuple[Pose2D, Pose2D]:
    """(pose interpolated at ``stamp_ns`` between the odometry poses around it, latest
    odometry pose at or before it)."""
    k = max(i for i, p in enumerate(poses) if p.stamp_ns <= stamp_ns)
    a = poses[k]
    if a.stamp_ns == stamp_ns or k + 1 == len(poses):
        return a.pose, a.pose
    b = poses[k + 1]
    w = (stamp_ns - a.stamp_ns) / (b.stamp_ns - a.stamp_ns)
    return interpolate_pose(a.pose, b.pose, w), a.pose


def check_registration(asm, fused, posted) -> None:  # type: ignore[no-untyped-def]
    assert [p.stamp_ns for p in posted] == [round(k * ODOMETRY_PERIOD_S * 1e9) for k in range(10)]
    # views at 0.00 .. 0.90 s lie within the odometry's poses; the nine after 0.9 s do not
    assert len(fused) == 91, asm.drops.by_reason()
    gaps = []
    for stamp, pose in fused:
        interpolated, latest = bracketing(posted, stamp)
        assert pose.x == pytest.approx(interpolated.x, abs=1e-9)
        assert pose.y == pytest.approx(interpolated.y, abs=1e-9)
        assert pose.theta == pytest.approx(interpolated.theta, abs=1e-12)
        # noise-free odometry: within one count (1.2 mm) plus the ADC's half LSB over 5 m
        true = asm.vehicle.true_pose(stamp)
        assert math.hypot(pose.x - true.x, pose.y - true.y) < 3e-3
        gaps.append(math.hypot(latest.x - interpolated.x, latest.y - interpolated.y))
    # the latest pose is up to 0.45 m behind: the test tells the two apart
    assert max(gaps) == pytest.approx(SPEED_M_S * (ODOMETRY_PERIOD_S - RANGE_PERIOD_S), abs=3e-3)
    assert sum(g > 0.04 for g in gaps) == 81


def test_runner_fuses_each_view_at_the_pose_interpolated_between_odometry_poses(fast):
    asm, fused, posted = fast
    Runner(asm, Recorder("t", path=None), progress=None).run()
    check_registration(asm, fused, posted)
