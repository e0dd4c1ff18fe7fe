"""Occupancy grid (thesis 3.3.1): a 2-D lattice of cells, each holding P[s(C) = OCC].

Storage is log-odds ``L = ln(p / (1 - p))`` in float32 (prior 0.5 is 0.0), clamped to
``[clamp_min, clamp_max]`` so that no cell ever becomes certain. Arrays are indexed
``[iy, ix]``: row ``iy`` grows with world ``y``, column ``ix`` with world ``x``; cell
``(ix, iy)`` covers ``[origin_x + ix*res, origin_x + (ix+1)*res)`` in x (same in y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def logit(p: float) -> float:
    """Log-odds of a probability in (0, 1)."""
    return math.log(p / (1.0 - p))


def probability_from_log_odds(log_odds: np.ndarray) -> np.ndarray:
    """Elementwise ``1 / (1 + exp(-L))`` as float32; exact 0.5 where ``L == 0``."""
    lo = np.asarray(log_odds, dtype=np.float32)
    with np.errstate(over="ignore"):  # exp(-L) = inf below L = -88.7 gives exactly 0
        return (1.0 / (1.0 + np.exp(-lo))).astype(np.float32)


@dataclass(frozen=True, slots=True)
class GridGeometry:
    """Where the lattice lies: ``resolution_m`` cell side, ``width`` x ``height`` cells, and
    the world coordinates (metres) of the lower-left corner of cell (0, 0)."""

    resolution_m: float
    width: int
    height: int
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0

    def __post_init__(self) -> None:
        if not (self.resolution_m > 0 and math.isfinite(self.resolution_m)):
            raise ValueError(f"resolution_m must be positive and finite, got {self.resolution_m}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"grid size must be positive, got {self.width} x {self.height}")

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(height, width)``."""
        return (self.height, self.width)

    @property
    def extent_m(self) -> tuple[float, float]:
        return (self.width * self.resolution_m, self.height * self.resolution_m)

    def world_to_cell_coords(self, xy: np.ndarray) -> np.ndarray:
        """Continuous cell coordinates (units of cells) of world points ``(n, 2)`` metres."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.empty_like(pts)
        out[:, 0] = (pts[:, 0] - self.origin_x_m) / self.resolution_m
        out[:, 1] = (pts[:, 1] - self.origin_y_m) / self.resolution_m
        return out

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Integer cell indices ``(n, 2)`` as ``(ix, iy)``; may lie outside the grid."""
        return np.floor(self.world_to_cell_coords(xy)).astype(np.int64)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates of every cell centre, two arrays of shape ``(height, width)``."""
        xs = self.origin_x_m + (np.arange(self.width) + 0.5) * self.resolution_m
        ys = self.origin_y_m + (np.arange(self.height) + 0.5) * self.resolution_m
        return np.meshgrid(xs, ys)

    def cell_to_world(self, ij: np.ndarray) -> np.ndarray:
        """World coordinates (metres) of the centres of cells ``(n, 2)`` given as ``(ix, iy)``."""
        c = np.asarray(ij, dtype=np.float64).reshape(-1, 2)
        out = np.empty_like(c)
        out[:, 0] = self.origin_x_m + (c[:, 0] + 0.5) * self.resolution_m
        out[:, 1] = self.origin_y_m + (c[:, 1] + 0.5) * self.resolution_m
        return out

    def contains_cell(self, ix: int, iy: int) -> bool:
        return 0 <= ix < self.width and 0 <= iy < self.height


class OccupancyGrid:
    """Log-odds occupancy grid with a prior, clamping limits and a mask of observed cells.

    ``prior`` is the probability every cell starts at (0.5 = maximum entropy, 3.3.2);
    ``clamp_min``/``clamp_max`` are probabilities bounding every cell after each update.
    """

    def __init__(
        self,
        geometry: GridGeometry,
        prior: float = 0.5,
        clamp_min: float = 0.001,
        clamp_max: float = 0.999,
    ) -> None:
        if not 0.0 < clamp_min < prior < clamp_max < 1.0:
            raise ValueError(
                f"need 0 < clamp_min < prior < clamp_max < 1, got {clamp_min}, {prior}, {clamp_max}"
            )
        self.geometry = geometry
        self.prior = prior
        self.clamp_min = clamp_min
        self.clamp_max = clamp_max
        self.prior_log_odds = np.float32(logit(prior))
        self.clamp_log_odds = (np.float32(logit(clamp_min)), np.float32(logit(clamp_max)))
        self.log_odds = np.full(geometry.shape, self.prior_log_odds, dtype=np.float32)
        self.observed = np.zeros(geometry.shape, dtype=np.bool_)

    def probabilities(self) -> np.ndarray:
        """P[s(C) = OCC] for every cell, float32 ``(height, width)``."""
        return probability_from_log_odds(self.log_odds)

    def reset(self) -> None:
        self.log_odds.fill(self.prior_log_odds)
        self.observed.fill(False)

    def copy(self) -> OccupancyGrid:
        g = OccupancyGrid(self.geometry, self.prior, self.clamp_min, self.clamp_max)
        g.log_odds[...] = self.log_odds
        g.observed[...] = self.observed
        return g
