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
in float64. Beams are applied one after the other: on one core a batch gives exactly the grid its
beams give one at a time. The kernels release the GIL.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Literal

import numpy as np

from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels import _beam_update as _k
from framework.kernels import _two_core as _tc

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

    def repeated(self, k: int, origins_m: np.ndarray, angles_rad: np.ndarray) -> BeamBatch:
        """This batch's windows ``k`` times over, with new beam geometry: beam ``j * n + i``
        has beam ``i``'s window and ``origins_m[j * n + i]``, ``angles_rad[j * n + i]``
        (float64, C-contiguous, finite: checked). The windows were checked when this batch
        was made, so only the geometry is (the wheel-scale calibration's candidates)."""
        n = len(self)
        origins = np.ascontiguousarray(origins_m, dtype=np.float64)
        angles = np.ascontiguousarray(angles_rad, dtype=np.float64)
        if origins.shape != (k * n, 2) or angles.shape != (k * n,):
            raise ValueError(
                f"need origins ({k * n}, 2) and angles ({k * n},), got {origins.shape}, "
                f"{angles.shape}"
            )
        if not (np.isfinite(origins).all() and np.isfinite(angles).all()):
            raise ValueError("origins_m and angles_rad must be finite")
        out = object.__new__(BeamBatch)
        for name, arr in (
            ("origins_m", origins),
            ("angles_rad", angles),
            ("window_start_m", np.tile(self.window_start_m, k)),
            ("masses", np.tile(self.masses, (k, 1))),
            ("n_bins", np.tile(self.n_bins, k)),
            ("bin_width_m", self.bin_width_m),
        ):
            object.__setattr__(out, name, arr)
        return out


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
    merge: Merge = "composed",
) -> int:
    """Update ``grid`` in place with every beam of ``beams``, in batch order.

    ``free_probability`` is P[occupied] of a free cell: ``bayes`` adds its log-odds to the
    cell, ``thesis`` writes it into the cell (Appendix C writes 0; pass 0 for that, it is
    clipped to the grid's clamp range like every probability). Returns the number of cell
    updates done (free plus window cells, once per beam that updates them); every updated
    cell is marked in ``grid.observed``.

    ``threads``: ``1``, ``2`` or ``"auto"`` (two where :func:`plan_threads` expects it to
    pay). With two, the second core composes the later part of the batch into per-cell maps
    ``L -> clamp(...)`` while this one updates the grid with the earlier part; the maps are
    then applied (:func:`framework.kernels._traverse.compose_add`). Every cell gets the same
    updates and clamps in the same order as on one core and the count is the same; only the
    float32 sums are rounded in another order (up to about 2e-5 in log-odds over many
    updates). ``bayes`` only: ``thesis`` reads each cell's prior, so ``threads=2`` with it
    is an error and ``"auto"`` stays on one core.

    ``merge`` chooses how the second core's part reaches the grid: ``"composed"`` (above:
    every clamp in order) or ``"increments"``: the second core sums its part's log-odds
    increments per cell, unclamped, into a private grid, and the merge adds each sum to the
    grid and clamps once (the issue's "private grids merged over a dirty bounding box").
    The split is not planned: this thread takes beams from the front of the batch, the
    second core from the back, until they meet (:func:`_apply_two_cores_balanced`), so a
    core waits for the other at most for its last claim (and the second core for this one's
    first); the beams before the meeting point are applied as on one core. A cell update
    there costs what one on the grid does, so two cores come nearer to twice one; the grid
    equals one core's up to float32 rounding while no clamp binds in the second part, and
    differs where one does (a cell the second part drives into a clamp and back out keeps
    its overshoot). Where the cores meet depends on their timing, so with ``"increments"``
    the same batch on the same grid can give another grid from one call to the next (in
    those roundings and overshoots); one core and ``"composed"`` give the same grid every
    time.
    """
    r_code, u_code = _codes(rasterizer, rule)
    if threads not in THREADS:
        raise ValueError(f"threads must be one of {THREADS}, got {threads!r}")
    if merge not in MERGES:
        raise ValueError(f"merge must be one of {MERGES}, got {merge!r}")
    if threads == 2 and rule != "bayes":
        raise ValueError(
            f"threads=2 needs rule 'bayes': rule {rule!r} reads each cell's prior, so a "
            "batch's beams cannot be split between cores"
        )
    fp_free = float(free_probability)
    if not 0.0 <= fp_free <= 1.0:
        raise ValueError(f"free_probability must lie in [0, 1], got {free_probability}")
    if not isinstance(beams, BeamBatch):
        raise TypeError(f"beams must be a BeamBatch, got {type(beams).__name__}")
    _check_grid(grid)
    if beams.angles_rad.shape[0] == 0:
        return 0
    g = grid.geometry
    args = _kernel_args(grid, beams, r_code, u_code, fp_free)
    if threads == 2 and merge == "increments" and len(beams) >= 2:
        return _apply_two_cores_balanced(args, beams, g)  # the split is found as it runs
    if threads != 1 and rule == "bayes" and (threads == 2 or _may_pay(beams, g)):
        plan = plan_threads(g, beams, rule, threads, merge)
        if plan.threads == 2:
            if merge == "increments":
                return _apply_two_cores_balanced(args, beams, g)
            return _apply_two_cores(args, beams, g, plan)
    fs, ks = _scratch(beams.masses.shape[1], beams.bin_width_m / g.resolution_m, g.width, g.height)
    return int(_k.apply_beams_kernel(*args, fs, ks))


