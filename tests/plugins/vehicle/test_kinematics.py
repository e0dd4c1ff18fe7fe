"""Bicycle kinematics about the rear axle: exact arcs and lines, footprint, motor lag."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from framework.geometry import Pose2D, wrap_angle
from plugins.vehicle.kinematics import (
    MAX_STEERING_DEG,
    WHEELBASE_M,
    MotionSegment,
    arc_step,
    curvature,
    footprint_corners,
    footprint_rect,
    lag_distance,
    lag_speed,
    turning_radius,
)


def _drive(pose: Pose2D, ds: float, kappa: float, n: int) -> list[Pose2D]:
    poses = [pose]
    for _ in range(n):
        poses.append(arc_step(poses[-1], ds, kappa))
    return poses


@pytest.mark.parametrize("heading_deg", [0.0, 37.0, 135.0, -100.0])
@pytest.mark.parametrize("ds", [0.005, -0.005])  # forward and backward
def test_straight_line_is_exact(heading_deg: float, ds: float) -> None:
    th = math.radians(heading_deg)
    start = Pose2D(1.5, -2.0, th)
    n = 2000
    end = _drive(start, ds, 0.0, n)[-1]
    travel = n * ds
    assert end.x == pytest.approx(1.5 + travel * math.cos(th), abs=1e-9)
    assert end.y == pytest.approx(-2.0 + travel * math.sin(th), abs=1e-9)
    assert end.theta == pytest.approx(th, abs=1e-12)


@pytest.mark.parametrize("delta_deg", [30.0, 12.5, -30.0, -7.0])  # left and right
@pytest.mark.parametrize("direction", [1.0, -1.0])  # forward and backward
def test_constant_steering_drives_the_analytic_circle(delta_deg: float, direction: float) -> None:
    delta = math.radians(delta_deg)
    r = turning_radius(delta)
    assert r == pytest.approx(WHEELBASE_M / math.tan(delta))
    start = Pose2D(0.3, 0.7, math.radians(20.0))
    n = 997  # not a round number: the steps do not line up with anything
    ds = direction * 2.0 * math.pi * abs(r) / n
    poses = _drive(start, ds, curvature(delta), n)
    end = poses[-1]
    assert math.hypot(end.x - start.x, end.y - start.y) < 1e-6
    assert abs(wrap_angle(end.theta - start.theta)) < 1e-6
    cx, cy = start.x - r * math.sin(start.theta), start.y + r * math.cos(start.theta)
    for k, p in enumerate(poses):
        assert math.hypot(p.x - cx, p.y - cy) == pytest.approx(abs(r), abs=1e-9)
        assert wrap_angle(p.theta - (start.theta + k * ds / r)) == pytest.approx(0.0, abs=1e-9)
    # left turns (delta > 0) turn counter-clockwise when driving forward
    assert math.copysign(1.0, wrap_angle(poses[5].theta - start.theta)) == math.copysign(
        1.0, delta * direction
    )


@given(
    x=st.floats(-10, 10),
    th=st.floats(-math.pi, math.pi),
    ds=st.floats(-2, 2),
    kappa=st.floats(0.01, 2.0) | st.floats(-2.0, -0.01),
)
def test_arc_step_matches_the_textbook_formula(
    x: float, th: float, ds: float, kappa: float
) -> None:
    r, dth = 1.0 / kappa, kappa * ds
    p = arc_step(Pose2D(x, 1.0, th), ds, kappa)
    assert p.x == pytest.approx(x + r * (math.sin(th + dth) - math.sin(th)), abs=1e-9)
    assert p.y == pytest.approx(1.0 + r * (math.cos(th) - math.cos(th + dth)), abs=1e-9)
    assert wrap_angle(p.theta - th - dth) == pytest.approx(0.0, abs=1e-12)


def test_straight_line_limit_is_continuous() -> None:
    start = Pose2D(0.0, 0.0, 0.4)
    line = arc_step(start, 1.0, 0.0)
    for kappa in (1e-13, 1e-9, 1e-6):
        p = arc_step(start, 1.0, kappa)
        assert math.hypot(p.x - line.x, p.y - line.y) <= kappa  # offset ~ kappa / 2


def test_steering_limit_gives_the_minimum_turning_radius() -> None:
    r_min = turning_radius(math.radians(MAX_STEERING_DEG))
    assert r_min == pytest.approx(0.90 / math.tan(math.radians(30.0)))
    assert r_min == pytest.approx(1.5588, abs=1e-4)
    assert turning_radius(0.0) == math.inf


def test_footprint_about_the_rear_axle() -> None:
    rect = footprint_rect()
    assert rect == pytest.approx((-0.20, 1.10, -0.36, 0.36))
    corners = footprint_corners(Pose2D(1.0, 2.0, math.pi / 2), rect)
    # heading +y: the front bumper is 1.10 m up, the rear 0.20 m down
    np.testing.assert_allclose(
        corners, [[1.36, 1.8], [1.36, 3.1], [0.64, 3.1], [0.64, 1.8]], atol=1e-12
    )


def test_lag_distance_is_the_integral_of_lag_speed() -> None:
    v0, vc, tau, t = 0.1, 0.5, 0.3, 0.7
    ts = np.linspace(0.0, t, 200_001)
    speeds = np.array([lag_speed(v0, vc, tau, s) for s in ts])
    integral = float(np.sum(0.5 * (speeds[1:] + speeds[:-1]) * np.diff(ts)))
    assert lag_distance(v0, vc, tau, t) == pytest.approx(integral, abs=1e-10)
    assert lag_speed(v0, vc, tau, tau) == pytest.approx(vc + (v0 - vc) / math.e)
    assert lag_speed(v0, vc, 0.0, 0.1) == vc and lag_distance(v0, vc, 0.0, 0.1) == vc * 0.1
    assert lag_distance(0.4, 0.0, tau, 1e6) == pytest.approx(0.4 * tau)  # coasting distance


def test_motion_segment_steering_stops_at_the_limits() -> None:
    seg = MotionSegment(0.0, 0.0, 0.3, 114.0, 30.0, (55.0, 115.0), 0.1)
    assert seg.steering_deg(0.02) == pytest.approx(114.6)
    assert seg.steering_deg(0.1) == 115.0
    assert seg.kappa(WHEELBASE_M, 85.0) == pytest.approx(curvature(math.radians(29.5)))
