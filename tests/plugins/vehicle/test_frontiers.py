"""Frontiers and the cost to reach them (issue 9 item 3): the frontier definition by brute
force, the cost-to-go against the planner's own A* on random maps, the choice rule; the
viewpoints: arrival headings along the cheapest paths, the bumper and the line of sight, the
goal a viewpoint aimed at the frontier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import GridGeometry
from framework.planning import PlannerConfig, build_cost_map, search_cells
from plugins.vehicle.frontiers import (
    ViewReach,
    approach_headings,
    choose_frontier,
    clear_line,
    cost_and_parents,
    cost_to_go,
    frontier_mask,
    goal_near,
    reach_cost,
    viewpoints,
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


# -- viewpoints ---------------------------------------------------------------------------------


def _open(geo: GridGeometry, inflation_m: float = 0.0):
    lab = np.full(geo.shape, EMPTY, np.uint8)
    cm = build_cost_map(
        lab, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=inflation_m)
    )
    return lab, cm


def test_approach_headings_follow_the_cheapest_path_back():
    geo = GridGeometry(0.1, 30, 30)
    lab, cm = _open(geo)
    lab[5:25, 15] = OCCUPIED  # a wall north-south: the far side is reached round its ends
    cm = build_cost_map(lab, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0.0))
    g, parent = cost_and_parents(cm, (5, 15))
    heading = approach_headings(parent, 0.7, steps=4)
    assert heading[15, 5] == pytest.approx(0.7)  # the start keeps the car's heading
    assert heading[15, 7] == pytest.approx(0.7)  # and so do cells fewer than 4 steps out
    assert heading[15, 9] == pytest.approx(0.0)  # 4 steps out: the direction from the start
    assert heading[19, 9] == pytest.approx(math.pi / 4)  # 4 diagonal steps
    assert heading[15, 12] == pytest.approx(0.0)  # straight east along the row
    assert heading[22, 5] == pytest.approx(math.pi / 2)  # straight north up the column
    # east of the wall, level with the start: the path went round the wall's north end
    # (row 24, nearer than its south end, row 5) and came down to it, heading south-east
    assert -math.pi / 2 - 0.1 < heading[15, 20] < -0.1
    assert np.isfinite(g[15, 20]) and g[15, 20] > 1.5


def test_a_viewpoint_is_aimed_along_its_arrival_heading_with_the_bumper_and_beams_clear():
    geo = GridGeometry(0.1, 60, 20)
    lab, cm = _open(geo)
    g, parent = cost_and_parents(cm, (5, 10))
    heading = approach_headings(parent, 0.0)
    pts = viewpoints(g, heading, cm, lab == OCCUPIED, 1.8, 1.1, min_travel_m=0.6)
    # look cell 18 cells east of its viewpoint, along row 10
    assert pts.cost_m[10, 5 + 18] == np.inf  # the start itself is no viewpoint (min travel)
    costs, srcs = pts.aimed_at(10 * geo.width + 12 + 18)
    assert (int(srcs[0]) % geo.width, int(srcs[0]) // geo.width) == (12, 10)  # the cheapest
    assert list(costs) == sorted(costs)
    assert pts.cost_m[10, 30] == pytest.approx(g[10, 12])
    # a wall at column 40: no viewpoint looks through it, none has its bumper in it
    lab[:, 40] = OCCUPIED
    cm = build_cost_map(lab, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0.0))
    g, parent = cost_and_parents(cm, (5, 10))
    pts = viewpoints(g, approach_headings(parent, 0.0), cm, lab == OCCUPIED, 1.8, 1.1, 0.6)
    assert not np.isfinite(pts.cost_m[:, 41:]).any()
    cols = [int(s) % geo.width for s in pts.src]
    assert max(cols) + 11 < 40  # every bumper stays west of the wall


def test_the_goal_is_a_viewpoint_short_of_the_frontier_not_the_frontier():
    geo = GridGeometry(0.1, 60, 20)
    lab, cm = _open(geo)
    lab[:, 45:] = UNKNOWN  # the frontier: column 44, 3.9 m east of the car
    cm = build_cost_map(lab, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0.0))
    g, parent = cost_and_parents(cm, (5, 10))
    front = frontier_mask(lab)
    pts = viewpoints(g, approach_headings(parent, 0.0), cm, lab == OCCUPIED, 1.8, 1.1, 0.6)
    plain = choose_frontier(front, g, geo, (0.55, 1.05), 0.0, 0.5, 1.0)
    viewed = choose_frontier(
        front, g, geo, (0.55, 1.05), 0.0, 0.5, 1.0, ViewReach(pts, 0.6, 5.0, lab == OCCUPIED)
    )
    assert plain is not None and viewed is not None
    assert plain.goal[0] >= 39  # within 0.5 m of the frontier: the nose 1.1 m beyond it
    assert viewed.frontier[0] == 44
    # aimed at it: the look cell 1.8 m ahead of the goal lies within 0.6 m of the frontier
    assert abs(viewed.goal[0] + 18 - viewed.frontier[0]) <= 6 and viewed.goal[0] <= 32
    assert viewed.cost_m == pytest.approx(g[viewed.goal[1], viewed.goal[0]])


def test_a_frontier_no_viewpoint_looks_at_is_still_reached_last():
    # a dead end 0.4 m deep north of a corridor: no path arrives aimed into it, and the
    # corridor's viewpoints whose look cells lie within 0.6 m of it (aimed east along the
    # corridor) would see it only through the wall: it is reached as without viewpoints,
    # at the penalty (before the line-of-sight check, a viewpoint 2.1 m short of the stub's
    # foot was chosen at 0.6 m and the frontier dropped as visited, unseen)
    geo = GridGeometry(0.1, 40, 20)
    lab = np.full(geo.shape, OCCUPIED, np.uint8)
    lab[5:8, 2:38] = EMPTY  # an east-west corridor
    lab[8:12, 30] = EMPTY  # a one-cell stub north ...
    lab[12, 30] = UNKNOWN  # ... ending in the unknown
    cm = build_cost_map(lab, np.zeros(geo.shape), geo, PlannerConfig(inflation_radius_m=0.0))
    g, parent = cost_and_parents(cm, (3, 6))
    pts = viewpoints(g, approach_headings(parent, 0.0), cm, lab == OCCUPIED, 1.8, 1.1, 0.6)
    front = frontier_mask(lab)
    assert front.sum() == 1
    seen_bound = reach_cost(pts.cost_m, 6.0)[11, 30]
    assert seen_bound < 1.0  # a look cell within 0.6 m, through the wall
    got = choose_frontier(
        front, g, geo, (0.35, 0.65), 0.0, 0.5, 0.0, ViewReach(pts, 0.6, 5.0, lab == OCCUPIED)
    )
    assert got is not None and got.frontier == (30, 11)
    assert got.score_m == pytest.approx(reach_cost(g, 5.0)[11, 30] + 5.0)
    assert math.hypot(got.goal[0] - 30, got.goal[1] - 11) <= 5.0  # at the frontier itself
    # with nothing in the way the same viewpoints count: the wall's cells made empty
    open_lab = lab.copy()
    open_lab[8:12, 2:38] = EMPTY
    front2 = frontier_mask(open_lab) & front
    seen = choose_frontier(
        front2, g, geo, (0.35, 0.65), 0.0, 0.5, 0.0, ViewReach(pts, 0.6, 5.0, open_lab == OCCUPIED)
    )
    assert seen is not None and seen.score_m == pytest.approx(seen_bound)


def test_clear_line_samples_every_half_cell():
    blocked = np.zeros((10, 10), bool)
    blocked[5, 5] = True
    assert not clear_line(blocked, (2, 2), (8, 8))  # the diagonal through (5, 5)
    assert clear_line(blocked, (2, 3), (8, 3))
    assert not clear_line(blocked, (5, 5), (5, 5))  # the end cells count too
    assert not clear_line(blocked, (5, 0), (5, 9))


def test_clear_line_does_not_slip_between_the_corners_of_a_diagonal_wall():
    blocked = np.zeros((10, 10), bool)
    for i in range(10):
        blocked[i, 9 - i] = True  # an 8-connected wall from (9, 0) to (0, 9)
    assert not clear_line(blocked, (0, 0), (9, 9))  # half-cell samples step (4,4) -> (5,5)
    assert not clear_line(blocked, (0, 0), (6, 8))
    assert clear_line(blocked, (0, 0), (3, 4))  # short of it


@pytest.mark.parametrize("seed", range(8))
def test_the_viewpoint_choice_is_the_exact_least_score(seed):
    # random walls, unknown patches and penalties: choose_frontier's score equals a brute
    # force over every frontier cell of min(plain reach + penalty, the cheapest viewpoint
    # aimed within the radius whose line to the cell is clear) + the heading term
    rng = np.random.default_rng(seed)
    geo = GridGeometry(0.1, 40, 30)
    lab = rng.choice([EMPTY, OCCUPIED, UNKNOWN], size=geo.shape, p=[0.75, 0.1, 0.15])
    lab = lab.astype(np.uint8)
    lab[12:18, 2:8] = EMPTY
    cm = build_cost_map(
        lab, rng.uniform(0, 0.5, geo.shape), geo, PlannerConfig(inflation_radius_m=0.0)
    )
    g, parent = cost_and_parents(cm, (4, 15))
    blocked = lab == OCCUPIED
    pts = viewpoints(g, approach_headings(parent, 0.3, 3), cm, blocked, 0.9, 0.2, 0.2)
    front = frontier_mask(lab)
    view = ViewReach(pts, 0.5, 3.0, blocked)
    got = choose_frontier(front, g, geo, (0.45, 1.55), 0.3, 0.3, 0.7, view)
    reach = reach_cost(g, 3.0) + 3.0
    best = math.inf
    for iy, ix in zip(*np.nonzero(front), strict=True):
        true = reach[iy, ix]
        for look, cost, src in zip(pts.look, pts.cost, pts.src, strict=True):
            lx, ly = int(look) % geo.width, int(look) // geo.width
            if abs(lx - ix) > 5 or abs(ly - iy) > 5 or math.hypot(lx - ix, ly - iy) > 5 + 1e-9:
                continue
            if cost < true and clear_line(blocked, (int(src) % 40, int(src) // 40), (ix, iy)):
                true = cost
        bearing = math.atan2((iy + 0.5) * 0.1 - 1.55, (ix + 0.5) * 0.1 - 0.45)
        turn = abs((bearing - 0.3 + math.pi) % (2 * math.pi) - math.pi)
        best = min(best, true + 0.7 * turn)
    if not math.isfinite(best):
        assert got is None
    else:
        assert got is not None and got.score_m == pytest.approx(best, abs=1e-5)