def _kernel_args(
    grid: OccupancyGrid, beams: BeamBatch, r_code: int, u_code: int, free_probability: float
) -> tuple:
    """The batch kernel's arguments but its scratch: the grid, the beams, the geometry, the
    free log-odds (``free_probability`` clipped to the clamps), the clamps, the codes."""
    g = grid.geometry
    pmin, pmax = float(grid.clamp_min), float(grid.clamp_max)
    p_free = min(max(free_probability, pmin), pmax)
    return (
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


THREADS = (1, 2, "auto")
MERGES = ("composed", "increments")
Merge = Literal["composed", "increments"]
AUTO_MIN_CELLS = 150_000.0
"""``auto`` uses two cores from this many estimated cell updates per batch: the hand-over
to the second thread and back costs tens of microseconds, the merge about a nanosecond per
cell of its box, the kernel does about 240 k updates per millisecond."""
FIXED_CELLS = 95.0
"""A beam's fixed cost in free-cell equivalents (about 600 cycles at 6.3 per cell)."""
COMPOSE_COST = 1.34
"""Cost of a cell update on composed maps (three float32 per cell) against a plain one;
the second core gets correspondingly fewer beams."""
INCREMENT_COST = 1.02
"""The same for summed increments (``merge="increments"``), in :func:`plan_threads`'
estimate only: :func:`apply_beams` finds that split while the batch runs (a cell update
costs what one on the grid does; the second core starts about 0.03 ms later)."""


@dataclass(frozen=True)
class ThreadPlan:
    """How :func:`apply_beams` runs a batch: ``threads`` (1 or 2); with two and composed
    maps, this thread applies beams ``0:split`` to the grid while the second core composes
    beams ``split:`` into per-cell maps (:func:`framework.kernels._traverse.compose_add`),
    merged over ``box`` (rows, then columns, half-open: where those beams may write)
    afterwards; ``None``: the second core finds the box after its beams. Summed increments
    use only ``threads`` (their split is found as the batch runs). ``cost`` is the
    estimated work of each part (cell-update equivalents)."""

    threads: int
    split: int
    cost: tuple[float, float]
    box: tuple[int, int, int, int] | None


CELLS_PER_CELL = 1.27
"""Cells a beam crosses per cell of its length: at most 1.5, on average 1.27."""


BOX_EXACT_CELLS = 2.0**40
"""Coordinates (and reaches) up to this many cells from 0: an ulp is at most 2**-12 cells,
so the box's cell of slack holds the kernels' rounding."""


def _box(beams: BeamBatch, g: GridGeometry, b0: int) -> tuple[int, int, int, int]:
    """Rows and columns (half-open, clipped to the grid) that beams ``b0:`` may write
    (:func:`framework.kernels._two_core.merge_box`)."""
    return _tc.merge_box(beams.origins_m, beams.window_start_m, beams.n_bins, beams.bin_width_m,
                        b0, float(g.origin_x_m), float(g.origin_y_m), float(g.resolution_m),
                        g.width, g.height, BOX_EXACT_CELLS)  # fmt: skip


def plan_threads(
    geometry: GridGeometry,
    beams: BeamBatch,
    rule: str,
    threads: Threads,
    merge: Merge = "composed",
) -> ThreadPlan:
    """The split of a batch between two cores, balancing the estimated work (the second
    core's cells cost :data:`COMPOSE_COST`, or :data:`INCREMENT_COST` with ``merge=
    "increments"``, whose batches :func:`apply_beams` splits as they run and uses only the
    decision), and for ``"auto"`` whether two cores pay:
    ``bayes`` (``thesis`` reads each cell's prior, so its beams cannot be split), enough
    work (:data:`AUTO_MIN_CELLS`, and four times the merge's box) and a second CPU this
    process may use."""
    n = len(beams)
    # this thread takes beams 0:split, about c / (1 + c) of the work (c the second's cost)
    c = COMPOSE_COST if merge == "composed" else INCREMENT_COST
    args = (beams.window_start_m, beams.n_bins, beams.bin_width_m, geometry.resolution_m,
            FIXED_CELLS, CELLS_PER_CELL)  # fmt: skip
    split, first, total = _k.split_by_cost(*args, c / (1.0 + c))
    if n >= 2 and not 1 <= split <= n - 1:  # each core gets a beam
        split = min(max(split, 1), n - 1)
        first = total * split / n
    part = (first, total - first)
    use = 2 if n >= 2 and rule == "bayes" else 1
    box = None  # for threads 2, the second core finds it while this one works
    if threads == "auto" and use == 2:
        box = _box(beams, geometry, split)
        box_cells = (box[1] - box[0]) * (box[3] - box[2])
        if _usable_cpus() < 2 or total < max(AUTO_MIN_CELLS, 4.0 * box_cells):
            use = 1
    return ThreadPlan(use, split, part, box)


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


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gridfuse-compose")
        return _POOL


_PRIVATE = threading.local()


def _composed_maps(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The second core's composed maps ``(height, width, 3)`` float32 (identity ``(0, -inf,
    inf)``) and a scratch ``observed`` the kernel's signature needs (composing marks
    nothing), kept per calling thread and grid shape: the merge resets what it applied, so
    they are built once."""
    if getattr(_PRIVATE, "shape", None) != shape or getattr(_PRIVATE, "dirty", False):
        cm = np.empty(shape + (3,), np.float32)
        cm[..., 0] = 0.0
        cm[..., 1] = -np.inf
        cm[..., 2] = np.inf
        _PRIVATE.cm = cm
        _PRIVATE.cobs = np.zeros(shape, np.bool_)
        _PRIVATE.shape = shape
        _PRIVATE.dirty = False
    return _PRIVATE.cm, _PRIVATE.cobs


@dataclass
class _PrivateSums:
    """The second core's private grid of summed increments (float32, ``-0.0`` in a cell no
    beam updated: the kernel's ``MODE_SUM`` writes no ``observed`` marks, half the stores of
    a free-cell column) and whether it is all ``-0.0`` (``clean``). Only the second core
    writes it: it resets the merge box once both halves are merged (:func:`_tc.reset_sums`),
    or the whole grid before its first claim when a batch left it ``clean = False``
    (failed, interrupted, new). Why not in the merge, as before: memory the other core
    wrote last must travel to the core that writes it next, and in the kernel's scattered
    stores that cost the second core 10-30 % of its rate on the room benchmark."""

    inc: np.ndarray
    clean: bool = False


def _increment_grids(shape: tuple[int, int]) -> _PrivateSums:
    """The :class:`_PrivateSums` of the calling thread for a grid of ``shape``."""
    sums = getattr(_PRIVATE, "sums", None)
    if sums is None or sums.inc.shape != shape:
        sums = _PRIVATE.sums = _PrivateSums(np.empty(shape, np.float32))
    return sums


_NO_OBSERVED = np.zeros(0, np.bool_)
"""The ``observed`` of a kernel call into summed increments (the second core's
:data:`_k.sums_claim_loop`): never written."""


def _beam_slice(args: tuple, b0: int, b1: int) -> tuple:
    return tuple(a[b0:b1] if i in _BEAM_ARGS else a for i, a in enumerate(args))


_BEAM_ARGS = frozenset(range(2, 7))  # origins, angles, window starts, masses, n_bins


def _compose_part(args: tuple, cm: np.ndarray, cobs: np.ndarray, g: GridGeometry) -> int:
    """The second core's part of a composed batch into its composed maps ``cm`` (``cobs``
    a scratch ``observed``)."""
    fs, ks = _scratch(args[5].shape[1], args[10] / g.resolution_m, g.width, g.height)
    return int(_k.apply_beams_kernel(cm, cobs, *args[2:], fs, ks))


_LMIN_ARG = 14  # the kernel's log-odds clamps (lmin, lmax) are arguments 14 and 15


@dataclass
class _Handover:
    """What the two threads of a composed batch share: the merge's ``box`` (found by the
    second core when the plan has none, after its beams)."""

    box: tuple[int, int, int, int] | None


def _end_args(args: tuple, inc: np.ndarray, beams: BeamBatch, g: GridGeometry) -> tuple:
    """What the end-of-batch kernels take after the split
    (:func:`framework.kernels._two_core.merge_half`): the beams and geometry of the merge
    box, the grid and private sums as the flat views the merge takes (``observed`` as
    uint8, the sums also as uint32), the grid's size and the clamps (log-odds) as float32."""
    lo, obs = args[0], args[1]
    flat_inc = inc.reshape(-1)
    return (beams.origins_m, beams.window_start_m, beams.n_bins, beams.bin_width_m,
            float(g.origin_x_m), float(g.origin_y_m), float(g.resolution_m), BOX_EXACT_CELLS,
            lo.reshape(-1), obs.reshape(-1).view(np.uint8), flat_inc, flat_inc.view(np.uint32),
            g.width, g.height, np.float32(args[_LMIN_ARG]),
            np.float32(args[_LMIN_ARG + 1]))  # fmt: skip


