"""A* against brute-force Dijkstra on small random grids (weights, unknown costs, walls)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.grid import GridGeometry
from framework.planning import PlannerConfig, build_cost_map, search_cells
from tests.framework.planning.maps import random_labels
from tests.framework.planning.reference import dijkstra_cost, line_cost

CONFIGS = [
    PlannerConfig(occupancy_weight=0.0, unknown_cost_per_m=0.0, inflation_radius_m=0.0),
    PlannerConfig(occupancy_weight=4.0, unknown_cost_per_m=2.0, inflation_radius_m=0.0),
    PlannerConfig(occupancy_weight=20.0, unknown_cost_per_m=0.3, inflation_radius_m=0.1),
    PlannerConfig(occupancy_weight=1.0, unknown_cost_per_m=9.0, inflation_radius_m=0.05),
]


def _free_cell(rng, forbidden):
    free = np.argwhere(~forbidden)
    iy, ix = free[rng.integers(len(free))]
    return int(ix), int(iy)


@pytest.mark.parametrize("case", range(60))
def test_astar_cost_is_optimal_against_dijkstra(case: int) -> None:
    rng = np.random.default_rng(case)
    w, h = int(rng.integers(3, 16)), int(rng.integers(3, 16))
    geo = GridGeometry(0.1, w, h)
    labels, prob = random_labels(rng, geo.shape, rng.uniform(0.0, 0.3), rng.uniform(0.0, 0.4))
    cm = build_cost_map(labels, prob, geo, CONFIGS[case % len(CONFIGS)])
    assert not cm.forbidden.all(), "the seed left no free cell: pick another case"
    s, t = _free_cell(rng, cm.forbidden), _free_cell(rng, cm.forbidden)
    want = dijkstra_cost(cm.penalty, s, t) * geo.resolution_m
    for heuristic in (True, False):
        got = search_cells(cm, s, t, heuristic=heuristic)
        if math.isinf(want):
            assert not got.found and math.isinf(got.cost_m)
            continue
        assert got.cost_m == pytest.approx(want, rel=1e-12, abs=1e-12)
        cells = got.cells
        assert tuple(cells[0]) == s and tuple(cells[-1]) == t
        steps = np.diff(cells, axis=0)
        assert (np.abs(steps).max(axis=1) == 1).all()
        assert not cm.forbidden[cells[:, 1], cells[:, 0]].any()
        for (x, y), (dx, dy) in zip(cells[:-1], steps, strict=True):
            if dx and dy:  # no cutting a forbidden corner
                assert not cm.forbidden[y, x + dx] and not cm.forbidden[y + dy, x]
        # the reported cost is the line integral along the centres (independent chords)
        centres = cells + 0.5
        assert got.cost_m == pytest.approx(line_cost(cm.penalty, centres) * 0.1, rel=1e-12)


def test_unreachable_goal_ends_with_no_path() -> None:
    geo = GridGeometry(0.1, 200, 200)
    labels = np.zeros(geo.shape, np.uint8)
    labels[90:111, 90] = labels[90:111, 110] = labels[90, 90:111] = labels[110, 90:111] = 1
    cm = build_cost_map(labels, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0))
    got = search_cells(cm, (5, 5), (100, 100))
    assert not got.found and math.isinf(got.cost_m)
    assert got.expanded == int((~cm.forbidden).sum()) - 19 * 19


def test_forbidden_or_outside_endpoints_raise() -> None:
    geo = GridGeometry(0.1, 5, 5)
    labels = np.zeros(geo.shape, np.uint8)
    labels[2, 2] = 1
    cm = build_cost_map(labels, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0))
    with pytest.raises(ValueError, match="forbidden"):
        search_cells(cm, (2, 2), (0, 0))
    with pytest.raises(ValueError, match="outside"):
        search_cells(cm, (0, 0), (5, 0))
