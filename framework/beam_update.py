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
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np

from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels import _beam_update as _k
from framework.kernels import _two_core as _k2

RASTERIZERS = ("exhaustive", "center_point")
UPDATE_RULES = ("bayes", "thesis")

_RASTERIZER_CODES = {"exhaustive": _k.EXHAUSTIVE, "center_point": _k.CENTER_POINT}
_RULE_CODES = {"bayes": _k.BAYES, "thesis": _k.THESIS}
Threads = Literal[1, 2, "auto"]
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
    threads: Threads = 1,
) -> int:
    """Update ``grid`` in place with every beam of ``beams``, in batch order.

    ``free_probability`` is P[occupied] of a free cell: ``bayes`` adds its log-odds to the
    cell, ``thesis`` writes it into the cell (Appendix C writes 0; pass 0 for that, it is
    clipped to the grid's clamp range like every probability). Returns the number of cell
    updates done (free plus window cells, once per beam that updates them); every updated
    cell is marked in ``grid.observed``.

    ``threads``: ``1``, ``2`` (two spatial tiles on two cores, :mod:`framework.kernels.
    _two_core`) or ``"auto"`` (two where :func:`plan_threads` expects it to pay). The grid
    and the count are bit-identical whichever is used, clamped or not, for both rules.
    """
    r_code, u_code = _codes(rasterizer, rule)
    if threads not in THREADS:
        raise ValueError(f"threads must be one of {THREADS}, got {threads!r}")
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
    args = (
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
    )
    if threads != 1 and g.width >= 2 and (threads == 2 or _may_pay(beams, g)):
        plan = plan_threads(g, beams, rule, threads)
        if plan.threads == 2:
            return _apply_two_tiles(args, beams, g, plan)
    fs, ks = _scratch(beams.masses.shape[1], beams.bin_width_m / g.resolution_m, g.width, g.height)
    return int(_k.apply_beams_kernel(*args, fs, ks))


THREADS = (1, 2, "auto")
AUTO_MIN_CELLS = 150_000.0
"""``auto`` uses two cores from this many estimated cell updates per parallel section: the
hand-over to the second thread and back costs tens of microseconds (about 90 us on a
loaded two-core machine, measured), the kernel does about 240 k updates per millisecond."""
AUTO_MAX_SHARE = 0.75
"""... and only when the larger tile (with the set-up of crossing beams) has at most this
share of the one-core work."""
FIXED_CELLS = 95.0
"""A beam's fixed cost in free-cell equivalents (about 600 cycles at 6.3 per cell)."""
CROSSING_CELLS = 30.0
"""What a beam crossing the cut costs the worker that owns few of its cells: the ray and
column set-up (trigonometry, clipping) before the jump to its tile."""


@dataclass(frozen=True)
class TilePlan:
    """How :func:`apply_beams` will run a batch: ``threads`` (1 or 2), the cut ``split``
    (tile 0 owns columns ``ix < split``), the estimated cost of each tile and of one core
    (cell-update equivalents), the crossing beams, and the ``barriers`` (``thesis``: beams
    whose window may straddle the cut, run on one core between two parallel sections), and
    ``box`` (rows, then columns, half-open) the part of the grid tile 1 may write."""

    threads: int
    split: int
    cost_tiles: tuple[float, float]
    cost_one_core: float
    crossing: int
    barriers: np.ndarray
    ranges: np.ndarray
    box: tuple[int, int, int, int]


def plan_threads(geometry: GridGeometry, beams: BeamBatch, rule: str, threads: Threads) -> TilePlan:
    """The tile plan of a batch: the cut balancing the estimated work, and for ``"auto"``
    whether two cores pay (enough work per parallel section, a balanced cut, a second CPU
    this process may use)."""
    n = len(beams)
    ranges = np.empty((n, 4), np.int64)
    density = np.empty(geometry.width + 1, np.float64)
    box = np.zeros(4, np.int64)
    split, left, right, crossing = _k2.plan_split(
        beams.origins_m, beams.angles_rad, beams.window_start_m, beams.n_bins,
        float(geometry.origin_x_m), float(geometry.origin_y_m), float(geometry.resolution_m),
        beams.bin_width_m, geometry.width, geometry.height, FIXED_CELLS, ranges, density, box,
    )  # fmt: skip
    barriers = np.zeros(n, np.bool_)
    n_barriers = _k2.mark_barriers(ranges, split, barriers) if rule == "thesis" else 0
    one = left + right
    use = 2
    if threads == "auto":
        worst = max(left, right) + CROSSING_CELLS * crossing
        sections = n_barriers + 1
        if _usable_cpus() < 2 or one / sections < AUTO_MIN_CELLS or worst > AUTO_MAX_SHARE * one:
            use = 1
    r0, r1, c0, c1 = (int(v) for v in box)
    return TilePlan(
        use, int(split), (left, right), one, int(crossing), barriers, ranges, (r0, r1, c0, c1)
    )