def _second_core(
    args: tuple,
    priv: np.ndarray,
    pobs: np.ndarray,
    g: GridGeometry,
    beams: BeamBatch,
    split: int,
    hand: _Handover,
) -> int:
    """The pool thread's side of a composed batch: its beams into the composed maps, then
    the merge box if the plan has none."""
    total = _compose_part(args, priv, pobs, g)
    if hand.box is None:  # after the beams: they start sooner, and only the merge needs it
        hand.box = _box(beams, g, split)
    return total


def _join(far: Future) -> int:
    """The second core's result once it has finished, even if this thread is interrupted
    meanwhile (Ctrl-C): it may still be merging its half into the grid, which must not be
    written after the call has returned or raised; the interrupt is raised after."""
    interrupted: BaseException | None = None
    while not far.done():
        try:
            wait([far])
        except BaseException as e:  # noqa: BLE001 - re-raised below, once the thread is done
            interrupted = e
    if interrupted is not None:
        raise interrupted
    return int(far.result())


def _apply_two_cores(args: tuple, beams: BeamBatch, g: GridGeometry, plan: ThreadPlan) -> int:
    """``merge="composed"``: beams ``0:split`` on this thread into the grid, beams ``split:``
    at the same time on the pool's thread into composed maps, then those applied to the
    grid: every cell gets its clamped updates in batch order, as on one core (sums rounded
    in another order). The split is fixed: the maps cost more per cell than the grid does
    (:data:`COMPOSE_COST`), and composing a part in front of another would cost a merge."""
    lo, obs = args[0], args[1]
    far_args = _beam_slice(args, plan.split, len(beams))
    priv, pobs = _composed_maps(lo.shape)
    _PRIVATE.dirty = True  # until merged: maps left composed by an interrupted call are rebuilt
    hand = _Handover(plan.box)
    far = _pool().submit(_second_core, far_args, priv, pobs, g, beams, plan.split, hand)
    try:
        fs, ks = _scratch(beams.masses.shape[1], beams.bin_width_m / g.resolution_m, g.width,
                          g.height)  # fmt: skip
        total = int(_k.apply_beams_kernel(*_beam_slice(args, 0, plan.split), fs, ks))
    except BaseException:
        # this part failed or was interrupted: wait for the second core (raising its own
        # error if it had one); the maps stay dirty, built anew
        _join(far)
        raise
    total_far = _join(far)
    assert hand.box is not None
    _tc.merge_composed(lo, obs, priv, *hand.box)
    _PRIVATE.dirty = False
    return total + total_far


