"""A* over the cells of the cost map (thesis 3.3.3 d: search on the occupancy grid).

8-connected; a step between neighbours ``a`` and ``b`` of length ``l`` metres (``res`` or
``res * sqrt 2``, exact) costs ``l * (1 + (penalty[a] + penalty[b]) / 2)`` metres: the
segment between the two centres lies half in each cell (a diagonal one passes through
their shared corner), so the sum over a path is exactly the line integral of
``1 + penalty`` along the polyline of its centres (:mod:`framework.planning.segments`).
A diagonal step needs both cells beside it allowed (no cutting a forbidden corner).
The heuristic is the octile distance in metres, a consistent lower bound since every
penalty is >= 0, so the first time the goal is expanded its cost is optimal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from framework.planning._kernels import astar_kernel, trace_kernel
from framework.planning.cost_map import CostMap


@dataclass(frozen=True, slots=True)
class CellPath:
    """An optimal cell path: ``cells`` ``(n, 2)`` int64 as ``(ix, iy)`` from start to goal
    (empty when the goal is unreachable), ``cost_m`` its cost (``inf`` when unreachable),
    ``expanded`` how many cells the search closed."""

    cells: np.ndarray
    cost_m: float
    expanded: int

    @property
    def found(self) -> bool:
        return len(self.cells) > 0


def search_cells(
    cost_map: CostMap,
    start: tuple[int, int],
    goal: tuple[int, int],
    heuristic: bool = True,
) -> CellPath:
    """Least-cost cell path from ``start`` to ``goal`` (``(ix, iy)`` cells, both allowed).

    ``heuristic=False`` runs plain Dijkstra (same costs, more cells expanded). Raises
    ``ValueError`` for cells outside the grid or forbidden; an unreachable goal gives an
    empty path of infinite cost (the search ends when the open set is empty).
    """
    geo = cost_map.geometry
    for name, (ix, iy) in (("start", start), ("goal", goal)):
        if not geo.contains_cell(int(ix), int(iy)):
            raise ValueError(f"{name} cell {(ix, iy)} is outside the grid")
        if cost_map.forbidden[iy, ix]:
            raise ValueError(f"{name} cell {(ix, iy)} is forbidden")
    s = int(start[1]) * geo.width + int(start[0])
    t = int(goal[1]) * geo.width + int(goal[0])
    g, parent, expanded = astar_kernel(
        cost_map.penalty.reshape(-1), geo.width, geo.height, s, t, heuristic
    )
    if not np.isfinite(g[t]):
        return CellPath(np.empty((0, 2), dtype=np.int64), float("inf"), int(expanded))
    flat = trace_kernel(parent, t)
    cells = np.column_stack([flat % geo.width, flat // geo.width]).astype(np.int64)
    return CellPath(cells, float(g[t]) * geo.resolution_m, int(expanded))
