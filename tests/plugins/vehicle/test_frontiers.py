"""Frontiers and the cost to reach them (issue 9 item 3): the frontier definition by brute
force, the cost-to-go against the planner's own A* on random maps, the choice rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import GridGeometry
from framework.planning import PlannerConfig, build_cost_map, search_cells
from plugins.vehicle.frontiers import (
    choose_frontier,
    cost_to_go,
    frontier_mask,
    goal_near,
    reach_cost,
)


def _random_labels(rng: np.random.Generator, shape=(20, 25)) -> np.ndarray:
    return rng.choice([EMPTY, OCCUPIED, UNKNOWN], size=shape, p=[0.6, 0.15, 0.25]).astype(np.uint8)


def test_frontier_cells_are_empty_cells_with_an_unknown_neighbour():
    rng = np.random.default_rng(3)
    for _ in range(5):
        lab = _random_labels(rng)
        got = frontier_mask(lab)
        h, w = lab.shape
        for iy in range(h):
            for ix in range(w):
                nb = lab[max(iy - 1, 0) : iy + 2, max(ix - 1, 0) : ix + 2]
                assert got[iy, ix] == (lab[iy, ix] == EMPTY and (nb == UNKNOWN).any())


def test_small_frontier_groups_and_disallowed_cells_are_dropped():
    lab = np.full((10, 10), EMPTY, np.uint8)
    lab[2, 2] = UNKNOWN  # a hole: 8 frontier cells around it
    lab[:, 9] = UNKNOWN  # an edge: 10 frontier cells in column 8
    assert frontier_mask(lab).sum() == 18
    assert frontier_mask(lab, min_cells=9).sum() == 10
    allowed = np.ones_like(lab, bool)
    allowed[:5] = False
    assert frontier_mask(lab, allowed).sum() == 5


@pytest.mark.parametrize("seed", range(8))
def test_cost_to_go_equals_the_planners_a_star(seed):
    rng = np.random.default_rng(seed)
    lab = _random_labels(rng)
    geo = GridGeometry(0.1, 25, 20)
    prob = rng.uniform(0, 1, lab.shape)
    cm = build_cost_map(lab, prob, geo, PlannerConfig(inflation_radius_m=0.0))
    free = np.argwhere(~cm.forbidden)
    sy, sx = free[rng.integers(len(free))]
    g = cost_to_go(cm, (int(sx), int(sy)))
    for ty, tx in free[rng.choice(len(free), 10, replace=False)]:
        path = search_cells(cm, (int(sx), int(sy)), (int(tx), int(ty)))
        assert math.isclose(g[ty, tx], path.cost_m, rel_tol=1e-9) or (
            math.isinf(g[ty, tx]) and math.isinf(path.cost_m)
        )
    assert np.isinf(g[cm.forbidden]).all()


def test_reach_cost_and_goal_near_are_the_least_within_the_disc():
    rng = np.random.default_rng(0)
    g = rng.uniform(0, 10, (15, 15))
    g[rng.uniform(size=g.shape) < 0.3] = np.inf
    r = 2.5
    reach = reach_cost(g, r)
    for iy in range(15):
        for ix in range(15):
            yy, xx = np.mgrid[0:15, 0:15]
            near = np.hypot(xx - ix, yy - iy) <= r
            assert math.isclose(reach[iy, ix], g[near].min(), rel_tol=1e-6) or (
                math.isinf(reach[iy, ix]) and math.isinf(g[near].min())
            )
            if np.isfinite(reach[iy, ix]):
                gx, gy = goal_near(g, (ix, iy), r)
                assert math.isclose(g[gy, gx], g[near].min())


def test_the_nearest_frontier_wins_and_heading_breaks_the_tie():
    geo = GridGeometry(0.1, 40, 10)
    lab = np.full(geo.shape, EMPTY, np.uint8)
    lab[:, 0] = UNKNOWN  # frontier on the west, 1.9 m from the middle ...
    lab[:, 39] = UNKNOWN  # ... and on the east, 1.9 m too
    cm = build_cost_map(lab, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0.0))
    g = cost_to_go(cm, (20, 5))
    front = frontier_mask(lab)
    east = choose_frontier(front, g, geo, (2.05, 0.55), 0.0, 0.0, 1.0)
    west = choose_frontier(front, g, geo, (2.05, 0.55), math.pi, 0.0, 1.0)
    assert east is not None and east.frontier[0] == 38
    assert west is not None and west.frontier[0] == 1
    g_moved = cost_to_go(cm, (10, 5))  # closer to the west: it wins whatever the heading
    near = choose_frontier(front, g_moved, geo, (1.05, 0.55), 0.0, 0.0, 0.1)
    assert near is not None and near.frontier[0] == 1
    assert choose_frontier(np.zeros_like(front), g, geo, (2.05, 0.55), 0.0, 0.0, 1.0) is None