FIRST_CLAIM_WAIT_S = 10.0
"""How long a core waits to claim before it stops waiting for the other: the second core for
the caller's first claim or its turn (it then claims nothing more), the caller for its turn
or the second core's fixed part (it then claims the rest). Counted from the first return of
a wait, so a claim loop's compile in its first call is not."""
CLAIM_MIN_BEAMS = 256
"""The smallest share of a batch a core claims at a time (:class:`_Claims`): a kernel call
costs a few microseconds, 256 beams about 60."""


class _Claims:
    """The unclaimed beams ``lo:hi`` of a balanced two-core batch, in the batch's ``sync``
    array (:func:`framework.kernels._two_core.claim`: lock-free, in numba): this thread
    claims from the front, the second core from the back, a quarter of what is left at a
    time (at least :data:`CLAIM_MIN_BEAMS`), until the two meet at ``lo == hi``: the split.
    The first claim is this thread's (the second core waits for it), so a batch of up to
    :data:`CLAIM_MIN_BEAMS` beams is one core's. ``started`` once the second core has
    checked in; ``closed`` when this thread found every beam claimed before it did, or gave
    up (the second core then claims nothing and touches nothing). ``split`` (a split fixed
    in advance, ``1 <= split <= n``) and ``turns`` (the cores claim in turn, this thread
    first) make the split the same on every run, for tests, unless a core waits longer than
    :data:`FIRST_CLAIM_WAIT_S` for the other (then the claims go on without them)."""

    def __init__(
        self, n: int, min_beams: int = CLAIM_MIN_BEAMS, *, split: int = -1, turns: bool = False
    ) -> None:
        self.sync = _tc.new_sync(n, min_beams, split, turns)

    @property
    def lo(self) -> int:
        return int(_tc.unpack_claims(int(self.sync[_tc.SYNC_CLAIMS]))[0])

    @property
    def hi(self) -> int:
        return int(_tc.unpack_claims(int(self.sync[_tc.SYNC_CLAIMS]))[1])

    @property
    def started(self) -> bool:
        return int(self.sync[_tc.SYNC_STATE]) == _tc.STATE_STARTED

    @property
    def closed(self) -> bool:
        return int(self.sync[_tc.SYNC_STATE]) == _tc.STATE_CLOSED

    def first_claimed(self) -> None:
        """The caller is past its first claim (or will make none): the second core may claim."""
        _tc.first_claimed(self.sync)

    def abandon(self) -> None:
        """Leave the unclaimed beams unclaimed (a part failed or was interrupted); a second
        core that has not checked in yet will not start."""
        _tc.abandon_claims(self.sync)

    def check_in(self) -> bool:
        """The second core's start: False if this thread has already closed the batch."""
        return bool(_tc.check_in(self.sync))


