"""Straight segments on the cost map: exact cost and conservative blocking (3.3.3 d).

The cost of a polyline is the line integral of ``1 + penalty`` along it, in metres: each
segment is cut where it crosses a grid line and each piece of length ``ds`` (m) is charged
``ds * (1 + penalty)`` of the cell holding its midpoint. The cost A* reports for a cell path
is exactly this integral along the polyline through the cells' centres.

A segment is *blocked* when any cell its closed square within 1e-9 cells of the segment
(so also cells it only touches at a corner) is forbidden or outside the grid.
"""

from __future__ import annotations

import numpy as np

from framework.planning._kernels import segment_blocked_kernel, segment_cost_kernel
from framework.planning.cost_map import CostMap


def _flat(cost_map: CostMap) -> tuple[np.ndarray, np.ndarray, int, int]:
    g = cost_map.geometry
    return cost_map.penalty.reshape(-1), cost_map.forbidden.reshape(-1), g.width, g.height


def to_cell_coords(cost_map: CostMap, points_m: np.ndarray) -> np.ndarray:
    """World points ``(n, 2)`` metres to continuous cell coordinates ``(n, 2)``."""
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(pts).all():
        raise ValueError("points must be finite")
    return cost_map.geometry.world_to_cell_coords(pts)


def polyline_cost_m(cost_map: CostMap, points_m: np.ndarray) -> float:
    """Cost (m) of the polyline through ``points_m`` ``(n, 2)``; ``inf`` if it enters a
    forbidden cell or leaves the grid."""
    c = to_cell_coords(cost_map, points_m)
    pen, _, w, h = _flat(cost_map)
    total = 0.0
    for (x0, y0), (x1, y1) in zip(c[:-1], c[1:], strict=True):
        total += segment_cost_kernel(pen, w, h, x0, y0, x1, y1)
    return total * cost_map.geometry.resolution_m


def polyline_blocked(cost_map: CostMap, points_m: np.ndarray) -> bool:
    """True if any segment of the polyline touches a forbidden cell or leaves the grid."""
    c = to_cell_coords(cost_map, points_m)
    _, forb, w, h = _flat(cost_map)
    return any(
        segment_blocked_kernel(forb, w, h, x0, y0, x1, y1)
        for (x0, y0), (x1, y1) in zip(c[:-1], c[1:], strict=True)
    )
