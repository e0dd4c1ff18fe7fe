"""plan_path's answers when there is no path, and replanning round a new obstacle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.decisions import OCCUPIED
from framework.grid import GridGeometry
from framework.planning import (
    PlannerConfig,
    PlanningError,
    PlanStatus,
    Replanner,
    build_cost_map,
    plan_path,
)
from tests.framework.planning.reference import crossed_cells, dijkstra_cost

GEO = GridGeometry(0.1, 60, 40)


def _room(labels=None):
    lab = np.zeros(GEO.shape, np.uint8) if labels is None else labels
    prob = np.where(lab == OCCUPIED, 0.95, 0.1)
    return build_cost_map(lab, prob, GEO)


def test_start_or_goal_in_an_obstacle_or_outside() -> None:
    lab = np.zeros(GEO.shape, np.uint8)
    lab[20, 30] = OCCUPIED
    cm = _room(lab)
    cases = [
        ((3.05, 2.05), (0.5, 0.5), PlanStatus.START_BLOCKED, "start"),
        ((3.3, 2.05), (0.5, 0.5), PlanStatus.START_BLOCKED, "within 0.36 m"),
        ((0.5, 0.5), (3.05, 2.2), PlanStatus.GOAL_BLOCKED, "goal"),
        ((-0.1, 0.5), (0.5, 0.5), PlanStatus.START_OUTSIDE, "outside"),
        ((0.5, 0.5), (0.5, 4.0), PlanStatus.GOAL_OUTSIDE, "outside"),
    ]
    for start, goal, status, words in cases:
        result = plan_path(cm, start, goal)
        assert result.status is status and words in result.message, result
        assert not result.ok and math.isinf(result.cost_m) and len(result.cells) == 0
        with pytest.raises(PlanningError, match=status.value):
            result.raise_for_status()
    with pytest.raises(ValueError, match="finite"):
        plan_path(cm, (math.nan, 0.5), (0.5, 0.5))


def test_unreachable_goal_is_reported() -> None:
    lab = np.zeros(GEO.shape, np.uint8)
    lab[:, 30] = OCCUPIED  # a wall across the whole map
    result = plan_path(_room(lab), (0.5, 2.0), (5.5, 2.0))
    assert result.status is PlanStatus.UNREACHABLE and "no path" in result.message
    assert result.expanded == int((~_room(lab).forbidden[:, :30]).sum())


def _crossed(cm, points_m):
    cells = cm.geometry.world_to_cell_coords(points_m)
    out = set()
    for a, b in zip(cells[:-1], cells[1:], strict=True):
        out |= {(ix, iy) for ix, iy, _ in crossed_cells(a, b)}
    return out


def test_replans_when_a_new_obstacle_appears_on_the_path() -> None:
    lab = np.zeros(GEO.shape, np.uint8)
    cm = _room(lab)
    planner = Replanner((5.5, 2.0))
    first = planner.update(cm, (0.5, 2.0))
    assert first.ok and planner.last_reason == "first plan"
    assert planner.update(cm, (0.5, 2.0)) is first and planner.last_reason == "map unchanged"
    # a box right across the straight path
    lab2 = lab.copy()
    lab2[14:27, 28:33] = OCCUPIED
    cm2 = _room(lab2)
    assert planner.path_blocked(cm2)
    second = planner.update(cm2, (0.5, 2.0))
    assert planner.last_reason == "a new obstacle blocks the path" and planner.replans == 2
    assert second.ok and second.cost_m > first.cost_m
    s, t = tuple(second.cells[0]), tuple(second.cells[-1])
    assert second.cost_m == pytest.approx(dijkstra_cost(cm2.penalty, s, t) * 0.1, rel=1e-12)
    for poly in (second.raw_m, second.waypoints_m):
        assert not any(cm2.forbidden[iy, ix] for ix, iy in _crossed(cm2, poly))
    # the obstacle goes away again: the map changed, the plan returns to the first one
    third = planner.update(cm, (0.5, 2.0))
    assert planner.last_reason == "the map changed"
    assert third.cost_m == pytest.approx(first.cost_m, rel=1e-12)


def test_replanning_from_random_positions_stays_optimal() -> None:
    rng = np.random.default_rng(9)
    lab = np.zeros(GEO.shape, np.uint8)
    planner = Replanner((5.5, 3.5), PlannerConfig(inflation_radius_m=0.1))
    for _ in range(6):
        y, x = rng.integers(0, 36), rng.integers(5, 50)
        lab[y : y + 4, x : x + 4] = OCCUPIED
        cm = build_cost_map(lab, np.where(lab == OCCUPIED, 0.95, 0.1), GEO, planner.config)
        result = planner.update(cm, (0.25, 0.25))
        if not result.ok:
            continue
        s, t = tuple(result.cells[0]), tuple(result.cells[-1])
        assert result.cost_m == pytest.approx(dijkstra_cost(cm.penalty, s, t) * 0.1, rel=1e-12)
