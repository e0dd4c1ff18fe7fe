"""Route sources: the script executes at its times, pure pursuit follows its waypoints."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from plugins.vehicle.routes import Polyline, ScriptCommand, nearest_speed_level
from plugins.vehicle.sim_vehicle import CarLikeConfig, CarLikeVehicle

S = 1_000_000_000
MS = 1_000_000
SQUARE = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])


def make(route: dict[str, Any], **fields: Any) -> CarLikeVehicle:
    return CarLikeVehicle(
        CarLikeConfig.model_validate({"kind": "car_like", "route": route, **fields})
    )


def side_coordinates(p: np.ndarray, corners: np.ndarray) -> tuple[float, float]:
    """Cross-track error (distance to the closed polyline) and the distance along the
    nearest side from its start, metres (reference implementation)."""
    best = (math.inf, 0.0)
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        d = b - a
        u = float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0))
        e = float(np.hypot(*(a + u * d - p)))
        if e < best[0]:
            best = (e, u * float(np.hypot(*d)))
    return best


def test_script_commands_run_at_their_times() -> None:
    commands = [
        {"at_s": 2.0, "command": "steer_left"},
        {"at_s": 0.5, "command": "speed_up"},
        {"at_s": 1.005, "command": "speed_up"},  # off the 10 ms grid: runs at 1.01 s
        {"at_s": 4.0, "command": "stop"},
        {"at_s": 4.0, "command": "straight"},  # same time: in the order listed
        {"at_s": 6.0, "command": "steer_to", "angle_deg": 70.0},
    ]
    v = make({"kind": "script", "commands": commands})
    for k in range(1, 801):
        v.advance_to(k * 10 * MS)
    assert v.command_log == [
        (500 * MS, "speed_up"),
        (1010 * MS, "speed_up"),
        (2000 * MS, "steer_left"),
        (4000 * MS, "stop"),
        (4000 * MS, "straight"),
        (6000 * MS, "steer_to 70"),
    ]
    assert v.controller.speed_v == 0.0
    v2 = make({"kind": "script", "commands": commands}, history_s=10.0)
    v2.advance_to(8 * S)
    assert v2.state(500 * MS).speed_m_s == 0.0 and v2.state(510 * MS).speed_m_s > 0.0
    assert v2.state(2000 * MS).steering_rad == v2.state(0).steering_rad  # not before 2 s
    assert v2.state(2010 * MS).steering_rad > v2.state(2000 * MS).steering_rad
    assert math.degrees(v2.state(3100 * MS).steering_rad) == pytest.approx(30.0, abs=0.6)
    assert v2.state(4100 * MS).steering_rad < v2.state(4000 * MS).steering_rad  # straight
    assert math.degrees(v2.state(8 * S).steering_rad) + 85 == pytest.approx(70.0, abs=0.6)


def test_pure_pursuit_follows_a_square_with_bounded_cross_track_error() -> None:
    route = {
        "kind": "waypoints",
        "points_m": SQUARE.tolist(),
        "speed_m_s": 0.4,
        "lookahead_m": 1.5,
        "loop": True,
    }
    v = make(route)
    assert v.route.level_v == 3.7  # type: ignore[attr-defined]
    errors, settled = [], []
    for k in range(1, 2201):  # 110 s: 1.35 laps of 32 m at 0.394 m/s
        stamp = k * 50 * MS
        v.advance_to(stamp)
        p = v.state(stamp).pose
        e, along = side_coordinates(np.array([p.x, p.y]), SQUARE)
        errors.append(e)
        if 5.0 <= along <= 7.0 and stamp > 20 * S:
            settled.append(e)
    assert v.state(110 * S).wheel_travel_m > 1.3 * 32.0
    # The corners bound the error: at the 30 deg lock the minimum turning radius is
    # R = 0.9 / tan 30 = 1.56 m; even an ideal quarter circle of radius R tangent to both
    # sides strays R (1 - 1/sqrt 2) = 0.46 m from them, and the steering motor (30 deg/s)
    # needs 1 s to reach the lock. Measured: 0.40 m at the corners, 0.03 m 5..7 m along
    # each side once the overshoot after a corner has died out.
    assert max(errors) < 0.5
    assert len(settled) > 50 and max(settled) < 0.05


def test_open_path_ends_at_its_last_point() -> None:
    v = make(
        {"kind": "waypoints", "points_m": [[0, 0], [3, 0], [6, 1]], "speed_m_s": 0.5},
        start_pose=(0.0, 0.0, 0.0),
    )
    for k in range(1, 61):
        v.advance_to(k * S // 2)
    end = v.state(30 * S)
    assert end.speed_m_s == pytest.approx(0.0, abs=1e-9)
    assert math.hypot(end.pose.x - 6.0, end.pose.y - 1.0) < 0.05  # measured 0.4 mm
    assert [c for _, c in v.command_log] == ["speed_to 4.7 V", "stop", "straight"]


def test_nearest_speed_level() -> None:
    assert nearest_speed_level(0.4, 0.5) == 3.7
    assert nearest_speed_level(0.5, 0.5) == 4.7
    assert nearest_speed_level(0.01, 0.5) == 2.5
    assert nearest_speed_level(0.37, 0.5) == 3.5


def test_polyline_arc_length_and_projection() -> None:
    loop = Polyline([(0, 0), (2, 0), (2, 1)], loop=True)
    assert loop.total_m == pytest.approx(3.0 + math.sqrt(5.0))
    np.testing.assert_allclose(loop.point_at(2.5), [2.0, 0.5])
    np.testing.assert_allclose(loop.point_at(loop.total_m + 1.0), [1.0, 0.0])  # second lap
    assert loop.project(np.array([1.0, -0.3]), 0.0, 2.0) == pytest.approx(1.0)
    assert loop.project(np.array([1.0, -0.3]), loop.total_m, loop.total_m + 2) == pytest.approx(
        loop.total_m + 1.0
    )
    line = Polyline([(0, 0), (1, 0)], loop=False)
    np.testing.assert_allclose(line.point_at(5.0), [1.0, 0.0])
    with pytest.raises(ValueError, match="zero-length"):
        Polyline([(0, 0), (0, 0)], loop=False)


def test_script_command_validation() -> None:
    with pytest.raises(ValidationError, match="angle_deg"):
        ScriptCommand(at_s=0.0, command="steer_to")
    with pytest.raises(ValidationError, match="angle_deg"):
        ScriptCommand(at_s=0.0, command="stop", angle_deg=10.0)
    with pytest.raises(ValidationError):
        ScriptCommand(at_s=0.0, command="fly")  # type: ignore[arg-type]