def _claim_part(
    loop: Callable, sync: np.ndarray, side: int, args: tuple, fs, ks, inc: np.ndarray
) -> int:
    """One call of core ``side``'s claim loop (``loop``: :data:`_k.grid_claim_loop` for this
    thread, :data:`_k.sums_claim_loop` for the second core; ``args`` the batch kernel's
    arguments onto what it writes; ``inc`` the private sums): its status. One call applies
    all the beams the core claims and goes on to the end of the batch; each of its waits
    (to claim, to meet, for the other half) returns to Python after :data:`FINISH_SPINS`
    reads, to check for Ctrl-C and the other core's task. So Ctrl-C takes effect once this
    core's claims are done (as on one core, where a batch is one kernel call)."""
    return int(loop(sync, side, FINISH_SPINS, *args, fs, ks, inc, BOX_EXACT_CELLS))


FINISH_SPINS = 200_000
"""Reads of a flag (or claims found waiting) per call of the claim loops and the reset (a
few hundred microseconds) before Python gets control back: to check for the other core's
task having failed, for Ctrl-C, and to sleep :data:`FINISH_SLEEP_S` between calls while a
wait drags on."""
FINISH_SLEEP_S = 50e-6
RESET_WAIT_S = 10.0
"""How long the second core waits, after its half of the merge, for the caller's half
before it resets its sums (the caller merges at once: only an interrupt that kept it from
marking the batch aborted makes this wait end; the sums are then refilled next time)."""


