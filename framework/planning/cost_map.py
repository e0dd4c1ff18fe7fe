"""The planner's cost map (thesis 3.3.3 d): a penalty per cell, infinite where forbidden.

From a decided map (:mod:`framework.decisions` labels) and the occupancy probabilities:

* decided-occupied cells are forbidden, and so is every cell whose *inflation disc* (radius
  ``r`` about its centre) meets the square of a decided-occupied cell: with offsets
  ``(dx, dy)`` cells between the two centres, the disc meets the square when
  ``hypot(max(|dx| - 1/2, 0), max(|dy| - 1/2, 0)) * res < r``;
* an unknown cell that is not forbidden has penalty ``unknown_cost_per_m``;
* a decided-empty cell that is not forbidden has penalty ``occupancy_weight * P(occ)``.

So every centre of an allowed cell is at least ``r`` from every occupied cell, and every
point of an allowed cell at least ``r - res / sqrt 2``. Crossing a length ``ds`` (metres)
of a cell costs ``ds * (1 + penalty)`` metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN, DecisionRule
from framework.grid import GridGeometry, OccupancyGrid
from framework.planning.config import PlannerConfig


def inflation_kernel(radius_m: float, resolution_m: float) -> np.ndarray:
    """Structuring element (uint8, odd square) of the offsets whose cell square the disc of
    ``radius_m`` about a cell centre meets (module doc); the centre entry is always 1."""
    if not (radius_m >= 0 and math.isfinite(radius_m)):
        raise ValueError(f"inflation radius must be finite and >= 0, got {radius_m}")
    r = radius_m / resolution_m
    half = int(math.floor(r + 0.5)) + 1
    d = np.abs(np.arange(-half, half + 1, dtype=np.float64))
    gap = np.maximum(d - 0.5, 0.0)
    dist = np.hypot(gap[:, None], gap[None, :])
    kernel = (dist < r).astype(np.uint8)
    kernel[half, half] = 1
    return kernel


def inflate(occupied: np.ndarray, radius_m: float, resolution_m: float) -> np.ndarray:
    """Boolean ``(height, width)``: occupied cells and every cell within the inflation disc
    of one (module doc), by a binary dilation with :func:`inflation_kernel`."""
    kernel = inflation_kernel(radius_m, resolution_m)
    src = np.ascontiguousarray(occupied, dtype=np.uint8)
    out = cv2.dilate(src, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return out.astype(np.bool_)


@dataclass(frozen=True, slots=True)
class CostMap:
    """Per-cell penalty (extra cost per metre, ``inf`` forbidden) on ``geometry``.

    ``penalty`` float64 ``(height, width)``; ``forbidden`` bool, the same cells as
    ``penalty == inf``; ``inflation_m`` the radius the occupied cells were inflated by.
    """

    geometry: GridGeometry
    penalty: np.ndarray
    forbidden: np.ndarray
    inflation_m: float

    def __post_init__(self) -> None:
        shape = self.geometry.shape
        if self.penalty.shape != shape or self.forbidden.shape != shape:
            raise ValueError(f"penalty and forbidden must have shape {shape}")
        if self.penalty.dtype != np.float64 or self.forbidden.dtype != np.bool_:
            raise ValueError("penalty must be float64 and forbidden bool")

    @classmethod
    def from_penalty(
        cls, geometry: GridGeometry, penalty: np.ndarray, inflation_m: float = 0.0
    ) -> CostMap:
        """A cost map from a ready penalty array (``inf`` forbidden, others finite >= 0)."""
        p = np.ascontiguousarray(penalty, dtype=np.float64)
        finite = p[np.isfinite(p)]
        if np.isnan(p).any() or (finite < 0).any() or (p == -np.inf).any():
            raise ValueError("penalties must be >= 0 or +inf")
        return cls(geometry, p, np.isposinf(p), inflation_m)


def build_cost_map(
    labels: np.ndarray,
    probabilities: np.ndarray,
    geometry: GridGeometry,
    config: PlannerConfig | None = None,
) -> CostMap:
    """The cost map (module doc) from decision ``labels`` (uint8 EMPTY/OCCUPIED/UNKNOWN) and
    ``probabilities`` P(occ) in [0, 1], both ``(height, width)`` on ``geometry``."""
    cfg = config or PlannerConfig()
    labels = np.asarray(labels)
    prob = np.asarray(probabilities, dtype=np.float64)
    if labels.shape != geometry.shape or prob.shape != geometry.shape:
        raise ValueError(f"labels and probabilities must have shape {geometry.shape}")
    if not np.isin(labels, (EMPTY, OCCUPIED, UNKNOWN)).all():
        raise ValueError("labels must be EMPTY (0), OCCUPIED (1) or UNKNOWN (2)")
    if not ((prob >= 0.0) & (prob <= 1.0)).all():
        raise ValueError("probabilities must lie in [0, 1]")
    radius = cfg.inflation_m()
    forbidden = inflate(labels == OCCUPIED, radius, geometry.resolution_m)
    penalty = np.where(labels == UNKNOWN, cfg.unknown_cost_per_m, cfg.occupancy_weight * prob)
    penalty[forbidden] = np.inf
    return CostMap(geometry, np.ascontiguousarray(penalty), forbidden, radius)


def cost_map_from_grid(
    grid: OccupancyGrid, rule: DecisionRule, config: PlannerConfig | None = None
) -> CostMap:
    """:func:`build_cost_map` of a grid decided by ``rule`` (never-observed cells unknown)."""
    return build_cost_map(
        rule.decide(grid), grid.probabilities().astype(np.float64), grid.geometry, config
    )
