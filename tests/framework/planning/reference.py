"""Slow, obvious references for the planner's tests (and the benchmark's peer).

- :func:`dijkstra_cost`: Dijkstra over every cell in pure Python with ``heapq``, the step
  cost written out from its definition (length times one plus the mean of the two cells'
  penalties; diagonal steps need both side cells allowed).
- :func:`crossed_cells`: the cells a segment crosses with a chord longer than ``1e-12``
  cells, by clipping it against every cell of its bounding box (Liang-Barsky).
- :func:`line_cost`: the integral of ``1 + penalty`` along a polyline from those chords.
"""

from __future__ import annotations

import heapq
import math

import numpy as np


def dijkstra_cost(penalty: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Least cost (cells of cost) from ``start`` to ``goal`` (``(ix, iy)``); inf if none."""
    h, w = penalty.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    done = set()
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if (x, y) in done:
            continue
        done.add((x, y))
        if (x, y) == goal:
            return d
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx == dy == 0:
                    continue
                nx, ny = x + dx, y + dy
                if not (0 <= nx < w and 0 <= ny < h) or math.isinf(penalty[ny, nx]):
                    continue
                if dx and dy and (math.isinf(penalty[y, nx]) or math.isinf(penalty[ny, x])):
                    continue
                step = math.hypot(dx, dy) * (1.0 + 0.5 * (penalty[y, x] + penalty[ny, nx]))
                if d + step < dist.get((nx, ny), math.inf):
                    dist[(nx, ny)] = d + step
                    heapq.heappush(heap, (d + step, (nx, ny)))
    return math.inf


def _clip(p0, p1, box):
    """Parameter interval of ``p0 + t (p1 - p0)``, t in [0, 1], inside the closed box."""
    t0, t1 = 0.0, 1.0
    for axis in (0, 1):
        d = p1[axis] - p0[axis]
        lo, hi = box[axis]
        if d == 0.0:
            if not lo <= p0[axis] <= hi:
                return None
            continue
        a, b = (lo - p0[axis]) / d, (hi - p0[axis]) / d
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return (t0, t1) if t1 > t0 else None


def crossed_cells(p0, p1) -> list[tuple[int, int, float]]:
    """``(ix, iy, chord)`` for every cell the segment crosses (chords in cells)."""
    length = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
    out = []
    for ix in range(math.floor(min(p0[0], p1[0])), math.floor(max(p0[0], p1[0])) + 1):
        for iy in range(math.floor(min(p0[1], p1[1])), math.floor(max(p0[1], p1[1])) + 1):
            t = _clip(p0, p1, ((ix, ix + 1), (iy, iy + 1)))
            if t is not None and (t[1] - t[0]) * length > 1e-12:
                out.append((ix, iy, (t[1] - t[0]) * length))
    return out


def line_cost(penalty: np.ndarray, points: np.ndarray) -> float:
    """Integral of ``1 + penalty`` (cells of cost) along the polyline ``points`` (cells)."""
    h, w = penalty.shape
    total = 0.0
    for a, b in zip(points[:-1], points[1:], strict=True):
        for ix, iy, chord in crossed_cells(a, b):
            if not (0 <= ix < w and 0 <= iy < h):
                return math.inf
            total += chord * (1.0 + penalty[iy, ix])
    return total
