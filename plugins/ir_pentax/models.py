"""The Pentax IR sensor models p(r|d): four range segments (thesis 3.4.5, Table 3.1, App. C).

The characteristic is split into 0-1.5 m, 1.5-3 m, 3-4 m and over 4 m, each with its own
model, measured at 1.5, 3, 4 and 4.8 m (Table 3.1) and expressed in bins of the grid step
q = 0.1 m. Appendix C's ``sensor.cxx`` picks ``D4[3]``, ``D3[5]``, ``D2[7]``, ``D1[11]``
(3, 5, 7, 11 bins, near to far) with ``range > 4``, ``> 3``, ``> 1.5``: a reading exactly
on a bound belongs to the nearer segment.

The measured histograms (fig. 3.23-3.26 b) are only printed as figures, so the default
model is Gaussian with Table 3.1's standard deviation per segment: each segment's fixed
window of bins is centred on the reading and filled from differences of the normal CDF,
then renormalised. The Gaussian does not reproduce the masses the thesis quotes from the
measured histograms (the distributions are "not symmetric"). Centre bin, Gaussian against
measured: 0.5502 / 0.4325 at 3 m, 0.3186 / 0.3630 at 4 m, 0.1825 / 0.2423 at 4.8 m: the
measured error is flatter than Gaussian at 3 m and more peaked at 4 and 4.8 m. First bin:
0.0116 / 0.0588, 0.0185 / 0.0015, 0.0142 / 0.0411, and at 1.5 m ~1e-13 / 0.4874; that last
one fits a histogram whose bin edge, not centre, sits at the reading: N(1500.14 mm, 6.95 mm)
has 0.492 of its mass below 1.5 m. Measured histograms replace the Gaussians through
:class:`PentaxModelConfig` ``segments``.

Bias: Table 3.1's averages miss the true range by +0.14, +2.21, -2.88 and +2.29 mm, at most
3 % of a bin. It is ignored by default; ``include_bias`` shifts each window by minus the
segment's mean error (a reading r then centres the surface pdf on r - (average - true)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.sensor_model_config import check_histogram
from framework.sensor_models import HistogramRangeModel, SegmentedRangeModel, gaussian_bins

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class ErrorStats(NamedTuple):
    """One row of Table 3.1: readings of a target at ``range_m``, in millimetres."""

    range_m: float
    min_mm: float
    mean_mm: float
    max_mm: float
    readings: int
    std_mm: float

    @property
    def bias_m(self) -> float:
        """Average reading minus the true range, metres."""
        return (self.mean_mm - 1000.0 * self.range_m) / 1000.0


TABLE_3_1: tuple[ErrorStats, ...] = (
    ErrorStats(1.5, 1477, 1500.14, 1535, 2007, 6.95),
    ErrorStats(3.0, 2800, 3002.21, 3264, 1972, 66.17),
    ErrorStats(4.0, 3541, 3997.12, 4365, 2030, 122.33),
    ErrorStats(4.8, 4202, 4802.29, 5304, 2018, 219.42),
)

SEGMENT_UPPER_M: tuple[float, ...] = (1.5, 3.0, 4.0, math.inf)
"""Segment bounds (3.4.5); readings beyond 4 m all use the last segment."""

SEGMENT_BINS: tuple[int, ...] = (3, 5, 7, 11)
"""Bins per segment, near to far (Appendix C: D4[3], D3[5], D2[7], D1[11])."""

MEASURED_CENTRAL_BIN = {3.0: 0.4325, 4.0: 0.3630, 4.8: 0.2423}
"""Centre-bin masses of the measured 0.1 m histograms, quoted in 3.4.5."""

MEASURED_FIRST_BIN = {1.5: 0.4874, 3.0: 0.0588, 4.0: 0.0015, 4.8: 0.0411}
"""First-bin masses of the measured 0.1 m histograms, quoted in 3.4.5 (1.5 m: "close range")."""


APPENDIX_C_STEP_M = 0.1  # the step Appendix C's bin counts were chosen for


def _odd_at_least_one(n: int) -> int:
    """An odd bin count, so that one bin is centred on the reading."""
    return max(1, n if n % 2 == 1 else n + 1)


def gaussian_window(sigma_m: float, n_bins: int, bin_width_m: float) -> np.ndarray:
    """Masses of N(0, sigma) in ``n_bins`` bins of ``bin_width_m`` centred on 0, renormalised
    to sum to 1 (Appendix A's ``d1_i``, re-binned at the grid step)."""
    if n_bins < 1 or bin_width_m <= 0 or sigma_m <= 0:
        raise ValueError("need n_bins >= 1, bin_width_m > 0 and sigma_m > 0")
    edges = (np.arange(n_bins + 1) - n_bins / 2.0) * bin_width_m
    masses = gaussian_bins(edges, 0.0, sigma_m)
    return masses / masses.sum()


def pentax_segmented_model(
    bin_width_m: float = 0.1,
    *,
    n_bins: Sequence[int] = SEGMENT_BINS,
    include_bias: bool = False,
) -> SegmentedRangeModel:
    """The four-segment Pentax model with Gaussian windows from Table 3.1 (see module doc).

    ``bin_width_m`` is the grid step q. ``n_bins`` are Appendix C's counts for q = 0.1 m;
    at another step each window keeps its width in metres: ``n = odd(round(n0 * 0.1 / q))``
    bins (at q = 0.05 the 4.8 m window has 23 bins, still +-0.55 m).
    """
    if len(n_bins) != len(TABLE_3_1):
        raise ValueError(f"n_bins needs {len(TABLE_3_1)} counts, one per segment")
    n_bins = [_odd_at_least_one(round(n0 * APPENDIX_C_STEP_M / bin_width_m)) for n0 in n_bins]
    models = [
        HistogramRangeModel(
            gaussian_window(row.std_mm / 1000.0, n, bin_width_m),
            bin_width_m,
            center_bin=n // 2,
            bias_m=-row.bias_m if include_bias else 0.0,
        )
        for row, n in zip(TABLE_3_1, n_bins, strict=True)
    ]
    return SegmentedRangeModel(list(SEGMENT_UPPER_M), list(models))


# -- YAML ----------------------------------------------------------------------------------


class PentaxSegmentConfig(BaseModel):
    """A measured histogram for one segment (fig. 3.23-3.26 b), possibly asymmetric."""

    model_config = STRICT
    upper_m: float | None = Field(
        None, gt=0, description="Upper end of the segment, metres; null: unbounded (last only)."
    )
    masses: list[Annotated[float, Field(ge=0, le=1)]] = Field(
        min_length=1, description="Surface pdf mass per bin, near to far, summing to 1."
    )
    center_bin: int | None = Field(
        None, ge=0, description="Bin centred on the reading; default the middle one."
    )
    bias_m: float = Field(0.0, description="Offset of the centre bin from the reading, metres.")

    @model_validator(mode="after")
    def _histogram(self) -> PentaxSegmentConfig:
        check_histogram(self.masses, self.center_bin)
        return self


class PentaxModelConfig(BaseModel):
    """``kind: pentax_segments``: the thesis's four-segment model, or measured segments."""

    model_config = STRICT
    kind: Literal["pentax_segments"] = Field(description="Pentax IR segmented model (3.4.5).")
    bin_width_m: float | None = Field(None, gt=0, description="Bin step q; default grid size.")
    include_bias: bool = Field(
        False, description="Default model only: shift windows by Table 3.1's mean error."
    )
    segments: list[PentaxSegmentConfig] | None = Field(
        None, min_length=1, description="Measured histograms, near to far; null: Table 3.1."
    )

    @model_validator(mode="after")
    def _bounds(self) -> PentaxModelConfig:
        if self.segments is None:
            return self
        bounds = [s.upper_m for s in self.segments]
        if any(b is None for b in bounds[:-1]):
            raise ValueError("only the last segment may leave upper_m unset (unbounded)")
        finite = [b for b in bounds if b is not None]
        if any(b <= a for a, b in zip(finite, finite[1:], strict=False)):
            raise ValueError(f"segment upper_m must increase, got {bounds}")
        return self


def build_pentax_model(cfg: PentaxModelConfig, default_bin_width_m: float) -> SegmentedRangeModel:
    """The model ``cfg`` describes; ``bin_width_m`` falls back to the grid size."""
    q = cfg.bin_width_m or default_bin_width_m
    if cfg.segments is None:
        return pentax_segmented_model(q, include_bias=cfg.include_bias)
    models = [HistogramRangeModel(s.masses, q, s.center_bin, s.bias_m) for s in cfg.segments]
    bounds = [math.inf if s.upper_m is None else s.upper_m for s in cfg.segments]
    return SegmentedRangeModel(bounds, list(models))
