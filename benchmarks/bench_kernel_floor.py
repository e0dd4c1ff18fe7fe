"""The one-core bars of issue 7 against this machine: the per-cell memory work alone.

Issue 7 asks one core for 500 M cell updates/s on the room map and 450 M/s on the large one
(``bayes`` + ``center_point``, 5 m beams). This measures how much of that time budget the
cell updates' memory work takes by itself, on ``bench_octomap``'s scans (40 scans of 360
beams, one call per scan, the grid reset before each repetition, as there):

- ``floor, marked``: every cell gridfuse updates, precomputed with its own walkers
  (:func:`framework.beam_update.free_cells`, :func:`~framework.beam_update.rasterize_beam`:
  each beam's free cells, then its window cells, as the batch kernel walks them) as int32
  flat indices, each ``L = clamp(L + v)`` and marked observed. That is the cells' memory
  work without the traversal, window or rule arithmetic, and less than the batch kernel's
  (its column loop loads and stores the cell of a one-cell column twice, branch-free; the
  floor reads the index stream instead, 4 bytes a cell);
- ``floor, unmarked``: the same without the ``observed`` mark;
- ``peer: textbook Bresenham`` (:func:`bench_bresenham.bresenham`) from each origin's cell to
  its window end's: no exact traversal, window, rule or mark, fewer cells (one a step);
- ``gridfuse``: :func:`~framework.beam_update.apply_beams`, one core.

All four run interleaved on one grid. Each row prints its rate and its time per beam next
to the time the bar allows a beam (gridfuse's cell updates a beam over the bar's rate: the
bars count gridfuse's 65 cells a beam, the peer does 47). The floor checks its cells before
timing: over all scans, its update count and observed cells equal ``apply_beams``'s, and
every ``CHECK_EVERY``-th beam applied alone marks exactly that beam's precomputed cells,
none of them twice (so those beams' updates are the same cells, once each).
"""

from __future__ import annotations

import os
import time

import bench_octomap as bo
import numpy as np
from bench_bresenham import bresenham
from numba import njit

from framework.beam_update import BeamBatch, apply_beams, free_cells, rasterize_beam
from framework.grid import GridGeometry, OccupancyGrid

REPETITIONS = 9
CHECK_EVERY = 7
"""Every how many beams the cell check applies a beam alone."""
FREE_VALUE = np.float32(-0.85)
"""The floor's increment, log-odds (about ``logit(0.3)``, gridfuse's free-cell value)."""
WORKLOADS = [
    ("room 250x200 @0.1 m, 5 m", GridGeometry(0.1, 250, 200), 500e6),
    ("large 2000x2000 @0.1 m, 5 m", GridGeometry(0.1, 2000, 2000), 450e6),
]
"""Name, grid and issue 7's one-core bar (cell updates/s)."""


@njit(cache=True, nogil=True, error_model="numpy")
def floor_marked(lo, obs, cells, value, lmin, lmax):
    """``lo[f] = clamp(lo[f] + value, lmin, lmax)`` (log-odds, float32) and ``obs[f] =
    True`` for every flat cell ``f`` of ``cells``, in order; returns the updates."""
    for i in range(cells.shape[0]):
        f = np.uint64(cells[i])
        lo[f] = min(max(lo[f] + value, lmin), lmax)
        obs[f] = True
    return cells.shape[0]


@njit(cache=True, nogil=True, error_model="numpy")
def floor_unmarked(lo, obs, cells, value, lmin, lmax):
    """:func:`floor_marked` without the ``observed`` mark (``obs`` unused)."""
    for i in range(cells.shape[0]):
        f = np.uint64(cells[i])
        lo[f] = min(max(lo[f] + value, lmin), lmax)
    return cells.shape[0]


def scan_cells(g: GridGeometry, batch: BeamBatch) -> tuple[np.ndarray, np.ndarray]:
    """``(cells, starts)``: the flat indices (int32) of every cell ``apply_beams`` updates
    for ``batch`` (``center_point``), in its order, beam ``b``'s at ``starts[b] :
    starts[b + 1]``."""
    parts = []
    for b in range(len(batch)):
        origin, angle, start = batch.origins_m[b], batch.angles_rad[b], batch.window_start_m[b]
        masses = batch.masses[b, : batch.n_bins[b]]
        parts.append(free_cells(g, origin, angle, start, "center_point", batch.bin_width_m))
        parts.append(rasterize_beam(g, origin, angle, start, masses, batch.bin_width_m,
                                    "center_point")[0])  # fmt: skip
    starts = np.concatenate([[0], np.cumsum([len(p) for p in parts])[1::2]])
    cells = np.concatenate(parts)
    return (cells[:, 1] * g.width + cells[:, 0]).astype(np.int32), starts


