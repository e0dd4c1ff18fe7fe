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
"""

from __future__ import annotations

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
    geo = cost_map.geometry
    ix, iy = start
    if not geo.contains_cell(ix, iy) or cost_map.forbidden[iy, ix]:
        raise ValueError(f"start cell {start} is outside the grid or forbidden")
    g, _, _ = astar_kernel(
        cost_map.penalty.reshape(-1), geo.width, geo.height, iy * geo.width + ix, -1, False
    )
    return g.reshape(geo.shape) * geo.resolution_m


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


def choose_frontier(
    frontier: np.ndarray,
    g: np.ndarray,
    geometry: GridGeometry,
    position_xy: tuple[float, float],
    heading_rad: float,
    goal_radius_m: float,
    heading_cost_m_per_rad: float,
) -> FrontierChoice | None:
    """The reachable frontier cell of least ``reach cost + heading_cost * |bearing|`` (the
    bearing of the cell seen from ``position_xy`` against ``heading_rad``: turning through
    an angle at the least turning radius takes that radius per radian of travel), or None."""
    r_cells = goal_radius_m / geometry.resolution_m
    reach = reach_cost(g, r_cells)
    iy, ix = np.nonzero(frontier & np.isfinite(reach))
    if len(ix) == 0:
        return None
    centres = geometry.cell_to_world(np.column_stack([ix, iy]))
    bearing = np.arctan2(centres[:, 1] - position_xy[1], centres[:, 0] - position_xy[0])
    turn = np.abs((bearing - heading_rad + math.pi) % (2 * math.pi) - math.pi)
    score = reach[iy, ix] + heading_cost_m_per_rad * turn
    k = int(np.argmin(score))
    cell = (int(ix[k]), int(iy[k]))
    goal = goal_near(g, cell, r_cells)
    return FrontierChoice(cell, goal, float(g[goal[1], goal[0]]), float(score[k]))
