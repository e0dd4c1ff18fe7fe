"""Ground-truth occupancy raster of a simulated world (DESIGN "Simulation").

Convention: a cell is occupied if any sample point of the cell lies inside an obstacle.
The sample points of a cell of side ``res`` with lower-left corner ``(x0, y0)`` are

* the ``n x n`` lattice ``(x0 + (i + 0.5) res / n, y0 + (j + 0.5) res / n)``, ``n = supersample``;
* its 4 corners and 4 edge midpoints, pulled ``1e-6 res`` into the cell, so an obstacle
  that merely touches the cell's border (a grid-aligned box edge) does not mark it, while
  one crossing the border near a corner or midpoint does.

This approximates "an obstacle covers any part of the cell", the convention a robot that
must not touch obstacles needs: obstacles are never missed unless they cover only a sliver
narrower than the sample spacing (about ``res / n``) of a cell, so walls thinner than a cell
still mark every cell their body crosses once they are thicker than ``sqrt(2) res / n``.
"""

from __future__ import annotations

import math

import numpy as np

from framework.grid import GridGeometry
from framework.sim.world import World

_BORDER_INSET = 1e-6  # in units of the cell side
_CHUNK_POINTS = 1 << 20


def cell_sample_offsets(supersample: int) -> np.ndarray:
    """Sample positions inside a unit cell, ``(n*n + 8, 2)`` in ``[0, 1]`` (see module doc)."""
    if supersample < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    k = (np.arange(supersample) + 0.5) / supersample
    gx, gy = np.meshgrid(k, k)
    lo, hi = _BORDER_INSET, 1.0 - _BORDER_INSET
    border = [(lo, lo), (hi, lo), (hi, hi), (lo, hi), (0.5, lo), (hi, 0.5), (0.5, hi), (lo, 0.5)]
    return np.vstack([np.column_stack([gx.ravel(), gy.ravel()]), np.array(border)])


def ground_truth_raster(world: World, geometry: GridGeometry, supersample: int = 5) -> np.ndarray:
    """Occupancy of every cell, bool ``(height, width)`` indexed ``[iy, ix]``.

    Occupied if any sample point of the cell lies inside an obstacle (module doc lists the
    points: an ``supersample x supersample`` lattice plus corners and edge midpoints).
    Only the cells under each obstacle's bounding box are sampled (once: cells found
    occupied are skipped), so the cost follows the obstacles' area in cells, not the grid's.
    """
    offsets = cell_sample_offsets(supersample) * geometry.resolution_m
    occupied = np.zeros(geometry.shape, dtype=np.bool_)
    for prim in world.primitives():
        window = _cell_window(geometry, prim.bbox)
        if window is None:
            continue
        ix0, ix1, iy0, iy1 = window
        rows_per_chunk = max(1, _CHUNK_POINTS // ((ix1 - ix0) * len(offsets)))
        for r0 in range(iy0, iy1, rows_per_chunk):
            r1 = min(iy1, r0 + rows_per_chunk)
            sub = occupied[r0:r1, ix0:ix1]
            todo = ~sub  # cells already occupied need no further sampling
            if not todo.any():
                continue
            jy, jx = np.nonzero(todo)
            corner_x = geometry.origin_x_m + (ix0 + jx) * geometry.resolution_m
            corner_y = geometry.origin_y_m + (r0 + jy) * geometry.resolution_m
            pts = np.empty((len(jx), len(offsets), 2))
            pts[:, :, 0] = corner_x[:, None] + offsets[None, :, 0]
            pts[:, :, 1] = corner_y[:, None] + offsets[None, :, 1]
            hit = world.contains(pts.reshape(-1, 2)).reshape(len(jx), len(offsets)).any(axis=1)
            sub[jy[hit], jx[hit]] = True
    return occupied


def free_space_raster(world: World, geometry: GridGeometry, supersample: int = 5) -> np.ndarray:
    """Cells with no sample point inside any obstacle: ``~ground_truth_raster(...)``."""
    return ~ground_truth_raster(world, geometry, supersample)


def _cell_window(
    geometry: GridGeometry, bbox: tuple[float, float, float, float]
) -> tuple[int, int, int, int] | None:
    """Half-open cell ranges ``ix0:ix1, iy0:iy1`` covering ``bbox``, clipped to the grid."""
    res = geometry.resolution_m
    ix0 = max(0, math.floor((bbox[0] - geometry.origin_x_m) / res))
    iy0 = max(0, math.floor((bbox[1] - geometry.origin_y_m) / res))
    ix1 = min(geometry.width, math.floor((bbox[2] - geometry.origin_x_m) / res) + 1)
    iy1 = min(geometry.height, math.floor((bbox[3] - geometry.origin_y_m) / res) + 1)
    if ix0 >= ix1 or iy0 >= iy1:
        return None
    return ix0, ix1, iy0, iy1