def check_cells(name: str, grid: OccupancyGrid, scans: list[BeamBatch],
                cells: list[tuple[np.ndarray, np.ndarray]]) -> None:  # fmt: skip
    """Raise unless every ``CHECK_EVERY``-th beam, applied alone to ``grid`` (reset after),
    marks exactly its precomputed cells, each once, and counts as many updates."""
    obs = grid.observed.reshape(-1)
    for batch, (flat, starts) in zip(scans, cells, strict=True):
        for b in range(0, len(batch), CHECK_EVERY):
            mine = flat[starts[b] : starts[b + 1]]
            n = apply_beams(grid, BeamBatch(*(a[b : b + 1] for a in (
                batch.origins_m, batch.angles_rad, batch.window_start_m, batch.masses,
                batch.n_bins)), batch.bin_width_m))  # fmt: skip
            marked = int(np.count_nonzero(obs))
            ok = n == mine.size == marked == np.unique(mine).size and obs[mine].all()
            grid.reset()
            if not ok:
                raise AssertionError(f"{name}: beam {b}'s precomputed cells are not "
                                     f"gridfuse's ({mine.size} cells, {n} updates, "
                                     f"{marked} marked)")  # fmt: skip


def bresenham_args(g: GridGeometry, batch: BeamBatch) -> tuple[np.ndarray, ...]:
    """``bench_bresenham.bresenham``'s beam arguments ``(x0, y0, x1, y1)``, int64 cell
    indices: each origin's cell to its window end's. Origins must lie in the grid; an end
    outside it is clipped per axis (which turns a beam slightly; none of these scans ends
    outside)."""
    reach = batch.window_start_m + batch.n_bins * batch.bin_width_m
    xy = batch.origins_m - np.array([g.origin_x_m, g.origin_y_m])
    end = xy + reach[:, None] * np.column_stack([np.cos(batch.angles_rad),
                                                 np.sin(batch.angles_rad)])  # fmt: skip
    start = np.floor(xy / g.resolution_m).astype(np.int64)
    stop = np.clip(np.floor(end / g.resolution_m).astype(np.int64), 0, [g.width - 1, g.height - 1])
    return start[:, 0], start[:, 1], stop[:, 0], stop[:, 1]


def _workload(name: str, g: GridGeometry, bar: float) -> list[dict]:
    scans = [s[0] for s in bo.make_scans(g, 5.0, 40)]
    per_beam = [scan_cells(g, b) for b in scans]
    cells = [flat for flat, _ in per_beam]
    lines = [bresenham_args(g, b) for b in scans]
    grid = OccupancyGrid(g)
    lmin, lmax = grid.clamp_log_odds
    lo, obs = grid.log_odds.reshape(-1), grid.observed.reshape(-1)
    n_real = sum(apply_beams(grid, b) for b in scans)
    seen = grid.observed.copy()
    grid.reset()
    n_floor = sum(floor_marked(lo, obs, c, FREE_VALUE, lmin, lmax) for c in cells)
    if n_floor != n_real or not np.array_equal(seen, grid.observed):
        raise AssertionError(f"{name}: the floor's cells are not gridfuse's "
                             f"({n_floor} updates against {n_real})")  # fmt: skip
    grid.reset()
    check_cells(name, grid, scans, per_beam)
    floor_unmarked(lo, obs, cells[0], FREE_VALUE, lmin, lmax)  # load or compile before timing
    bresenham(lo, *lines[0], g.width, FREE_VALUE, lmin, lmax)

    def real() -> int:
        return sum(apply_beams(grid, b) for b in scans)

    def marked() -> int:
        return sum(floor_marked(lo, obs, c, FREE_VALUE, lmin, lmax) for c in cells)

    def unmarked() -> int:
        return sum(floor_unmarked(lo, obs, c, FREE_VALUE, lmin, lmax) for c in cells)

    def peer() -> int:
        return sum(bresenham(lo, *a, g.width, FREE_VALUE, lmin, lmax) for a in lines)

    variants = {"floor, marked": marked, "floor, unmarked": unmarked,
                "peer: textbook Bresenham": peer, "gridfuse bayes/center_point": real}  # fmt: skip
    load = os.getloadavg()[0]
    times: dict[str, list[float]] = {v: [] for v in variants}
    counts: dict[str, int] = {}
    for _ in range(REPETITIONS):
        for v, fn in variants.items():
            grid.reset()
            t0 = time.perf_counter()
            counts[v] = fn()
            times[v].append(time.perf_counter() - t0)
    n_beams = sum(len(b) for b in scans)
    budget_ns = n_real / n_beams / bar * 1e9
    rows = []
    for v in variants:
        s = float(np.median(times[v]))
        ns = s / n_beams * 1e9
        print(f"{name}: {v}: {counts[v] / s / 1e6:.0f} M cell updates/s, {ns:.0f} ns a beam "
              f"(the bar of {bar / 1e6:.0f} M/s allows {budget_ns:.0f} ns a beam)")  # fmt: skip
        rows.append({
            "workload": name,
            "variant": v,
            "cell_updates_per_s": counts[v] / s,
            "ns_per_beam": ns,
            "bar_cell_updates_per_s": bar,
            "bar_ns_per_beam": budget_ns,
            "cell_updates": counts[v],
            "repetitions": REPETITIONS,
            "load_avg_1min": [load, os.getloadavg()[0]],
        })  # fmt: skip
    return rows


def run() -> list[dict]:
    """Every workload's four rows (see the module doc)."""
    return [row for name, g, bar in WORKLOADS for row in _workload(name, g, bar)]


if __name__ == "__main__":
    run()
