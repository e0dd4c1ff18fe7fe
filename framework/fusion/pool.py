"""Opinion pools: combining the occupancy grids of several sensors cell by cell (thesis
3.3.3 a, fig. 3.7).

- :func:`independent_pool` is the thesis's *independent opinion pool*: each sensor's evidence
  for a cell's state is summed and the result normalised. In log-odds relative to the prior
  ``L0`` that is ``L = L0 + sum_i w_i (L_i - L0)``: the product of the sensors' odds ratios
  (to the power ``w_i``) times the prior odds, normalised over occupied/empty. With unit
  weights it is exactly what sequential binary Bayes updates of one grid (3.19) give, which
  is why ``opinion_pool`` and ``global_grid`` agree on the same data.
- :func:`linear_pool` is the weighted average of probabilities, weights normalised per cell
  over the sensors that observed it. It never becomes more certain than its most certain
  input: a conservative alternative when sensors are not independent.

Certainty. A probability of exactly 0 or 1 is infinite log-odds; every input is clipped into
``clamp_log_odds`` first (default :data:`DEFAULT_CLAMP_LOG_ODDS`, the log-odds of
:data:`POOL_EPS` and ``1 - POOL_EPS``; ``opinion_pool`` passes the grid's clamps), and so is
the result: no NaN or infinity can come out. A certain contradiction (one sensor says 0,
another 1, equal weights) therefore gives ``L = lo + hi - L0``: the prior whenever the clamps
are symmetric about it (0.5 for the default clamps and prior), i.e. the two certainties
cancel. The linear pool needs no clipping: the same contradiction gives the weighted mean
(0.5 for equal weights).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

POOL_EPS = 1e-6
"""Probability the pools clip certainties to by default (in log-odds, about +-13.8)."""

DEFAULT_CLAMP_LOG_ODDS = (
    math.log(POOL_EPS / (1.0 - POOL_EPS)),
    math.log((1.0 - POOL_EPS) / POOL_EPS),
)


def _stack(maps: Sequence[np.ndarray], name: str) -> np.ndarray:
    if len(maps) == 0:
        raise ValueError(f"{name} needs at least one map")
    arr = np.stack([np.asarray(m, dtype=np.float64) for m in maps])
    if np.isnan(arr).any():
        raise ValueError(f"{name}: input maps contain NaN")
    return arr


def _weights(weights: Sequence[float] | np.ndarray | None, n: int) -> np.ndarray:
    if weights is None:
        return np.ones(n)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (n,):
        raise ValueError(f"need one weight per map ({n}), got {w.shape[0]}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be finite and >= 0, got {w.tolist()}")
    return w


def independent_pool(
    log_odds_maps: Sequence[np.ndarray],
    weights: Sequence[float] | np.ndarray | None = None,
    prior_log_odds: float = 0.0,
    *,
    clamp_log_odds: tuple[float, float] = DEFAULT_CLAMP_LOG_ODDS,
) -> np.ndarray:
    """The independent opinion pool ``L0 + sum_i w_i (clip(L_i) - L0)``, clipped (float64).

    ``log_odds_maps``: one log-odds array per sensor, all the same shape (``+-inf`` allowed:
    it is clipped; NaN is an error). ``weights``: one per map, ``>= 0`` (default 1; not
    normalised, a weight of 2 counts a sensor's evidence twice). ``prior_log_odds``: ``L0``,
    the reference every map's evidence is measured from; it must lie inside the clamps.
    """
    lo, hi = float(clamp_log_odds[0]), float(clamp_log_odds[1])
    l0 = float(prior_log_odds)
    if not lo < l0 < hi:
        raise ValueError(f"need clamp lo < prior_log_odds < clamp hi, got {lo}, {l0}, {hi}")
    maps = np.clip(_stack(log_odds_maps, "independent_pool"), lo, hi)
    w = _weights(weights, maps.shape[0])
    if len(w) == 1:
        # One map: the same products without BLAS. numpy's dot of a whole grid is a BLAS
        # gemv that wakes OpenBLAS's worker threads, which then spin for tens of ms per
        # call (a whole core busy on a 2-core machine); a one-term sum is exact either way.
        pooled = l0 + w[0] * (maps[0] - l0)
    else:
        pooled = l0 + np.tensordot(w, maps - l0, axes=1)
    return np.clip(pooled, lo, hi)


def linear_pool(
    prob_maps: Sequence[np.ndarray],
    weights: Sequence[float] | np.ndarray | None = None,
    *,
    observed: Sequence[np.ndarray] | None = None,
    fill: float = 0.5,
) -> np.ndarray:
    """The linear opinion pool ``sum_i w_i p_i / sum_i w_i`` per cell (float64).

    ``prob_maps``: P[occupied] per sensor, in ``[0, 1]`` (0 and 1 included). ``weights``: one
    per map, ``>= 0`` (default 1), normalised per cell. ``observed``: optional bool masks, one
    per map: a sensor takes part only in the cells it observed (an unobserved cell of a
    sensor's grid holds the prior, which would dilute the others' opinion). Cells where the
    total weight is 0 get ``fill`` (the prior).
    """
    p = _stack(prob_maps, "linear_pool")
    if np.any(p < 0.0) or np.any(p > 1.0):
        raise ValueError("linear_pool: probabilities must lie in [0, 1]")
    w = _weights(weights, p.shape[0])
    wc = np.broadcast_to(w.reshape(-1, *[1] * (p.ndim - 1)), p.shape)
    if observed is not None:
        mask = np.stack([np.asarray(m, dtype=bool) for m in observed])
        if mask.shape != p.shape:
            raise ValueError(f"observed masks must have shape {p.shape}, got {mask.shape}")
        wc = np.where(mask, wc, 0.0)
    total = wc.sum(axis=0)
    num = (wc * p).sum(axis=0)
    safe = np.where(total > 0, total, 1.0)
    return np.where(total > 0, np.clip(num / safe, 0.0, 1.0), float(fill))


def log_odds_from_probabilities(p: np.ndarray, clamp_min: float, clamp_max: float) -> np.ndarray:
    """``logit(clip(p, clamp_min, clamp_max))`` in float64: finite for 0 and 1."""
    if not 0.0 < clamp_min < clamp_max < 1.0:
        raise ValueError(f"need 0 < clamp_min < clamp_max < 1, got {clamp_min}, {clamp_max}")
    q = np.clip(np.asarray(p, dtype=np.float64), clamp_min, clamp_max)
    return np.log(q) - np.log1p(-q)
