"""numba kernels of the planner (private; the public wrappers check dtypes and ranges).

They live here rather than in ``framework/kernels/`` to keep the planner in one package.
Everything works in continuous cell coordinates (a point ``(cx, cy)`` lies in cell
``(floor(cx), floor(cy))``, cell centres at half-integers) on flat arrays: cell ``(ix, iy)``
is entry ``iy * width + ix``. ``penalty`` is the extra cost per unit length of each cell
(``inf`` = forbidden), so a length ``ds`` inside a cell costs ``ds * (1 + penalty)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)
TOUCH_EPS = 1e-9
"""Cells within this many cells of a segment count as touched by it (conservative)."""

_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


@njit(cache=True, nogil=True, inline="always")
def _octile(ax, ay, bx, by):
    dx = abs(ax - bx)
    dy = abs(ay - by)
    return max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)


@njit(cache=True, nogil=True)
def _sift_up(keys, nodes, i):
    k, n = keys[i], nodes[i]
    while i > 0:
        p = (i - 1) >> 1
        if keys[p] <= k:
            break
        keys[i], nodes[i] = keys[p], nodes[p]
        i = p
    keys[i], nodes[i] = k, n


@njit(cache=True, nogil=True)
def _sift_down(keys, nodes, size):
    k, n = keys[0], nodes[0]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if keys[c] >= k:
            break
        keys[i], nodes[i] = keys[c], nodes[c]
        i = c
    keys[i], nodes[i] = k, n


@njit(cache=True, nogil=True)
def astar_kernel(penalty, width, height, start, goal, use_heuristic):
    """A* (Dijkstra when ``use_heuristic`` is false), 8-connected, goal-terminated.

    A step between neighbours ``a`` and ``b`` of length ``l`` (1 or sqrt 2 cells) costs
    ``l * (1 + (penalty[a] + penalty[b]) / 2)``: the segment between their centres lies
    half in each (a diagonal one passes through their shared corner). Diagonal steps need
    both side cells allowed (no corner cutting). The heuristic is the octile distance, a
    lower bound because ``penalty >= 0``, and consistent. Returns ``(g, parent, expanded)``
    with ``g`` in cells of cost, ``inf`` where never reached; ``parent`` -1 at the start.
    """
    n = width * height
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.uint8)
    cap = 4096
    keys = np.empty(cap)
    nodes = np.empty(cap, dtype=np.int64)
    gx, gy = goal % width, goal // width
    g[start] = 0.0
    keys[0] = _octile(start % width, start // width, gx, gy) if use_heuristic else 0.0
    nodes[0] = start
    size = 1
    expanded = 0
    while size > 0:
        u = nodes[0]
        size -= 1
        if size > 0:
            keys[0], nodes[0] = keys[size], nodes[size]
            _sift_down(keys, nodes, size)
        if closed[u]:
            continue
        closed[u] = 1
        expanded += 1
        if u == goal:
            break
        ux, uy = u % width, u // width
        gu, pu = g[u], penalty[u]
        for k in range(8):
            vx, vy = ux + _DX[k], uy + _DY[k]
            if vx < 0 or vy < 0 or vx >= width or vy >= height:
                continue
            v = vy * width + vx
            pv = penalty[v]
            if closed[v] or pv == np.inf:
                continue
            if k >= 4:
                if penalty[uy * width + vx] == np.inf or penalty[vy * width + ux] == np.inf:
                    continue
                step = SQRT2 * (1.0 + 0.5 * (pu + pv))
            else:
                step = 1.0 + 0.5 * (pu + pv)
            ng = gu + step
            if ng < g[v]:
                g[v] = ng
                parent[v] = u
                if size == cap:
                    cap *= 2
                    keys2 = np.empty(cap)
                    nodes2 = np.empty(cap, dtype=np.int64)
                    keys2[:size] = keys[:size]
                    nodes2[:size] = nodes[:size]
                    keys, nodes = keys2, nodes2
                keys[size] = ng + (_octile(vx, vy, gx, gy) if use_heuristic else 0.0)
                nodes[size] = v
                _sift_up(keys, nodes, size)
                size += 1
    return g, parent, expanded


@njit(cache=True, nogil=True)
def trace_kernel(parent, goal):
    """Cell indices from the start to ``goal`` along ``parent``."""
    count = 1
    c = goal
    while parent[c] >= 0:
        c = parent[c]
        count += 1
    out = np.empty(count, dtype=np.int64)
    c = goal
    for i in range(count - 1, -1, -1):
        out[i] = c
        c = parent[c]
    return out


@njit(cache=True, nogil=True)
def segment_cost_kernel(penalty, width, height, x0, y0, x1, y1):
    """Exact ``integral of (1 + penalty)`` (cells of cost) along the segment ``p0 -> p1``.

    The segment is cut where it crosses a grid line; each piece is charged to the cell
    holding its midpoint. ``inf`` if any piece is forbidden or outside the grid.
    """
    dx, dy = x1 - x0, y1 - y0
    length = math.hypot(dx, dy)
    if length == 0.0:
        return 0.0
    # crossings of vertical lines x = k and horizontal lines y = k, as parameters in (0, 1)
    if dx > 0.0:
        kx, kx_end, sx = math.floor(x0) + 1.0, math.ceil(x1) - 1.0, 1.0
    elif dx < 0.0:
        kx, kx_end, sx = math.ceil(x0) - 1.0, math.floor(x1) + 1.0, -1.0
    else:
        kx, kx_end, sx = 1.0, 0.0, 1.0
    if dy > 0.0:
        ky, ky_end, sy = math.floor(y0) + 1.0, math.ceil(y1) - 1.0, 1.0
    elif dy < 0.0:
        ky, ky_end, sy = math.ceil(y0) - 1.0, math.floor(y1) + 1.0, -1.0
    else:
        ky, ky_end, sy = 1.0, 0.0, 1.0
    total = 0.0
    t_prev = 0.0
    while True:
        tx = (kx - x0) / dx if (kx - kx_end) * sx <= 0.0 and dx != 0.0 else 2.0
        ty = (ky - y0) / dy if (ky - ky_end) * sy <= 0.0 and dy != 0.0 else 2.0
        t = min(tx, ty, 1.0)
        if t > t_prev:
            tm = 0.5 * (t_prev + t)
            ix = int(math.floor(x0 + tm * dx))
            iy = int(math.floor(y0 + tm * dy))
            if ix < 0 or iy < 0 or ix >= width or iy >= height:
                return np.inf
            p = penalty[iy * width + ix]
            if p == np.inf:
                return np.inf
            total += (t - t_prev) * length * (1.0 + p)
            t_prev = t
        if t >= 1.0:
            break
        if tx <= t:
            kx += sx
        if ty <= t:
            ky += sy
    return total


@njit(cache=True, nogil=True)
def segment_blocked_kernel(forbidden, width, height, x0, y0, x1, y1):
    """True if a cell whose closed square lies within ``TOUCH_EPS`` of the segment is
    forbidden or outside the grid: column by column, the segment's y-range over the column
    (linear, so its ends) gives the rows it can touch. A superset of the crossed cells."""
    e = TOUCH_EPS
    xa, xb = min(x0, x1), max(x0, x1)
    for ix in range(int(math.floor(xa - e)), int(math.floor(xb + e)) + 1):
        lo, hi = max(xa, ix - e), min(xb, ix + 1.0 + e)
        if lo > hi:
            continue
        if x1 != x0:
            ya = y0 + (lo - x0) / (x1 - x0) * (y1 - y0)
            yb = y0 + (hi - x0) / (x1 - x0) * (y1 - y0)
        else:
            ya, yb = y0, y1
        for iy in range(int(math.floor(min(ya, yb) - e)), int(math.floor(max(ya, yb) + e)) + 1):
            if ix < 0 or iy < 0 or ix >= width or iy >= height:
                return True
            if forbidden[iy * width + ix]:
                return True
    return False


@njit(cache=True, nogil=True)
def shortcut_kernel(px, py, penalty, forbidden, width, height, rel_tol):
    """Greedy line-of-sight shortcutting of the polyline ``(px, py)`` (cell coordinates).

    From each kept vertex ``a``, the next kept vertex is the last ``k`` of the run
    ``a+2, a+3, ...`` for which the segment ``a -> k`` touches no forbidden cell and costs
    no more than the polyline it replaces (``* (1 + rel_tol)``); the run stops at the first
    ``k`` that fails. Returns the indices of the kept vertices.
    """
    n = px.shape[0]
    cum = np.zeros(n)
    for i in range(1, n):
        cum[i] = cum[i - 1] + segment_cost_kernel(
            penalty, width, height, px[i - 1], py[i - 1], px[i], py[i]
        )
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    a = 0
    while a < n - 1:
        best = a + 1
        for k in range(a + 2, n):
            if segment_blocked_kernel(forbidden, width, height, px[a], py[a], px[k], py[k]):
                break
            c = segment_cost_kernel(penalty, width, height, px[a], py[a], px[k], py[k])
            if c > (cum[k] - cum[a]) * (1.0 + rel_tol):
                break
            best = k
        keep[m] = best
        m += 1
        a = best
    return keep[:m]
