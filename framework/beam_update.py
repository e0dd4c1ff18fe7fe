"""Ray updates of an occupancy grid from range beams with a surface pdf (thesis 3.3.2, 3.4.5,
Appendix C): the hot loop of gridfuse, behind checked public functions.

A beam starts at ``origins_m`` with world heading ``angles_rad``. Its sensor model is a
piecewise-constant pdf of the obstacle surface along the beam: bin ``k`` covers distances
``[window_start_m + k q, window_start_m + (k + 1) q)`` with mass ``masses[k]`` (density
``m_k / q``), ``q = bin_width_m``. Per beam:

* free cells get the free-space probability: those crossed entirely before the window
  (``exhaustive``), or before the first bin centre (``center_point``: such a cell holds no
  centre, so it gets no mass; it is free space in front of the surface, as the sampling of
  Appendix C's ``assignFreeCells`` makes it);
* window cells get the surface mass ``m_c`` the rasterizer assigns them (``exhaustive``,
  fig. 3.29/3.30: the pdf integrated over the cell's chord; ``center_point``, fig. 3.31/3.32,
  the thesis's method: each bin's whole mass to the cell holding its centre, cells without a
  centre left alone);
* the rule turns masses into cell probabilities with the occupancy transform
  ``p_c = 0.5 m_c + 0.5 cum_c`` (Appendix A; ``cum_c`` the mass of the window cells up to and
  including ``c``): ``bayes`` adds ``logit(p_c)`` to the log-odds (cell-wise binary Bayes,
  3.19, prior 0.5 as the sensor's reference); ``thesis`` is Appendix C's
  ``Sensor::computePostDistr``: posterior ``prior * m_c`` normalised over the window, then
  transformed and written over the cell.

Probabilities are clipped into the grid's clamp range before ``logit`` (finite for 0 and 1),
and every log-odds is clamped to ``grid.clamp_log_odds`` after every cell update.

Numerics: positions are divided by the resolution (continuous cell coordinates); a chord of
at most ``1e-10`` cells is a touch (a ray through a grid vertex), not a crossing; a cell is
free when the beam leaves it at most ``1e-9`` cells past the window start. Free cells are
updated in float32, the grid's precision (an ulp from a float64 sum at most), window cells
in float64. Beams are applied one after the other: a batch gives exactly the grid its beams
give one at a time. The kernels release the GIL.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels import _beam_update as _k

RASTERIZERS = ("exhaustive", "center_point")
UPDATE_RULES = ("bayes", "thesis")

_RASTERIZER_CODES = {"exhaustive": _k.EXHAUSTIVE, "center_point": _k.CENTER_POINT}
_RULE_CODES = {"bayes": _k.BAYES, "thesis": _k.THESIS}
_F32 = np.dtype(np.float32)
_BOOL = np.dtype(np.bool_)


def _float_array(name: str, value: object, ndim: int) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


@dataclass(frozen=True)
class BeamBatch:
    """``n`` beams in world metres/radians with their surface pdfs (see the module doc).

    ``masses`` is ``(n, max_bins)``, zero padded: only the first ``n_bins[i]`` entries of
    row ``i`` are used (normally summing to 1). Arrays are converted to C-contiguous
    float64 (``n_bins`` to int32) and checked on construction.
    """

    origins_m: np.ndarray
    angles_rad: np.ndarray
    window_start_m: np.ndarray
    masses: np.ndarray
    n_bins: np.ndarray
    bin_width_m: float

    def __post_init__(self) -> None:
        origins = _float_array("origins_m", self.origins_m, 2)
        angles = _float_array("angles_rad", self.angles_rad, 1)
        starts = _float_array("window_start_m", self.window_start_m, 1)
        masses = _float_array("masses", self.masses, 2)
        n = angles.shape[0]
        if origins.shape != (n, 2):
            raise ValueError(f"origins_m must have shape ({n}, 2), got {origins.shape}")
        if starts.shape != (n,):
            raise ValueError(f"window_start_m must have shape ({n},), got {starts.shape}")
        if masses.shape[0] != n or (n > 0 and masses.shape[1] < 1):
            raise ValueError(f"masses must have shape ({n}, max_bins >= 1), got {masses.shape}")
        if np.any(masses < 0):
            raise ValueError("masses must be >= 0")
        if np.any(starts < 0):
            raise ValueError("window_start_m must be >= 0")
        raw_bins = np.asarray(self.n_bins)
        if raw_bins.shape != (n,) or not (
            np.issubdtype(raw_bins.dtype, np.integer) or raw_bins.size == 0
        ):
            raise ValueError(f"n_bins must be integers of shape ({n},), got {raw_bins.shape}")
        n_bins = np.ascontiguousarray(raw_bins, dtype=np.int32)
        if np.any(n_bins < 1) or np.any(n_bins > masses.shape[1]):
            raise ValueError(f"n_bins must lie in [1, {masses.shape[1]}]")
        q = float(self.bin_width_m)
        if not (q > 0 and math.isfinite(q)):
            raise ValueError(f"bin_width_m must be positive and finite, got {self.bin_width_m}")
        for name, arr in (
            ("origins_m", origins),
            ("angles_rad", angles),
            ("window_start_m", starts),
            ("masses", masses),
            ("n_bins", n_bins),
            ("bin_width_m", q),
        ):
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.angles_rad.shape[0])


def _codes(rasterizer: str, rule: str) -> tuple[int, int]:
    if rasterizer not in _RASTERIZER_CODES:
        raise ValueError(f"unknown rasterizer {rasterizer!r}; valid choices: {RASTERIZERS}")
    if rule not in _RULE_CODES:
        raise ValueError(f"unknown update rule {rule!r}; valid choices: {UPDATE_RULES}")
    return _RASTERIZER_CODES[rasterizer], _RULE_CODES[rule]


def _check_grid(grid: OccupancyGrid) -> None:
    lo, obs = grid.log_odds, grid.observed
    g = grid.geometry
    shape = (g.height, g.width)
    lo_flags, obs_flags = lo.flags, obs.flags
    if lo.dtype != _F32 or lo.shape != shape or not lo_flags.c_contiguous:
        raise ValueError(f"grid.log_odds must be C-contiguous float32 of shape {shape}")
    if obs.dtype != _BOOL or obs.shape != shape or not obs_flags.c_contiguous:
        raise ValueError(f"grid.observed must be C-contiguous bool of shape {shape}")
    if not (lo_flags.writeable and obs_flags.writeable):
        raise ValueError("grid.log_odds and grid.observed must be writeable")


def apply_beams(
    grid: OccupancyGrid,
    beams: BeamBatch,
    *,
    rasterizer: str = "center_point",
    rule: str = "bayes",
    free_probability: float = 0.3,
) -> int:
    """Update ``grid`` in place with every beam of ``beams``, in batch order.

    ``free_probability`` is P[occupied] of a free cell: ``bayes`` adds its log-odds to the
    cell, ``thesis`` writes it into the cell (Appendix C writes 0; pass 0 for that, it is
    clipped to the grid's clamp range like every probability). Returns the number of cell
    updates done (free plus window cells, once per beam that updates them); every updated
    cell is marked in ``grid.observed``.
    """
    r_code, u_code = _codes(rasterizer, rule)
    fp_free = float(free_probability)
    if not 0.0 <= fp_free <= 1.0:
        raise ValueError(f"free_probability must lie in [0, 1], got {free_probability}")
    if not isinstance(beams, BeamBatch):
        raise TypeError(f"beams must be a BeamBatch, got {type(beams).__name__}")
    _check_grid(grid)
    if beams.angles_rad.shape[0] == 0:
        return 0
    g = grid.geometry
    pmin, pmax = float(grid.clamp_min), float(grid.clamp_max)
    p_free = min(max(fp_free, pmin), pmax)
    fs, ks = _scratch(beams.masses.shape[1], beams.bin_width_m / g.resolution_m, g.width, g.height)
    return int(
        _k.apply_beams_kernel(
            grid.log_odds,
            grid.observed,
            beams.origins_m,
            beams.angles_rad,
            beams.window_start_m,
            beams.masses,
            beams.n_bins,
            float(g.origin_x_m),
            float(g.origin_y_m),
            float(g.resolution_m),
            beams.bin_width_m,
            math.log(p_free / (1.0 - p_free)),
            pmin,
            pmax,
            float(grid.clamp_log_odds[0]),
            float(grid.clamp_log_odds[1]),
            r_code,
            u_code,
            fs,
            ks,
        )
    )


_SCRATCH = threading.local()


def _scratch(max_bins: int, qc: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The batch kernel's scratch (layout in its docstring), kept per thread between calls:
    a scan is a few hundred beams, and allocating per call was a tenth of its time."""
    key = (max_bins, qc, width, height)
    local = _SCRATCH
    if getattr(local, "key", None) != key:
        cap = _k.window_capacity(max_bins, qc, width, height)
        mb = max_bins + 1
        local.fs = np.empty(3 * cap + mb * mb + 2 * mb, np.float64)
        local.ks = np.empty(3 * cap + mb * mb + 1, np.int64)
        local.key = key
    return local.fs, local.ks


def _one_beam(
    geometry: GridGeometry,
    origin_m: object,
    angle_rad: float,
    window_start_m: float,
    masses_1d: object,
    bin_width_m: float,
    rasterizer: str,
    want_window: bool,
) -> tuple[np.ndarray, np.ndarray]:
    masses = np.zeros((1, 1)) if masses_1d is None else np.reshape(masses_1d, (1, -1))
    beam = BeamBatch(
        np.reshape(origin_m, (1, 2)),
        np.array([angle_rad]),
        np.array([window_start_m]),
        masses,
        np.array([masses.shape[1]], np.int32),
        bin_width_m,
    )
    r_code, _ = _codes(rasterizer, "bayes")
    n = int(beam.n_bins[0])
    cap = geometry.width + geometry.height + n + 2
    ix = np.empty(cap, np.int64)
    iy = np.empty(cap, np.int64)
    m = np.empty(cap, np.float64)
    k = _k.rasterize_one(
        float(geometry.origin_x_m),
        float(geometry.origin_y_m),
        float(geometry.resolution_m),
        geometry.width,
        geometry.height,
        beam.origins_m[0, 0],
        beam.origins_m[0, 1],
        beam.angles_rad[0],
        beam.window_start_m[0],
        beam.masses,
        n,
        beam.bin_width_m,
        r_code,
        want_window,
        ix,
        iy,
        np.empty(cap, np.int64),
        m,
        np.empty(cap, np.int64),
        np.empty(n + 1, np.float64),
        np.zeros(1, np.float32),
        np.zeros(1, np.bool_),
    )
    return np.stack([ix[:k], iy[:k]], axis=1), m[:k].copy()


def rasterize_beam(
    geometry: GridGeometry,
    origin_m: object,
    angle_rad: float,
    window_start_m: float,
    masses_1d: object,
    bin_width_m: float,
    rasterizer: str,
) -> tuple[np.ndarray, np.ndarray]:
    """The window cells of one beam, for inspection, tests and recording.

    Returns ``(cells, mass)``: ``cells`` ``(k, 2)`` int64 as ``(ix, iy)`` in order along the
    beam, ``mass`` ``(k,)`` float64 the surface mass ``m_c`` each receives (before any rule).
    Same walkers as :func:`apply_beams`.
    """
    return _one_beam(
        geometry, origin_m, angle_rad, window_start_m, masses_1d, bin_width_m, rasterizer, True
    )


def free_cells(
    geometry: GridGeometry,
    origin_m: object,
    angle_rad: float,
    window_start_m: float,
    rasterizer: str = "exhaustive",
    bin_width_m: float | None = None,
) -> np.ndarray:
    """Cells ``(k, 2)`` int64 ``(ix, iy)`` a beam updates as free space, in order along the
    beam, inside the grid: those it crosses entirely before ``window_start_m``
    (``exhaustive``), or before its first bin centre ``window_start_m + bin_width_m / 2``
    (``center_point``; ``bin_width_m`` defaults to the grid resolution)."""
    q = geometry.resolution_m if bin_width_m is None else bin_width_m
    cells, _ = _one_beam(geometry, origin_m, angle_rad, window_start_m, None, q, rasterizer, False)
    return cells


def warm_up(rasterizer: str = "center_point", rule: str = "bayes") -> None:
    """Compile (or load from numba's cache) the kernels a run will use, on a 4 x 4 grid, so
    that their start-up cost is not counted as run time."""
    grid = OccupancyGrid(GridGeometry(0.1, 4, 4))
    beam = BeamBatch(
        np.array([[0.05, 0.05]]), np.array([0.3]), np.array([0.1]), np.array([[0.5, 0.5]]),
        np.array([2], np.int32), 0.1,
    )  # fmt: skip
    apply_beams(grid, beam, rasterizer=rasterizer, rule=rule)
    rasterize_beam(grid.geometry, (0.05, 0.05), 0.3, 0.1, [0.5, 0.5], 0.1, rasterizer)
