"""Smoothed paths: never touch a forbidden cell, never cost more when shortcut, and keep
the curvature of the waypoints within 1 / R_min."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.planning import PlannerConfig, build_cost_map, plan_path, polyline_cost_m
from plugins.vehicle.routes import Polyline, WaypointsRouteConfig
from tests.framework.planning.maps import boxes_map
from tests.framework.planning.reference import crossed_cells

R_MIN = PlannerConfig().min_turning_radius_m


def menger_curvatures(pts: np.ndarray) -> np.ndarray:
    """Curvature (1/m) of the circle through each three consecutive points."""
    a, b, c = pts[:-2], pts[1:-1], pts[2:]
    ab, bc, ca = b - a, c - b, a - c
    cross = np.abs(ab[:, 0] * (-ca[:, 1]) - ab[:, 1] * (-ca[:, 0]))
    lens = np.linalg.norm(ab, axis=1) * np.linalg.norm(bc, axis=1) * np.linalg.norm(ca, axis=1)
    return 2.0 * cross / lens


def assert_crosses_no_forbidden_cell(cm, points_m: np.ndarray) -> None:
    cells = cm.geometry.world_to_cell_coords(points_m)
    for a, b in zip(cells[:-1], cells[1:], strict=True):
        for ix, iy, _ in crossed_cells(a, b):
            assert cm.geometry.contains_cell(ix, iy), (a, b)
            assert not cm.forbidden[iy, ix], (a, b, ix, iy)


def _plans(n: int):
    for seed in range(n):
        rng = np.random.default_rng(100 + seed)
        geo, labels, prob = boxes_map(rng, 90, 70, 9)
        cm = build_cost_map(labels, prob, geo)
        free = np.argwhere(~cm.forbidden)
        s, t = free[rng.integers(len(free), size=2)]
        start = geo.cell_to_world(s[::-1])[0] + rng.uniform(-0.04, 0.04, 2)
        goal = geo.cell_to_world(t[::-1])[0] + rng.uniform(-0.04, 0.04, 2)
        yield seed, cm, plan_path(cm, start, goal)


@pytest.mark.parametrize("seed, cm, result", list(_plans(25)))
def test_paths_never_cross_a_forbidden_cell(seed, cm, result) -> None:
    if not result.ok:
        assert result.status.value == "unreachable"
        return
    s = result.smoothed
    assert not cm.forbidden[result.cells[:, 1], result.cells[:, 0]].any()
    for poly in (result.raw_m, s.shortcut_m, s.waypoints_m):
        assert_crosses_no_forbidden_cell(cm, poly)
    # shortcutting never costs more than the optimal cell path (start/goal legs included)
    assert polyline_cost_m(cm, s.shortcut_m) <= polyline_cost_m(cm, result.raw_m) * (1 + 1e-9)
    assert np.allclose(s.waypoints_m[[0, -1]], result.raw_m[[0, -1]])
    if s.curvature_ok and len(s.waypoints_m) >= 3:
        assert menger_curvatures(s.waypoints_m).max() <= (1.0 + 1e-6) / R_MIN


def test_most_random_plans_are_fully_smoothed() -> None:
    ok = [r.smoothed.curvature_ok for _, _, r in _plans(25) if r.ok]
    assert sum(ok) >= 0.7 * len(ok), (sum(ok), len(ok))


def test_a_wall_is_rounded_with_arcs_within_the_turning_radius() -> None:
    from framework.grid import GridGeometry

    geo = GridGeometry(0.1, 80, 50)
    labels = np.zeros(geo.shape, np.uint8)
    labels[0:30, 40] = 1  # a wall from the south edge to y = 3 m
    cm = build_cost_map(labels, np.full(geo.shape, 0.05), geo)
    result = plan_path(cm, (1.0, 1.0), (7.0, 1.0))
    s = result.smoothed
    assert s.curvature_ok and s.min_radius_m >= R_MIN
    k = menger_curvatures(s.waypoints_m)
    assert k.max() <= (1.0 + 1e-6) / R_MIN
    assert k.max() >= 0.9 / R_MIN  # it does turn as tight as it may
    assert_crosses_no_forbidden_cell(cm, s.waypoints_m)
    chords = np.linalg.norm(np.diff(s.waypoints_m, axis=0), axis=1)
    assert (chords[k.argmax() : k.argmax() + 2] <= 0.1 + 1e-9).all()


def test_waypoints_are_a_valid_vehicle_route() -> None:
    for _, _, result in _plans(5):
        if not result.ok:
            continue
        route = WaypointsRouteConfig(kind="waypoints", points_m=result.points_m(), speed_m_s=0.3)
        path = Polyline(route.points_m, loop=False)  # refuses repeated points
        assert path.total_m == pytest.approx(
            float(np.linalg.norm(np.diff(result.waypoints_m, axis=0), axis=1).sum())
        )


def test_a_corner_with_no_room_for_the_circle_is_reported_sharp() -> None:
    from framework.grid import GridGeometry

    geo = GridGeometry(0.1, 40, 40)  # a 4 x 4 m box with a hairpin round a wall
    labels = np.zeros(geo.shape, np.uint8)
    labels[0, :] = labels[-1, :] = labels[:, 0] = labels[:, -1] = 1
    labels[0:30, 20] = 1
    cm = build_cost_map(labels, np.zeros(geo.shape), geo)
    result = plan_path(cm, (1.0, 0.6), (3.0, 0.6))
    assert result.ok and not result.smoothed.curvature_ok
    assert len(result.smoothed.sharp_corners_m) >= 1
    assert not math.isinf(result.smoothed.cost_m)
    assert_crosses_no_forbidden_cell(cm, result.waypoints_m)


def test_out_of_budget_chain_splits_and_stays_valid(monkeypatch) -> None:
    from framework.planning import corner_circles

    monkeypatch.setattr(corner_circles, "TRIES_PER_CORNER", 0)
    monkeypatch.setattr(corner_circles, "_chain", lambda pts, *a: None)  # always "out of budget"
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [6.0, 3.0], [6.0, 6.0]])
    way, sharp, used = corner_circles.chain_circles(pts, [R_MIN], 0.1, lambda p: False)
    assert sharp == [1, 2, 3] and np.array_equal(way, pts) and math.isinf(used)
