"""Map metrics. The radial occupancy profile of fig. 3.34: mean P(occ) of the cells whose
centres lie in each ring of width ``ring_width_m`` around a point."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from framework.grid import OccupancyGrid


@dataclass(frozen=True, slots=True)
class RadialProfile:
    """``inner_m[i]`` inner radius (m) of ring i, ``mean_p[i]`` mean P(occ) in it (NaN if the
    ring holds no cell centre), ``cells[i]`` how many cells it holds."""

    inner_m: np.ndarray
    mean_p: np.ndarray
    cells: np.ndarray

    @property
    def ring_width_m(self) -> float:
        return float(self.inner_m[1] - self.inner_m[0]) if len(self.inner_m) > 1 else 0.0

    def peak(self) -> tuple[float, float]:
        """(ring centre radius in metres, mean P(occ)) of the ring with the highest mean."""
        i = int(np.nanargmax(self.mean_p))
        return float(self.inner_m[i] + 0.5 * self.ring_width_m), float(self.mean_p[i])

    def mean_within(self, lo_m: float, hi_m: float) -> np.ndarray:
        """Means of the rings lying wholly inside ``[lo_m, hi_m]``."""
        w = self.ring_width_m
        keep = (self.inner_m >= lo_m - 1e-9) & (self.inner_m + w <= hi_m + 1e-9)
        return self.mean_p[keep]

    def as_dict(self) -> dict[str, list[float]]:
        return {
            "inner_m": [round(float(r), 6) for r in self.inner_m],
            "mean_p": [None if np.isnan(p) else round(float(p), 6) for p in self.mean_p],  # type: ignore[misc]
            "cells": [int(c) for c in self.cells],
        }


def radial_profile(
    grid: OccupancyGrid, center_m: tuple[float, float], ring_width_m: float, max_radius_m: float
) -> RadialProfile:
    """Mean P(occ) in rings ``[k*w, (k+1)*w)`` of cell-centre distance from ``center_m``."""
    xs, ys = grid.geometry.cell_centers()
    dist = np.hypot(xs - center_m[0], ys - center_m[1])
    n_rings = int(np.ceil(max_radius_m / ring_width_m - 1e-9))
    ring = np.floor(dist / ring_width_m + 1e-9).astype(np.int64)
    p = grid.probabilities().astype(np.float64)
    inside = ring < n_rings
    sums = np.bincount(ring[inside], weights=p[inside], minlength=n_rings)
    counts = np.bincount(ring[inside], minlength=n_rings)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return RadialProfile(np.arange(n_rings) * ring_width_m, means, counts)
