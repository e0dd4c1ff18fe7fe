"""The avoidance reflex (issue 9 item 2): the swept-arc free distance against brute force,
the stop and slow rules, and the must-show: driven straight at a wall by the operator at
full speed, the car stops short of it in every seeded run, with no collision."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.geometry import Pose2D
from framework.observations import RangeObservation
from framework.recording import Recorder
from framework.runner import Runner
from framework.vehicles import VehicleState
from plugins.vehicle.avoidance import AvoidanceConfig, RangeReflex, arc_poses, free_travel_m
from plugins.vehicle.drive import DriveController, SimulatedDrive
from plugins.vehicle.kinematics import arc_step, footprint_rect
from plugins.vehicle.teleop import KeyboardRoute, KeyboardRouteConfig

RECT = footprint_rect(1.30, 0.72, 0.20)  # x -0.20 .. 1.10, y -0.36 .. 0.36
WALL_X = 5.0


def _inside(rect, pose: Pose2D, p: np.ndarray, widen: float = 0.0) -> bool:
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    dx, dy = p[0] - pose.x, p[1] - pose.y
    u, v = c * dx + s * dy, -s * dx + c * dy
    return rect[0] <= u <= rect[1] and rect[2] - widen <= v <= rect[3] + widen


def test_arc_poses_match_the_kinematics():
    for kappa in (0.0, 0.4, -0.64):
        s = np.linspace(-1.0, 2.0, 7)
        x, y, th = arc_poses(s, kappa)
        for k in range(len(s)):
            ref = arc_step(Pose2D(0, 0, 0), float(s[k]), kappa)
            assert math.isclose(x[k], ref.x, abs_tol=1e-12)
            assert math.isclose(y[k], ref.y, abs_tol=1e-12)
            assert math.isclose(math.remainder(th[k] - ref.theta, 2 * math.pi), 0, abs_tol=1e-12)


def test_free_travel_straight_is_the_gap_to_the_bumper_within_a_step():
    for gap in (0.0, 0.03, 0.26, 0.8):
        p = np.array([[RECT[1] + gap, 0.1]])
        d = free_travel_m(p, RECT, 0.0, 2.0, 0.05)
        assert gap - 0.05 - 1e-9 <= d <= gap + 1e-9
    # beside the car and not in its way: the whole range is free
    assert free_travel_m(np.array([[0.5, 0.5]]), RECT, 0.0, 2.0, 0.05) == 2.0
    # within the lateral margin ahead: blocks; beside the car already: does not
    assert free_travel_m(np.array([[1.6, 0.40]]), RECT, 0.0, 2.0, 0.05, 0.1) < 0.5
    assert free_travel_m(np.array([[0.5, 0.40]]), RECT, 0.0, 2.0, 0.05, 0.1) == 2.0
    assert free_travel_m(np.array([[0.5, 0.0]]), RECT, 0.0, 2.0, 0.05) == 0.0


@pytest.mark.parametrize("kappa", [0.0, 0.3, -0.6, 0.64])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_free_travel_equals_brute_force_on_random_points(kappa, direction):
    rng = np.random.default_rng(7)
    pts = rng.uniform([-3, -3], [3, 3], size=(60, 2))
    pts = pts[[not _inside(RECT, Pose2D(0, 0, 0), p, 0.1) for p in pts]]
    step, reach = 0.05, direction * 1.5
    d = free_travel_m(pts, RECT, kappa, reach, step, 0.1)
    n = int(math.ceil(1.5 / step))
    ref = 1.5
    for k in range(n + 1):
        s = min(k * step, 1.5) * direction
        pose = arc_step(Pose2D(0, 0, 0), s, kappa)
        if any(_inside(RECT, pose, p, 0.1) for p in pts):
            ref = 0.0 if k == 0 else (k - 1) * step
            break
    assert math.isclose(d, ref, abs_tol=1e-9)


def _obs(stamp_ns: int, points: np.ndarray) -> RangeObservation:
    """A view whose beams start at the vehicle origin and end at ``points``."""
    r = np.hypot(points[:, 0], points[:, 1])
    return RangeObservation(
        stamp_ns,
        "ir",
        origins_m=np.zeros((len(points), 2)),
        angles_rad=np.arctan2(points[:, 1], points[:, 0]),
        ranges_m=r,
        valid=np.ones(len(points), bool),
    )


def _reflex(latest: RangeObservation | None) -> tuple[RangeReflex, DriveController]:
    reflex = RangeReflex(AvoidanceConfig(), RECT, 0.9, 0.3, 0.5)
    reflex.bind(lambda name: latest if name == "ir" else None)
    return reflex, DriveController(SimulatedDrive())


def test_the_reflex_stops_within_the_stopping_distance_and_slows_before():
    at = Pose2D(0, 0, 0)
    for gap, expect in ((0.2, 0.0), (0.6, 2.5), (3.0, 4.7)):
        reflex, ctl = _reflex(_obs(0, np.array([[RECT[1] + gap, 0.0]])))
        ctl.speed_to(4.7)
        state = VehicleState(0, at, 0.5, 0.0)
        reflex.act(0, state, ctl, lambda t: at)
        assert ctl.speed_v == expect, gap
        assert reflex.blocked == (expect == 0.0)


def test_the_reflex_leaves_standing_reversing_and_clear_cars_alone():
    at = Pose2D(0, 0, 0)
    reflex, ctl = _reflex(_obs(0, np.array([[RECT[1] + 0.1, 0.0]])))
    assert reflex.act(0, VehicleState(0, at), ctl, lambda t: at) == []
    ctl.speed_to(-2.5)
    assert reflex.act(0, VehicleState(0, at, -0.2), ctl, lambda t: at) == []
    assert ctl.speed_v == -2.5
    reflex, ctl = _reflex(None)
    ctl.speed_to(4.7)
    assert reflex.act(0, VehicleState(0, at, 0.5), ctl, lambda t: at) == []


def test_remembered_readings_move_with_the_vehicle_and_expire():
    reflex, ctl = _reflex(_obs(0, np.array([[2.0, 0.0]])))
    ctl.speed_to(4.7)
    # the scan was taken at x = 0; 0.7 m later the wall is 0.2 m from the bumper
    reflex.act(int(0.7e9), VehicleState(0, Pose2D(0.7, 0, 0), 0.5), ctl, lambda t: Pose2D(0, 0, 0))
    assert ctl.speed_v == 0.0
    assert reflex.free_m < 0.25
    ctl.speed_to(4.7)
    reflex.act(int(2.0e9), VehicleState(0, Pose2D(0.7, 0, 0), 0.5), ctl, lambda t: Pose2D(0, 0, 0))
    assert ctl.speed_v == 4.7  # forgotten after memory_s


WALL_PIPELINE = """\
name: wall{seed}
world: wall.yaml
grid: {{resolution_m: 0.1, width_cells: 100, height_cells: 80, origin_m: [-3, -4]}}
vehicle:
  kind: car_like
  start_pose: [{x0}, {y0}, {heading}]
  route:
    kind: script
    commands:
      - {{at_s: 0.1, command: faster}}
      - {{at_s: 0.2, command: faster}}
      - {{at_s: 0.3, command: faster}}
      - {{at_s: 0.4, command: faster}}
      - {{at_s: 0.5, command: faster}}
      - {{at_s: 6.0, command: faster}}
      - {{at_s: 9.0, command: faster}}
  avoidance: {avoidance}