def _wait_loop(call: Callable[[], int], timeout_s: float = math.inf) -> bool:
    """Call an end-of-batch kernel until it is done (True) or the batch aborted (False).
    ``timeout_s``: give up (False) after that long, for a wait that has no reason to be
    long."""
    deadline = time.monotonic() + timeout_s
    while True:
        st = call()
        if st == _tc.FINISH_DONE:
            return True
        if st == _tc.FINISH_ABORTED:
            return False
        if time.monotonic() > deadline:
            return False
        time.sleep(FINISH_SLEEP_S)


def _merge_second_half(sync: np.ndarray, end: tuple) -> None:
    """The second core's half of the merge box (:func:`framework.kernels._two_core.
    merge_half`; ``end``: :func:`_end_args`), once both cores have met."""
    _tc.merge_half(sync, 1, *end)


def _second_core_balanced(
    args: tuple, sums: _PrivateSums, g: GridGeometry, beams: BeamBatch, claims: _Claims
) -> int:
    """The pool thread's side of a balanced batch (``args`` the grid's kernel arguments):
    claims from the back, summing their increments into the private grid, then (once both
    cores are done) its half of the merge, then (once the caller's half is merged) resets
    the box. Nothing at all if the batch was closed before it started; no merge if the
    caller failed or was interrupted before both had met. Returns its cell updates."""
    if not claims.check_in():
        return 0
    inc, sync = sums.inc, claims.sync
    try:
        if not sums.clean:
            inc.fill(-0.0)
        sums.clean = False  # until reset after a merged batch
        end = _end_args(args, inc, beams, g)
        fs, ks = _scratch(args[5].shape[1], args[10] / g.resolution_m, g.width, g.height)
        own = (inc, _NO_OBSERVED, *args[2:])
        deadline = math.inf  # set by the first wait to claim
        while True:
            st = _claim_part(_k.sums_claim_loop, sync, 1, own, fs, ks, inc)
            if st == _tc.FINISH_DONE:
                break  # both cores have met
            if st == _tc.FINISH_ABORTED:
                return int(sync[_tc.SYNC_COUNT])  # the caller failed or was interrupted
            if st == _tc.CLAIM_AGAIN:
                deadline = math.inf
                continue
            if sync[_tc.SYNC_PHASE + 1] == 0:
                deadline = min(deadline, time.monotonic() + FIRST_CLAIM_WAIT_S)
                if time.monotonic() > deadline:
                    # the caller has not claimed for that long (a second interrupt in its
                    # error handling?): claim nothing more; it claims the rest
                    _tc.give_up(sync)
            # waiting to meet is not bounded: the caller's last claim may take long; only a
            # second interrupt before it marks the batch aborted (microseconds) could leave
            # this waiting
            time.sleep(FINISH_SLEEP_S)
        _merge_second_half(sync, end)
    except BaseException:
        _tc.abort(sync)
        claims.abandon()
        raise
    # the caller may have returned by now: only the private grid and the sync array are left
    # to touch. Bounded: the caller merges its half at once, unless a second interrupt
    # kept it from marking the batch aborted (then the sums stay unclean, filled next time)
    inc_flat, width = end[10], end[12]
    sums.clean = _wait_loop(lambda: _tc.reset_sums(sync, inc_flat, width, FINISH_SPINS),
                            timeout_s=RESET_WAIT_S)  # fmt: skip
    return int(sync[_tc.SYNC_COUNT])