def _may_pay(beams: BeamBatch, g: GridGeometry) -> bool:
    """An upper bound of the batch's work (every beam as long as the longest) reaches
    :data:`AUTO_MIN_CELLS`: below it ``auto`` is one core without planning (a scan of a few
    hundred beams is ~0.1 ms of kernel, the plan would add a tenth)."""
    longest = float(beams.window_start_m.max()) + beams.masses.shape[1] * beams.bin_width_m
    per_beam = FIXED_CELLS + 1.5 * longest / g.resolution_m
    return len(beams) * per_beam >= AUTO_MIN_CELLS


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()
_FAR = 1 << 40  # beyond any column: tile 0 owns ix < split, tile 1 ix >= split


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gridfuse-tile")
        return _POOL


def _run_tile(args: tuple, g: GridGeometry, ranges: np.ndarray, x_lo: int, x_hi: int,
              b0: int, b1: int) -> int:  # fmt: skip
    masses = args[5]
    fs, ks = _scratch(masses.shape[1], args[10] / g.resolution_m, g.width, g.height)
    return int(_k2.tile_kernel(*args, fs, ks, ranges, x_lo, x_hi, b0, b1))


_PRIVATE = threading.local()


def _private_grid(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Tile 1's grid, kept per calling thread and shape; only its bounding box is ever
    copied in and out (pages outside it are never touched)."""
    if getattr(_PRIVATE, "shape", None) != shape:
        _PRIVATE.lo = np.empty(shape, np.float32)
        _PRIVATE.obs = np.empty(shape, np.bool_)
        _PRIVATE.shape = shape
    return _PRIVATE.lo, _PRIVATE.obs


def _section(args: tuple, g: GridGeometry, plan: TilePlan, b0: int, b1: int) -> int:
    """Beams ``b0..b1`` on both tiles at once: tile 1 on the pool's thread, into a private
    copy of its box (copied back after; tile 0 never writes there), tile 0 on this one."""
    lo, obs = args[0], args[1]
    r0, r1, c0, c1 = plan.box
    if r0 >= r1 or c0 >= c1:  # tile 1 has nothing to do
        return _run_tile(args, g, plan.ranges, -_FAR, _FAR, b0, b1)
    plo, pobs = _private_grid(lo.shape)
    plo[r0:r1, c0:c1] = lo[r0:r1, c0:c1]
    pobs[r0:r1, c0:c1] = obs[r0:r1, c0:c1]
    far_args = (plo, pobs) + args[2:]
    far = _pool().submit(_run_tile, far_args, g, plan.ranges, plan.split, _FAR, b0, b1)
    try:
        total = _run_tile(args, g, plan.ranges, -_FAR, plan.split, b0, b1)
    finally:
        total_far = far.result()
    lo[r0:r1, c0:c1] = plo[r0:r1, c0:c1]
    obs[r0:r1, c0:c1] = pobs[r0:r1, c0:c1]
    return total + total_far


def _apply_two_tiles(args: tuple, beams: BeamBatch, g: GridGeometry, plan: TilePlan) -> int:
    """Both tiles in parallel over each section between ``thesis`` barriers; every barrier
    beam on one core in between."""
    n = len(beams)
    cuts = np.flatnonzero(plan.barriers).tolist() + [n]
    fs, ks = _scratch(beams.masses.shape[1], beams.bin_width_m / g.resolution_m, g.width, g.height)
    total = 0
    b0 = 0
    for cut in cuts:
        if b0 < cut:
            total += _section(args, g, plan, b0, cut)
        if cut < n:
            one = tuple(a[cut : cut + 1] if i in _BEAM_ARGS else a for i, a in enumerate(args))
            total += int(_k.apply_beams_kernel(*one, fs, ks))
        b0 = cut + 1
    return total


_BEAM_ARGS = frozenset(range(2, 7))  # origins, angles, window starts, masses, n_bins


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
