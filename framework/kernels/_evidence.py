"""Kernel of the wheel-scale calibration's conflict ledger (:mod:`framework.fusion.wheel_scale`).

One view's log-odds evidence has been written, for ``K`` candidates at once, into a
scratch grid of ``K`` stacked bands (rows ``k * band`` to ``k * band + height`` are candidate
``k``'s cells, the ``band - height`` rows above them padding that catches beams leaving the
map). :func:`flush_evidence` moves it into the candidates' ledgers over one box and zeroes
the scratch there, in one pass with no temporary arrays.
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
    band (rows relative to the band's first; they may reach below it into the padding of
    band ``k - 1`` and above ``height`` into its own): add the scratch's evidence ``d`` to
    ``positive`` (``d > 0``) or ``negative`` (``-d``, ``d < 0``) for cells of the map
    (``0 <= row < height``), update ``conflict[k]`` by the change of
    ``min(positive, negative)``, and zero the scratch (padding cells too).

    ``scratch``, ``positive`` and ``negative`` are float32 ``(K * band, width)``;
    ``conflict`` is float64 ``(K,)``; ``x0:x1`` lies within the width."""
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