def _caller_part(
    sync: np.ndarray, args: tuple, fs: np.ndarray, ks: np.ndarray, inc: np.ndarray, far: Future
) -> int:
    """This thread's claim loop (:data:`_k.grid_claim_loop`) called until the batch is done
    (both halves merged: ``FINISH_DONE``) or closed (``FINISH_CLOSED``: the second core never
    started). Raises the second core's error if it failed."""
    deadline = math.inf  # set by the first wait to claim
    while True:
        st = _claim_part(_k.grid_claim_loop, sync, 0, args, fs, ks, inc)
        if st in (_tc.FINISH_DONE, _tc.FINISH_CLOSED):
            return st
        if st == _tc.FINISH_ABORTED:
            break
        if st == _tc.CLAIM_AGAIN:
            deadline = math.inf
        elif sync[_tc.SYNC_PHASE] == 0:
            deadline = min(deadline, time.monotonic() + FIRST_CLAIM_WAIT_S)
            if time.monotonic() > deadline:
                # waiting for a turn, or for the second core's fixed part (tests' policies):
                # it has not come for that long (the pool's thread held up?): claim the rest
                _tc.go_alone(sync)
        if far.done():  # the second core's task has ended: it failed, or it just finished
            if sync[_tc.SYNC_PHASE] == 0:
                _tc.go_alone(sync)  # its turn will not come: claim the rest alone
                continue
            if _claim_part(_k.grid_claim_loop, sync, 0, args, fs, ks, inc) == _tc.FINISH_DONE:
                return _tc.FINISH_DONE
            break
        if st == _tc.FINISH_WAITING:
            time.sleep(FINISH_SLEEP_S)  # a wait (for a turn, or in the end) that drags on
    _join(far)  # the second core failed: its error is raised here
    raise RuntimeError("the second core stopped without an error")  # pragma: no cover


def _apply_two_cores_balanced(
    args: tuple, beams: BeamBatch, g: GridGeometry, claims: _Claims | None = None
) -> int:
    """``merge="increments"`` with the split found while the batch runs (:class:`_Claims`):
    this thread applies beams from the front to the grid, in order, the second core sums
    the increments of beams from the back into its private grid, until they meet; then the
    sums are added over the box of the beams from the split on and clamped once, each core
    merging half its rows (the semantics of :func:`apply_beams`'s ``"increments"``; the
    split, and so the rounding and the clamps, depend on timing). A split fixed in advance
    from estimated costs left one core waiting for the other whenever the estimate, the
    second core's wake-up or the machine was off: on the room benchmark the second part
    took 2.3 to 3.6 ms against 2.2 to 2.7 ms for the first. Each core's part, claims and
    end (meeting, the merge, waiting for the other half), runs as one call with the GIL
    released (:data:`_k.grid_claim_loop`, :data:`_k.sums_claim_loop`): as Python (a
    barrier, then joining the task) the end took 120-200 us from the last beam to the
    return, most of it in hand-overs of the GIL, and the Python between claims 8-15 us a
    claim. ``claims`` (tests) fixes how the beams are claimed."""
    n = len(beams)
    sums = _increment_grids(args[0].shape)
    claims = _Claims(n) if claims is None else claims
    sync = claims.sync
    far: Future | None = None
    try:
        # inside the try: an interrupt right after the task is queued still releases it
        far = _pool().submit(_second_core_balanced, args, sums, g, beams, claims)
        fs, ks = _scratch(beams.masses.shape[1], beams.bin_width_m / g.resolution_m, g.width,
                          g.height)  # fmt: skip
        try:
            if _caller_part(sync, args, fs, ks, sums.inc, far) == _tc.FINISH_CLOSED:
                return int(sync[_tc.SYNC_CALLER_COUNT])  # the second core touches nothing
        finally:
            claims.first_claimed()  # also if this part failed
    except BaseException:
        # failed or interrupted: the second core stops claiming and, unless both had met,
        # merges nothing (past that, either half of the box may be merged and not the other);
        # its error, if it had one, is raised here, once its thread is done with the grid
        _tc.abort(sync)
        claims.abandon()
        if far is not None:
            _join(far)
        raise
    return int(sync[_tc.SYNC_CALLER_COUNT] + sync[_tc.SYNC_COUNT])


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