sensors:
  - {{name: pose, kind: true_pose, period_s: 0.1}}
  - {{name: ir, kind: ir_pentax, backend: sim, noise: true, period_s: 0.3, phase_s: {phase}}}
fusion: {{kind: global_grid}}
run: {{duration_s: 14.0, seed: {seed}}}
"""


def _wall_run(
    tmp: Path, plugins, seed: int, keyboard: bytes | None = None, avoid: bool = True
) -> Runner:
    (tmp / "wall.yaml").write_text(
        f"name: wall\nbounds_m: [-3, -4, 7, 4]\nobstacles:\n"
        f"  - {{kind: box, center_m: [{WALL_X + 0.25}, 0.0], size_m: [0.5, 6.0]}}\n"
    )
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(-1.0, 0.5), rng.uniform(-0.5, 0.5)
    heading, phase = rng.uniform(-10.0, 10.0), round(rng.uniform(0.0, 0.29), 2)
    path = tmp / f"wall{seed}.yaml"
    avoidance = "{sensor: ir, margin_m: 0.15}" if avoid else "null"
    text = WALL_PIPELINE.format(
        seed=seed, x0=x0, y0=y0, heading=heading, phase=phase, avoidance=avoidance
    )
    path.write_text(text)
    asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
    if keyboard is not None:
        asm.vehicle.route = KeyboardRoute(KeyboardRouteConfig(kind="keyboard"), _Keys(keyboard))
    runner = Runner(asm, Recorder("t", path=None), None)
    runner.run()
    return runner


class _Keys:
    """A key source that types ``data`` at the first read."""

    def __init__(self, data: bytes) -> None:
        self.data = data

    def read_available(self) -> bytes:
        data, self.data = self.data, b""
        return data


def _gap_to_wall(runner: Runner) -> float:
    """Least distance (m) from the footprint's corners to the wall face x = WALL_X."""
    v = runner.asm.vehicle
    pose = v.true_pose(runner.poses.last_stamp)
    x0, x1, y0, y1 = v.footprint_rect_m
    corners = pose.transform_points(np.array([[x, y] for x in (x0, x1) for y in (y0, y1)]))
    return float(WALL_X - corners[:, 0].max())


def test_driving_straight_at_a_wall_stops_short_in_every_seeded_run(plugins, tmp_path, capsys):
    gaps = []
    for seed in range(10):
        runner = _wall_run(tmp_path, plugins, seed)
        v = runner.asm.vehicle
        assert runner.events == [], (seed, runner.events)
        assert not v.stopped_by_collision
        assert abs(v.state(runner.poses.last_stamp).speed_m_s) < 1e-3, seed
        assert any(c.startswith("avoid: stop") for _, c in v.command_log), seed
        gaps.append(_gap_to_wall(runner))
    with capsys.disabled():
        print(f"\nstop gaps to the wall (m), seeds 0-9: {' '.join(f'{g:.3f}' for g in gaps)}")
    # short of the wall in every run, and not absurdly early (margin 0.15 m)
    assert min(gaps) > 0.0
    assert max(gaps) < 0.6


def test_the_keyboard_operator_is_stopped_too(plugins, tmp_path):
    runner = _wall_run(tmp_path, plugins, 3, keyboard=b"\x1b[A" * 5)  # five times "up"
    assert runner.events == []
    assert 0.0 < _gap_to_wall(runner) < 0.6
    assert [c for _, c in runner.asm.vehicle.command_log][:5] == ["speed_up"] * 5


def test_without_the_reflex_the_same_drive_hits_the_wall(plugins, tmp_path):
    runner = _wall_run(tmp_path, plugins, 0, avoid=False)
    assert len(runner.events) == 1 and "collision" in runner.events[0]
