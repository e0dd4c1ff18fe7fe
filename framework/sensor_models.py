"""Range sensor models p(r|d) and the occupancy transform (thesis 3.3.2, 3.4.4-3.4.5, Appendix A).

A range sensor model turns a reading ``r`` (metres) into a piecewise-constant pdf of the
obstacle surface position along the beam: ``n_bins`` bins of width ``q = bin_width_m`` whose
first bin starts ``window_start_m`` from the sensor. Three models:

- :class:`GaussianRangeModel`: bins from differences of the normal CDF (Appendix A, ``d1_i``),
  centred on the reading, ``sigma_m`` constant or growing with range.
- :class:`HistogramRangeModel`: measured bin masses given as a table (fig. 3.23-3.26), one bin
  (``center_bin``) centred on the reading.
- :class:`SegmentedRangeModel`: a model per range interval (the IR sensor's four segments,
  3.4.5 and Appendix C).

The occupancy transform (Appendix A) turns a surface pdf ``q`` into cell occupancy along the
beam: ``p_i = 0.5*q_i + 0.5*sum_{k<=i} q_k``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


def normal_cdf(x: np.ndarray | float, mean: float = 0.0, sigma: float = 1.0) -> np.ndarray:
    """Cumulative normal distribution (MathCAD's ``cnorm`` after standardising)."""
    z = (np.asarray(x, dtype=np.float64) - mean) / (sigma * math.sqrt(2.0))
    erf = np.vectorize(math.erf, otypes=[np.float64])
    return 0.5 * (1.0 + erf(z))


def gaussian_bins(edges_m: np.ndarray, mean_m: float, sigma_m: float) -> np.ndarray:
    """Mass of N(mean, sigma) in each bin ``[edges[i], edges[i+1])``: Appendix A's ``d1_i``."""
    cdf = normal_cdf(np.asarray(edges_m, dtype=np.float64), mean_m, sigma_m)
    return np.diff(cdf)


def occupancy_transform(surface_pdf: np.ndarray) -> np.ndarray:
    """Appendix A: ``p_i = 0.5*q_i + 0.5*sum_{k<=i} q_k`` along the last axis.

    Cells before the surface tend to 0 (empty), the surface cell to 1, cells behind it to 0.5
    (unknown, masked by the surface). An ideal sensor (one bin of mass 1) gives exactly 0/1/0.5.
    """
    q = np.asarray(surface_pdf, dtype=np.float64)
    return 0.5 * q + 0.5 * np.cumsum(q, axis=-1)


def surface_posterior(prior: np.ndarray, likelihood: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Fig. 3.2: posterior = prior times model, normalised to one (``floor`` guards the sum)."""
    num = np.asarray(prior, dtype=np.float64) * np.asarray(likelihood, dtype=np.float64)
    total = max(float(num.sum()), floor)
    if total <= 0.0:
        raise ValueError("prior and model have no overlap: the posterior is undefined")
    return num / total


@dataclass(frozen=True, slots=True)
class BeamWindows:
    """Surface pdf windows for ``n`` readings: start distance (m), masses ``(n, max_bins)``,
    bins used per reading, and the bin width ``q`` in metres."""

    window_start_m: np.ndarray
    masses: np.ndarray
    n_bins: np.ndarray
    bin_width_m: float


SURFACE_RENORMALISATION = 0.4
"""Default exponent of :meth:`RangeSensorModel.surface_windows` (chosen on the room
experiment registered at the true pose, seeds 0-2; seeds 3-9 held out, see the README)."""


class RangeSensorModel(ABC):
    """p(r|d) of a range sensor, expressed as surface pdf windows of bin width ``bin_width_m``."""

    bin_width_m: float

    @abstractmethod
    def bins_for(self, range_m: float) -> tuple[float, np.ndarray]:
        """Window for one reading: (start of bin 0, metres from the sensor; masses summing to 1)."""

    def fixed_shift(self) -> tuple[float, float, np.ndarray] | None:
        """``(add_m, sub_m, masses)`` when every reading's window has the same masses and
        starts at ``(r + add_m) - sub_m`` metres (evaluated in that order), else None."""
        return None

    def fixed_window(self, ranges_m: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(starts, masses)`` when every reading's window has the same masses (only its
        start moves with the reading, :meth:`fixed_shift`), else None. Lets :meth:`windows`
        build a batch with array operations instead of a call of :meth:`bins_for` per
        reading."""
        fixed = self.fixed_shift()
        if fixed is None:
            return None
        add_m, sub_m, masses = fixed
        return ranges_m + add_m - sub_m, masses

    def surface_windows(
        self, ranges_m: np.ndarray, renormalisation: float = SURFACE_RENORMALISATION
    ) -> BeamWindows:
        """:meth:`windows` cut at the surface (``fusion.inverse_model: surface``): each ends
        with the bin holding its reading, the window moves forward half a bin (so that bin
        starts where its centre was: at the reading, or at the reading plus the model's
        bias), and the kept masses are divided by ``S ** renormalisation``, ``S`` the mass
        kept (``0``: cut only, ``1``: the kept window renormalised to sum 1).

        Why: the occupancy transform of Appendix A (``p_c = 0.5 m_c + 0.5 cum_c``) gives
        the cells behind a reading ``p > 0.5``, so every reading adds occupied evidence
        behind a wall, and a 0.1 m wall grows a band of occupied cells on its far side. A
        window centred on the reading also puts its middle bin's centre on the measured
        surface itself, which for the centre-point method (3.4.5) lands on the free side of
        a wall face half of the time. Cut, a reading is evidence of free space up to its
        surface and of the surface in the cell beyond it, on the obstacle's side, and of
        nothing behind. But cut alone, a wide window (the IR's 3-4.8 m segments) leaves its
        reading's cell ``p < 0.5``: it was the mass behind that marked the wall; the
        renormalisation gives some of it back to the kept bins.

        A window clipped at the sensor (a reading nearer than half a window) is located in
        the model's own window (:meth:`bins_for`), so its reading's bin is the one kept
        last; a reading outside its window keeps the bin nearest to it. Limits: the bin kept
        last is the one holding the raw reading, so a model bias of more than half a bin
        moves the cut by a bin (the Pentax biases are at most 3 mm); and a window cannot
        start behind the sensor, so for readings nearer than half a bin (0.05 m at 0.1 m
        bins) the reading's bin is placed up to half a bin further out."""
        if not 0.0 <= renormalisation <= 1.0:
            raise ValueError(f"renormalisation must lie in [0, 1], got {renormalisation}")
        r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
        win = self.windows(r)
        q = win.bin_width_m
        start = win.window_start_m.copy()  # of bin 0 of the model's window, before any clip
        skip = np.zeros(len(r), np.int64)  # bins the clip at the sensor dropped
        for i in np.flatnonzero(win.window_start_m <= 0.0):
            s0, m0 = self.bins_for(float(r[i]))
            if s0 < 0.0:
                start[i] = s0
                skip[i] = _bins_behind_sensor(s0, len(m0), q)
        k = np.floor((r - start) / q + 1e-9).astype(np.int64) - skip
        k = np.clip(k, 0, win.n_bins.astype(np.int64) - 1)
        n = (k + 1).astype(np.int32)
        kept = np.arange(win.masses.shape[1])[None, :] < n[:, None]
        masses = np.where(kept, win.masses, 0.0)
        total = masses.sum(axis=1, keepdims=True)
        masses /= np.where(total > 0.0, total, 1.0) ** renormalisation
        return BeamWindows(np.maximum(start + (skip + 0.5) * q, 0.0), masses, n, q)

    def free_space_windows(self, ranges_m: np.ndarray, free_probability: float) -> BeamWindows:
        """Windows that make readings evidence of free space only (``fusion.
        occupied_max_range_m``): free up to where the reading's whole window (:meth:`windows`)
        starts, no evidence in the window or behind it. Each is one bin of mass
        ``free_probability`` ending at that start (the occupancy transform gives a window's
        first bin ``p = 0.5 m + 0.5 m = m``, so under the bayes rule it is free like the
        cells before it, with ``center_point``; ``exhaustive`` splits the bin over the two
        cells it straddles, each then freer than ``free_probability``, never occupied); a
        window that starts within a bin of the sensor keeps its bin at the sensor.

        Why: a reading far away places its surface no better than its window (Table 3.1:
        std 7 mm at 1.5 m, 66 mm at 3 m, 219 mm at 4.8 m, against 0.1 m cells). Its occupied
        evidence then lands in the cell behind a wall face as often as in the wall's own,
        and the cell behind is never seen free again, while the free part of the readings
        that overshoot clears the wall cell: a band of false occupied cells outside the walls
        and false empty ones in them. The space well before the window is still free."""
        r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
        if not 0.0 <= free_probability < 0.5:
            raise ValueError(f"free_probability must lie in [0, 0.5), got {free_probability}")
        q = self.bin_width_m
        start = np.maximum(self.windows(r).window_start_m - q, 0.0)
        masses = np.full((len(r), 1), free_probability, dtype=np.float64)
        return BeamWindows(start, masses, np.ones(len(r), dtype=np.int32), q)

    def windows(self, ranges_m: np.ndarray) -> BeamWindows:
        """Windows for a batch of readings (metres), zero-padded to the widest window.

        Models whose masses do not depend on the reading (:meth:`fixed_window`) are done in
        bulk; a window that starts behind the sensor is clipped as by :func:`_clip_at_sensor`.
        """
        r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
        fixed = self.fixed_window(r)
        if fixed is None:
            return _stack([_clip_at_sensor(*self.bins_for(float(v)), self.bin_width_m) for v in r],
                          self.bin_width_m)  # fmt: skip
        starts, row = fixed
        n = len(row)
        masses = np.broadcast_to(row, (len(r), n)).copy()
        n_bins = np.full(len(r), n, dtype=np.int32)
        for i in np.flatnonzero(starts < 0.0):  # rare: a reading nearer than half a window
            start, kept = _clip_at_sensor(float(starts[i]), row, self.bin_width_m)
            starts[i], masses[i] = start, 0.0
            masses[i, : len(kept)] = kept
            n_bins[i] = len(kept)
        return BeamWindows(starts, masses, n_bins, self.bin_width_m)


def _stack(rows: list[tuple[float, np.ndarray]], q: float) -> BeamWindows:
    """Per-reading windows ``(start, masses)`` as one zero-padded :class:`BeamWindows`."""
    width = max((len(m) for _, m in rows), default=1)
    masses = np.zeros((len(rows), width), dtype=np.float64)
    starts = np.zeros(len(rows), dtype=np.float64)
    n_bins = np.zeros(len(rows), dtype=np.int32)
    for i, (start, m) in enumerate(rows):
        starts[i] = start
        masses[i, : len(m)] = m
        n_bins[i] = len(m)
    return BeamWindows(starts, masses, n_bins, q)


def _bins_behind_sensor(start: float, n_bins: int, q: float) -> int:
    """How many bins of a window starting at ``start < 0`` lie wholly behind the sensor (at
    most all but the last)."""
    return min(int(math.floor(-start / q + 1e-9)), n_bins - 1)


def _clip_at_sensor(start: float, masses: np.ndarray, q: float) -> tuple[float, np.ndarray]:
    """Drop bins lying wholly behind the sensor (start < 0) and renormalise what is left."""
    if start >= 0.0:
        return start, masses
    skip = _bins_behind_sensor(start, len(masses), q)
    kept = masses[skip:]
    total = kept.sum()
    kept = kept / total if total > 0 else np.full(len(kept), 1.0 / len(kept))
    return max(start + skip * q, 0.0), kept


class HistogramRangeModel(RangeSensorModel):
    """A measured histogram (fig. 3.23-3.26): ``masses`` per bin of ``bin_width_m``, with bin
    ``center_bin`` (default: the middle one) centred on the reading plus ``bias_m``."""

    def __init__(
        self,
        masses: np.ndarray | list[float],
        bin_width_m: float,
        center_bin: int | None = None,
        bias_m: float = 0.0,
    ) -> None:
        m = np.asarray(masses, dtype=np.float64)
        if m.ndim != 1 or len(m) == 0 or np.any(m < 0) or not np.all(np.isfinite(m)):
            raise ValueError("histogram masses must be a non-empty list of finite values >= 0")
        if abs(m.sum() - 1.0) > 1e-6:
            raise ValueError(f"histogram masses must sum to 1, they sum to {m.sum():.6g}")
        self.masses = m
        self.bin_width_m = float(bin_width_m)
        self.center_bin = len(m) // 2 if center_bin is None else int(center_bin)
        if not 0 <= self.center_bin < len(m):
            raise ValueError(f"center_bin {self.center_bin} outside 0..{len(m) - 1}")
        self.bias_m = float(bias_m)

    def bins_for(self, range_m: float) -> tuple[float, np.ndarray]:
        start = range_m + self.bias_m - (self.center_bin + 0.5) * self.bin_width_m
        return start, self.masses

    def fixed_shift(self) -> tuple[float, float, np.ndarray]:
        """The start ``r + bias_m - (center_bin + 0.5) q`` of :meth:`bins_for`."""
        return self.bias_m, (self.center_bin + 0.5) * self.bin_width_m, self.masses


class GaussianRangeModel(RangeSensorModel):
    """Gaussian surface pdf (Appendix A, eq. 3.20) in bins of ``bin_width_m`` centred on the
    reading; ``sigma_m = sigma0_m + sigma_per_m * r + sigma_per_m2 * r**2``; the window spans
    ``+-half_width_sigmas`` standard deviations (at least one bin) and is renormalised."""

    def __init__(
        self,
        sigma0_m: float,
        bin_width_m: float,
        sigma_per_m: float = 0.0,
        sigma_per_m2: float = 0.0,
        half_width_sigmas: float = 3.0,
    ) -> None:
        if sigma0_m < 0 or sigma_per_m < 0 or sigma_per_m2 < 0 or bin_width_m <= 0:
            raise ValueError("sigma terms must be >= 0 and bin_width_m > 0")
        self.sigma0_m, self.sigma_per_m, self.sigma_per_m2 = sigma0_m, sigma_per_m, sigma_per_m2
        self.bin_width_m = float(bin_width_m)
        self.half_width_sigmas = half_width_sigmas

    def sigma_at(self, range_m: float) -> float:
        return self.sigma0_m + self.sigma_per_m * range_m + self.sigma_per_m2 * range_m**2

    def bins_for(self, range_m: float) -> tuple[float, np.ndarray]:
        q = self.bin_width_m
        sigma = self.sigma_at(range_m)
        half = max(0, math.ceil(self.half_width_sigmas * sigma / q - 0.5))
        start = range_m - (half + 0.5) * q
        if sigma == 0.0:
            return start, np.ones(1)
        edges = start + q * np.arange(2 * half + 2)
        m = gaussian_bins(edges, range_m, sigma)
        return start, m / m.sum()

    def fixed_shift(self) -> tuple[float, float, np.ndarray] | None:
        """A constant sigma gives every reading the same masses (computed at 0 m: equal to
        each reading's own to rounding, ~1e-16), starting at ``r + start(0)``."""
        if self.sigma_per_m != 0.0 or self.sigma_per_m2 != 0.0:
            return None
        start0, masses = self.bins_for(0.0)
        return start0, 0.0, masses


class SegmentedRangeModel(RangeSensorModel):
    """A model per range interval (3.4.5): segment ``i`` serves readings in
    ``(upper_m[i-1], upper_m[i]]``; readings beyond the last bound use the last model."""

    def __init__(self, upper_m: list[float], models: list[RangeSensorModel]) -> None:
        if len(upper_m) != len(models) or not models:
            raise ValueError("need one upper bound per segment model")
        if any(b <= a for a, b in zip(upper_m, upper_m[1:], strict=False)):
            raise ValueError("segment upper bounds must increase")
        widths = {m.bin_width_m for m in models}
        if len(widths) != 1:
            raise ValueError(f"all segments must share one bin width, got {sorted(widths)}")
        self.upper_m = list(upper_m)
        self.models = list(models)
        self.bin_width_m = models[0].bin_width_m
        self._upper = np.asarray(self.upper_m, dtype=np.float64)
        self._fixed: _FixedSegments | None | bool = False  # False: not built yet

    def segment_for(self, range_m: float) -> int:
        for i, bound in enumerate(self.upper_m):
            if range_m <= bound:
                return i
        return len(self.models) - 1

    def bins_for(self, range_m: float) -> tuple[float, np.ndarray]:
        return self.models[self.segment_for(range_m)].bins_for(range_m)

    def windows(self, ranges_m: np.ndarray) -> BeamWindows:
        """Windows of a batch of readings (metres), each from its segment's model, zero-padded
        to the widest window of the segments present.

        When every segment's model has a fixed window (:meth:`RangeSensorModel.fixed_shift`:
        the IR array's four histograms) the batch is built at once from a table of the
        segments' shifts and masses (:class:`_FixedSegments`, made on first use: the models
        do not change after construction), the rare windows behind the sensor clipped as by
        :meth:`RangeSensorModel.windows`; otherwise each segment's readings go through its
        own model's :meth:`windows`. Both evaluate each reading's start as its model does.
        """
        r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
        seg = np.minimum(np.searchsorted(self._upper, r, side="left"), len(self.models) - 1)
        if self._fixed is False:
            self._fixed = _FixedSegments.of(self.models)
        fixed = self._fixed
        if fixed is None or len(r) == 0:
            return self._windows_by_segment(r, seg)
        assert isinstance(fixed, _FixedSegments)
        starts = r + fixed.add_m[seg] - fixed.sub_m[seg]
        n_bins = fixed.n_bins[seg]
        masses = fixed.masses[seg, : int(n_bins.max())]
        if starts.min() < 0.0:  # rare: a reading nearer than half a window
            for i in np.flatnonzero(starts < 0.0):
                row = fixed.masses[seg[i], : fixed.n_bins[seg[i]]]
                start, kept = _clip_at_sensor(float(starts[i]), row, self.bin_width_m)
                starts[i], masses[i] = start, 0.0
                masses[i, : len(kept)] = kept
                n_bins[i] = len(kept)
        return BeamWindows(starts, masses, n_bins, self.bin_width_m)

    def _windows_by_segment(self, r: np.ndarray, seg: np.ndarray) -> BeamWindows:
        """Each segment's readings through its own model's :meth:`windows` (in bulk where
        that model can), merged back in reading order."""
        parts = {int(k): self.models[int(k)].windows(r[seg == k]) for k in np.unique(seg)}
        width = max((w.masses.shape[1] for w in parts.values()), default=1)
        masses = np.zeros((len(r), width), dtype=np.float64)
        starts = np.zeros(len(r), dtype=np.float64)
        n_bins = np.zeros(len(r), dtype=np.int32)
        for k, w in parts.items():
            sel = seg == k
            starts[sel], n_bins[sel] = w.window_start_m, w.n_bins
            masses[sel, : w.masses.shape[1]] = w.masses
        return BeamWindows(starts, masses, n_bins, self.bin_width_m)


@dataclass(frozen=True, slots=True)
class _FixedSegments:
    """The fixed windows of a :class:`SegmentedRangeModel`'s segments: per segment ``k`` a
    reading ``r`` starts at ``(r + add_m[k]) - sub_m[k]`` metres (its model's
    :meth:`~RangeSensorModel.fixed_shift`) with the ``n_bins[k]`` masses ``masses[k]``
    (zero-padded to the widest)."""

    add_m: np.ndarray
    sub_m: np.ndarray
    masses: np.ndarray
    n_bins: np.ndarray

    @staticmethod
    def of(models: list[RangeSensorModel]) -> _FixedSegments | None:
        """The table of ``models``; None when one of them has no fixed window."""
        shifts = [m.fixed_shift() for m in models]
        if any(f is None for f in shifts):
            return None
        rows = [np.asarray(f[2], dtype=np.float64) for f in shifts]  # type: ignore[index]
        masses = np.zeros((len(rows), max(len(m) for m in rows)), dtype=np.float64)
        for k, m in enumerate(rows):
            masses[k, : len(m)] = m
        return _FixedSegments(
            np.array([f[0] for f in shifts], dtype=np.float64),  # type: ignore[index]
            np.array([f[1] for f in shifts], dtype=np.float64),  # type: ignore[index]
            masses,
            np.array([len(m) for m in rows], dtype=np.int32),
        )
