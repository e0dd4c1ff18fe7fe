"""Frontiers on the decided global map and the cost to reach them (issue 9 item 3).

A *frontier cell* is a decided-empty cell with an unknown cell among its 8 neighbours (both
from the decided global map: never-observed cells are unknown); frontier cells connected
(8-neighbourhood) into a group of fewer than ``min_cells`` are ignored (a lone hole in the
observed area is no boundary worth a trip).

The cost to reach a cell is its planned path cost in metres from the vehicle's cell
(:func:`cost_to_go`: Dijkstra over the planner's cost map, so exactly the cost A* would
report for that goal). A frontier cell is *reachable* if an allowed cell within
``goal_radius_m`` of it has a finite cost: the cells right at a wall's frontier are often
inside the inflation, and the IR array sees the frontier from there anyway. The goal for a
frontier is the cheapest such cell.

*Viewpoints* (:func:`viewpoints`): the planner plans the rear axle, 1.1 m behind the front
bumper, and the IR array looks ahead of the bumper, so a goal at the frontier itself has
the car's nose past it, in the wall behind it as often as not, and the front sensors never
aimed at it. A viewpoint is a reachable cell together with the heading the cheapest path
arrives in (the direction from the cell ``approach_steps`` cells back along that path);
from it the array is aimed at the *look cell* ``view_distance_m`` ahead; the cells out to
``body_m`` ahead (the front bumper) must be allowed, and none beyond out to the look cell
decided occupied (the beams' line of sight). With viewpoints, a frontier cell is
reached from the cheapest viewpoint whose look cell lies within ``view_radius_m`` of it
and whose line to it crosses no decided-occupied cell; a frontier no viewpoint looks at
is reached as above at ``unseen_penalty_m`` extra, so it is still a goal, only the last.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import cv2
import numpy as np

from framework.decisions import EMPTY, UNKNOWN
from framework.grid import GridGeometry
from framework.planning import CostMap
from framework.planning._kernels import astar_kernel


def frontier_mask(
    labels: np.ndarray, allowed: np.ndarray | None = None, min_cells: int = 1
) -> np.ndarray:
    """Bool ``(height, width)``: frontier cells (module doc) where ``allowed`` (default:
    everywhere), in groups of at least ``min_cells``."""
    lab = np.asarray(labels)
    unknown = (lab == UNKNOWN).astype(np.uint8)
    near_unknown = cv2.dilate(unknown, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT)
    mask = (lab == EMPTY) & (near_unknown > 0)
    if allowed is not None:
        mask &= allowed
    if min_cells > 1 and mask.any():
        n, comp, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        big = stats[:, cv2.CC_STAT_AREA] >= min_cells
        big[0] = False
        mask = big[comp]
    return mask


def cost_to_go(cost_map: CostMap, start: tuple[int, int]) -> np.ndarray:
    """Least path cost (metres, ``inf`` where unreachable) from cell ``start`` ``(ix, iy)``
    to every cell, ``(height, width)``: the planner's A* without a goal or heuristic
    (Dijkstra), so the same step costs (:mod:`framework.planning.search`)."""
    return cost_and_parents(cost_map, start)[0]


def cost_and_parents(cost_map: CostMap, start: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cost_to_go` and, per cell, the flat index of the cell before it on its
    cheapest path (``(height, width)`` int64, -1 at the start and where unreachable)."""
    geo = cost_map.geometry
    ix, iy = start
    if not geo.contains_cell(ix, iy) or cost_map.forbidden[iy, ix]:
        raise ValueError(f"start cell {start} is outside the grid or forbidden")
    g, parent, _ = astar_kernel(
        cost_map.penalty.reshape(-1), geo.width, geo.height, iy * geo.width + ix, -1, False
    )
    return g.reshape(geo.shape) * geo.resolution_m, parent.reshape(geo.shape)


