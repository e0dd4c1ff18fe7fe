"""Kernels of the wheel-scale calibration (:mod:`framework.fusion.wheel_scale`).

:func:`candidate_beams` lays one view's beams out for ``K`` candidate poses at once, each
candidate's in the map's own frame, and finds the box of cells they can reach (the caller
shifts them into the candidates' bands of the stacked grids, rows ``k * band`` to
``k * band + height``, when they fit). The view's log-odds
evidence is then written, for all ``K``, into a scratch grid of the same bands;
:func:`flush_evidence` moves it into the candidates' float64 ledgers over the box and
zeroes the scratch there, in one pass with no temporary arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def flush_evidence(
    scratch: np.ndarray,
    positive: np.ndarray,
    negative: np.ndarray,
    conflict: np.ndarray,
    band: int,
    height: int,
    y0: int,
    y1: int,
    x0: int,
    x1: int,
) -> None:  # pragma: no cover - compiled
    """For every candidate ``k`` and every cell of rows ``y0:y1``, columns ``x0:x1`` of its
    band (rows relative to the band's first): add the scratch's evidence ``d`` to
    ``positive`` (``d > 0``) or ``negative`` (``-d``, ``d < 0``) for cells of the map
    (``0 <= row < height``; with ``band > height`` the rows between are not the map's and
    are only zeroed), update ``conflict[k]`` by the change of ``min(positive, negative)``,
    and zero the scratch.

    ``scratch`` is float32, ``positive`` and ``negative`` float64, all
    ``(K * band, width)``; ``conflict`` is float64 ``(K,)``; ``x0:x1`` lies within the
    width."""
    rows = scratch.shape[0]
    for k in range(conflict.shape[0]):
        base = k * band
        lo = max(base + y0, 0)
        hi = min(base + y1, rows)
        acc = 0.0
        for r in range(lo, hi):
            in_map = base <= r < base + height
            for c in range(x0, x1):
                d = scratch[r, c]
                if d == 0.0:
                    continue
                scratch[r, c] = 0.0
                if not in_map:
                    continue
                p = positive[r, c]
                n = negative[r, c]
                before = min(p, n)
                if d > 0.0:
                    p += d
                    positive[r, c] = p
                else:
                    n -= d
                    negative[r, c] = n
                acc += min(p, n) - before
        conflict[k] += acc


@njit(cache=True, nogil=True)
def candidate_beams(
    poses: np.ndarray,
    local: np.ndarray,
    angles: np.ndarray,
    reach: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    out_origins: np.ndarray,
    out_angles: np.ndarray,
    box: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """The world-frame beams of one view for every candidate pose: beam ``k * n + i`` starts
    at ``poses[k]`` composed with ``local[i]`` (vehicle frame, m), heading
    ``poses[k, 2] + angles[i]``. ``box`` (int64, 4) gets the cells the beams can reach over
    all candidates:
    ``x0, x1, y0, y1`` with ``x1``, ``y1`` exclusive and a cell of margin (``reach[i]``:
    beam ``i``'s window end, m), not clipped to any grid."""
    n = local.shape[0]
    xmin = ymin = np.inf
    xmax = ymax = -np.inf
    for k in range(poses.shape[0]):
        px, py, th = poses[k, 0], poses[k, 1], poses[k, 2]
        c, s = np.cos(th), np.sin(th)
        for i in range(n):
            ox = px + c * local[i, 0] - s * local[i, 1]
            oy = py + s * local[i, 0] + c * local[i, 1]
            a = th + angles[i]
            ex = ox + reach[i] * np.cos(a)
            ey = oy + reach[i] * np.sin(a)
            j = k * n + i
            out_origins[j, 0] = ox
            out_origins[j, 1] = oy
            out_angles[j] = a
            xmin = min(xmin, ox, ex)
            xmax = max(xmax, ox, ex)
            ymin = min(ymin, oy, ey)
            ymax = max(ymax, oy, ey)
    box[0] = int(np.floor((xmin - origin_x) / res)) - 1
    box[1] = int(np.floor((xmax - origin_x) / res)) + 2
    box[2] = int(np.floor((ymin - origin_y) / res)) - 1
    box[3] = int(np.floor((ymax - origin_y) / res)) + 2
