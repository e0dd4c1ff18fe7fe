"""Kernels of the pose track's per-sample hot path (:mod:`framework.pose_track`): a 3x3
covariance's finiteness check and its linear interpolation between two samples.

Both take only float64 arrays and scalars; :class:`framework.pose_track.PoseTrack` checks
dtypes and shapes before calling them. They exist because numpy's per-call overhead on 3x3
arrays (``np.isfinite(c).all()`` and ``(1 - w) a + w b``: 2-3 us each) dominated the track's
add and lookup; a compiled loop over nine entries costs its call (about 0.4 us).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def finite_3x3(c: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Whether every entry of the 3x3 float64 array ``c`` is finite."""
    for i in range(3):
        for j in range(3):
            if not math.isfinite(c[i, j]):
                return False
    return True


@njit(cache=True, nogil=True)
def lerp_3x3(a: np.ndarray, b: np.ndarray, w: float, out: np.ndarray) -> None:  # pragma: no cover
    """``out = (1 - w) a + w b`` entrywise on 3x3 float64 arrays (``w`` in [0, 1])."""
    v = 1.0 - w
    for i in range(3):
        for j in range(3):
            out[i, j] = v * a[i, j] + w * b[i, j]