def approach_headings(parent: np.ndarray, start_heading_rad: float, steps: int = 5) -> np.ndarray:
    """Per cell, the heading (rad, map frame) its cheapest path arrives in: the direction
    from the cell ``steps`` cells back along the path. Cells fewer than ``steps`` from the
    start keep ``start_heading_rad``: a car cannot turn much in that (0.5 m turns it at
    most 18 deg at R_min 1.56 m); so do unreachable cells, which have no path (``parent``
    as :func:`cost_and_parents` gives it: -1 at the start and where unreachable)."""
    h, w = parent.shape
    flat = parent.reshape(-1)
    here = np.arange(h * w, dtype=np.int64)
    back = here.copy()
    taken = np.zeros(h * w, dtype=np.int64)
    for _ in range(steps):
        prev = flat[back]
        moved = prev >= 0
        back = np.where(moved, prev, back)
        taken += moved
    dx = (here % w - back % w).astype(np.float64)
    dy = (here // w - back // w).astype(np.float64)
    out = np.arctan2(dy, dx)
    out[taken < steps] = start_heading_rad  # the chain ran into the start before ``steps``
    return out.reshape(h, w)


@dataclass(frozen=True, slots=True)
class Viewpoints:
    """Per look cell (``(height, width)``): the least path cost (m, ``inf`` where no
    viewpoint looks) of a viewpoint aimed at it; and every viewpoint, sorted by look cell
    (flat index) and cost: ``look``, ``cost`` (m), ``src`` (its own flat cell index)."""

    cost_m: np.ndarray
    look: np.ndarray
    cost: np.ndarray
    src: np.ndarray

    def aimed_at(self, look_flat: int) -> tuple[np.ndarray, np.ndarray]:
        """``(costs, flat source cells)`` of every viewpoint aimed at that look cell,
        cheapest first."""
        lo, hi = np.searchsorted(self.look, [look_flat, look_flat + 1])
        return self.cost[lo:hi], self.src[lo:hi]


def viewpoints(
    g: np.ndarray,
    heading: np.ndarray,
    cost_map: CostMap,
    blocked: np.ndarray,
    view_distance_m: float,
    body_m: float,
    min_travel_m: float = 0.0,
) -> Viewpoints:
    """The viewpoints (module doc) of the reachable cells: cost ``g`` (m), arrival
    ``heading`` (rad, :func:`approach_headings`), look cell ``view_distance_m`` ahead; the
    cells out to ``body_m`` ahead allowed in ``cost_map``, those beyond out to the look
    cell not ``blocked`` (bool ``(height, width)``: the decided-occupied cells). Cells of
    cost under ``min_travel_m`` are no viewpoints: a goal the car already stands at shows
    it nothing new (a frontier seen from there is one between its beams)."""
    geo = cost_map.geometry
    h, w = g.shape
    iy, ix = np.nonzero(np.isfinite(g) & np.isfinite(heading) & (g >= min_travel_m))
    cost = np.full(h * w, np.inf)
    none = Viewpoints(cost.reshape(h, w), np.empty(0, np.int64), np.empty(0), np.empty(0, np.int64))
    if len(ix) == 0:
        return none
    th = heading[iy, ix]
    c, s = np.cos(th), np.sin(th)

    def ahead(d_m: float) -> tuple[np.ndarray, np.ndarray]:
        d = d_m / geo.resolution_m
        return np.floor(ix + 0.5 + d * c).astype(np.int64), np.floor(iy + 0.5 + d * s).astype(
            np.int64
        )

    ok = np.ones(len(ix), bool)
    n = int(math.ceil(view_distance_m / (0.5 * geo.resolution_m)))
    px, py = ix, iy
    for d_m in np.linspace(view_distance_m / n, view_distance_m, n):
        # every half cell out to the look cell: inside the grid, no decided-occupied cell
        # in the way of the beams, and out to the bumper no forbidden one for the body; a
        # diagonal step also tests both cells beside it (no slipping between the corners
        # of a diagonal wall)
        sx, sy = ahead(float(d_m))
        ok &= (sx >= 0) & (sy >= 0) & (sx < w) & (sy < h)
        sx, sy = np.clip(sx, 0, w - 1), np.clip(sy, 0, h - 1)
        bad = cost_map.forbidden if d_m <= body_m else blocked
        ok &= ~bad[sy, sx] & ~bad[py, sx] & ~bad[sy, px]
        px, py = sx, sy
    lx, ly = ahead(view_distance_m)
    if not ok.any():
        return none
    look = ly[ok] * w + lx[ok]
    vc = g[iy[ok], ix[ok]]
    src = iy[ok] * w + ix[ok]
    order = np.lexsort((vc, look))  # by look cell, cheapest first
    look, vc, src = look[order], vc[order], src[order]
    first = np.ones(len(look), bool)
    first[1:] = look[1:] != look[:-1]
    cost[look[first]] = vc[first]
    return Viewpoints(cost.reshape(h, w), look, vc, src)


def disc(radius_cells: float) -> np.ndarray:
    """Structuring element (uint8) of the offsets within ``radius_cells`` of the centre."""
    h = int(math.floor(radius_cells))
    d = np.arange(-h, h + 1)
    return (np.hypot(d[:, None], d[None, :]) <= radius_cells + 1e-9).astype(np.uint8)


@dataclass(frozen=True, slots=True)
class FrontierChoice:
    """The chosen frontier cell and the goal cell to plan to (``(ix, iy)`` each), the goal's
    path cost (m) and the score it was chosen by (cost plus the heading term, m)."""

    frontier: tuple[int, int]
    goal: tuple[int, int]
    cost_m: float
    score_m: float


def reach_cost(g: np.ndarray, radius_cells: float) -> np.ndarray:
    """Per cell, the least of ``g`` within ``radius_cells`` (a grey erosion by a disc)."""
    src = np.where(np.isfinite(g), g, np.float32(3e38)).astype(np.float32)
    out = cv2.erode(src, disc(radius_cells), borderType=cv2.BORDER_CONSTANT, borderValue=3e38)
    return np.where(out >= 1e38, np.inf, out.astype(np.float64))


def goal_near(g: np.ndarray, cell: tuple[int, int], radius_cells: float) -> tuple[int, int]:
    """The cell of least ``g`` within ``radius_cells`` of ``cell`` (``(ix, iy)``)."""
    ix, iy = cell
    h = int(math.floor(radius_cells))
    y0, y1 = max(iy - h, 0), min(iy + h + 1, g.shape[0])
    x0, x1 = max(ix - h, 0), min(ix + h + 1, g.shape[1])
    win = g[y0:y1, x0:x1].copy()
    yy, xx = np.mgrid[y0:y1, x0:x1]
    win[np.hypot(xx - ix, yy - iy) > radius_cells + 1e-9] = np.inf
    k = int(np.argmin(win))
    return int(xx.ravel()[k]), int(yy.ravel()[k])


@dataclass(frozen=True, slots=True)
class ViewReach:
    """How frontiers are reached from viewpoints (module doc): the viewpoints, the look
    radius and the penalty of a frontier no viewpoint looks at (metres each), and the
    decided-occupied cells (bool ``(height, width)``) no line of sight may cross."""

    points: Viewpoints
    view_radius_m: float
    unseen_penalty_m: float
    blocked: np.ndarray


def clear_line(blocked: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether the segment between the centres of cells ``a`` and ``b`` (``(ix, iy)``)
    crosses no ``blocked`` cell, sampled every half cell (both ends included); where two
    samples are diagonal neighbours both cells beside the step are tested too, so the line
    cannot slip between the corners of a diagonal wall (conservative: a line passing a
    corner exactly counts as blocked)."""
    (ax, ay), (bx, by) = a, b
    n = int(math.ceil(2.0 * math.hypot(bx - ax, by - ay))) + 1
    t = np.linspace(0.0, 1.0, n)
    xs = np.floor(ax + 0.5 + t * (bx - ax)).astype(np.int64)
    ys = np.floor(ay + 0.5 + t * (by - ay)).astype(np.int64)
    if blocked[ys, xs].any():
        return False
    return not bool(blocked[ys[1:], xs[:-1]].any() or blocked[ys[:-1], xs[1:]].any())


def seen_from(
    view: ViewReach, cell: tuple[int, int], resolution_m: float
) -> tuple[float, int] | None:
    """The cheapest viewpoint aimed at a look cell within ``view_radius_m`` of frontier
    ``cell`` with a clear line to it (the beams reach it): ``(its cost m, its flat cell
    index)``, or None."""
    r = view.view_radius_m / resolution_m
    ix, iy = cell
    h = int(math.floor(r))
    cost = view.points.cost_m
    y0, y1 = max(iy - h, 0), min(iy + h + 1, cost.shape[0])
    x0, x1 = max(ix - h, 0), min(ix + h + 1, cost.shape[1])
    win = cost[y0:y1, x0:x1]
    yy, xx = np.mgrid[y0:y1, x0:x1]
    ok = np.isfinite(win) & (np.hypot(xx - ix, yy - iy) <= r + 1e-9)
    width = cost.shape[1]
    costs, srcs = [], []
    for lx, ly in zip(xx[ok].tolist(), yy[ok].tolist(), strict=True):
        c, sr = view.points.aimed_at(ly * width + lx)  # every viewpoint aimed there
        costs.append(c)
        srcs.append(sr)
    if not costs:
        return None
    all_c, all_s = np.concatenate(costs), np.concatenate(srcs)
    for k in np.argsort(all_c, kind="stable"):
        flat = int(all_s[k])
        if clear_line(view.blocked, (flat % width, flat // width), cell):
            return float(all_c[k]), flat
    return None


def choose_frontier(
    frontier: np.ndarray,
    g: np.ndarray,
    geometry: GridGeometry,
    position_xy: tuple[float, float],
    heading_rad: float,
    goal_radius_m: float,
    heading_cost_m_per_rad: float,
    view: ViewReach | None = None,
) -> FrontierChoice | None:
    """The reachable frontier cell of least ``reach cost + heading_cost * |bearing|`` (the
    bearing of the cell seen from ``position_xy`` against ``heading_rad``: turning through
    an angle at the least turning radius takes that radius per radian of travel), or None.

    With ``view``, reached from viewpoints where one looks at it (module doc): its reach is
    the cheapest viewpoint whose look cell lies within ``view_radius_m`` and that sees it (a
    clear line from the viewpoint), else the plain reach plus ``unseen_penalty_m``. The
    least look cost within the radius (a grey erosion) bounds that from below, so the
    cells are tried in the order of the bound and each checked when it comes first."""
    res = geometry.resolution_m
    r_cells = goal_radius_m / res
    reach = reach_cost(g, r_cells)
    seen = np.full(g.shape, np.inf)
    if view is not None:
        reach = reach + view.unseen_penalty_m
        seen = reach_cost(view.points.cost_m, view.view_radius_m / res)
    best = np.minimum(reach, seen)
    iy, ix = np.nonzero(frontier & np.isfinite(best))
    if len(ix) == 0:
        return None
    centres = geometry.cell_to_world(np.column_stack([ix, iy]))
    bearing = np.arctan2(centres[:, 1] - position_xy[1], centres[:, 0] - position_xy[0])
    turn = heading_cost_m_per_rad * np.abs(
        (bearing - heading_rad + math.pi) % (2 * math.pi) - math.pi
    )
    score = best[iy, ix] + turn
    heap: list[tuple[float, int, tuple[int, int] | None]] = [
        (float(score[k]), k, None) for k in range(len(ix))
    ]
    heapq.heapify(heap)
    while heap:
        bound, k, goal = heapq.heappop(heap)
        cell = (int(ix[k]), int(iy[k]))
        if goal is not None:
            return FrontierChoice(cell, goal, float(g[goal[1], goal[0]]), bound)
        plain = float(reach[cell[1], cell[0]])
        options = [(plain, goal_near(g, cell, r_cells))] if math.isfinite(plain) else []
        if view is not None and seen[cell[1], cell[0]] < plain:
            found = seen_from(view, cell, res)
            if found is not None:
                flat = found[1]
                options.append((found[0], (flat % geometry.width, flat // geometry.width)))
        if options:
            cost, goal = min(options)
            heapq.heappush(heap, (cost + float(turn[k]), k, goal))
    return None