def warm_up(
    rasterizer: str = "center_point",
    rule: str = "bayes",
    threads: Threads = 1,
    merge: Merge = "composed",
) -> None:
    """Compile (or load from numba's cache) the kernels a run will use, on a 4 x 4 grid, so
    that their start-up cost is not counted as run time; with ``threads`` 2 or ``"auto"``
    (``bayes``) also the second core's (composed maps or summed increments, and the merge)."""
    grid = OccupancyGrid(GridGeometry(0.1, 4, 4))
    beam = BeamBatch(
        np.array([[0.05, 0.05]]), np.array([0.3]), np.array([0.1]), np.array([[0.5, 0.5]]),
        np.array([2], np.int32), 0.1,
    )  # fmt: skip
    apply_beams(grid, beam, rasterizer=rasterizer, rule=rule)
    if threads != 1 and rule == "bayes":
        two = BeamBatch(
            np.repeat(beam.origins_m, 2, axis=0), np.repeat(beam.angles_rad, 2),
            np.repeat(beam.window_start_m, 2), np.repeat(beam.masses, 2, axis=0),
            np.repeat(beam.n_bins, 2), 0.1,
        )  # fmt: skip
        apply_beams(grid, two, rasterizer=rasterizer, rule=rule, threads=2, merge=merge)
        if merge == "increments":  # a batch this small stays on one core: its end by hand
            inc = np.full(grid.log_odds.shape, -0.0, np.float32)
            args = _kernel_args(grid, two, *_codes(rasterizer, rule), 0.3)
            fs, ks = _scratch(2, 1.0, 4, 4)
            # a fixed split, the second core's claims first, so that each loop runs through
            # to its end without waiting: the caller meets an arrived second core, merges
            # its half, and sees the second half as merged
            sync = _tc.new_sync(2, 1, split=1)
            sync[_tc.SYNC_FIRST] = sync[_tc.SYNC_STATE] = 1
            _claim_part(_k.sums_claim_loop, sync, 1, (inc, _NO_OBSERVED, *args[2:]), fs, ks, inc)
            _tc.merge_half(sync, 1, *_end_args(args, inc, two, grid.geometry))
            _claim_part(_k.grid_claim_loop, sync, 0, args, fs, ks, inc)
            _tc.reset_sums(sync, inc.reshape(-1), 4, 1)
            _tc.check_in(sync)
            _tc.first_claimed(sync)
            _tc.go_alone(sync)
            _tc.give_up(sync)
            _tc.abandon_claims(sync)
            _tc.abort(sync)
        _box(two, grid.geometry, 1)  # the composed merge's box; "auto" plans with it
        if threads == "auto":
            plan_threads(grid.geometry, two, rule, threads, merge)
    rasterize_beam(grid.geometry, (0.05, 0.05), 0.3, 0.1, [0.5, 0.5], 0.1, rasterizer)
