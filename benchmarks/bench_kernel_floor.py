"""The one-core bars of issue 7 against this machine: the per-cell memory work alone.

Issue 7 asks one core for 500 M cell updates/s on the room map and 450 M/s on the large one
(``bayes`` + ``center_point``, 5 m beams). This measures how much of that time budget the
cell updates' memory work takes by itself, on ``bench_octomap``'s scans (40 scans of 360
beams, one call per scan, the grid reset before each repetition, as there):

- ``floor, marked``: every cell gridfuse updates, precomputed with its own walkers
  (:func:`framework.beam_update.free_cells`, :func:`~framework.beam_update.rasterize_beam`),
  so the same cells in the same order, each ``L = clamp(L + v)`` and marked observed: the
  loads and stores of the batch kernel with no traversal, window or rule arithmetic;
- ``floor, unmarked``: the same without the ``observed`` mark;
- ``peer: textbook Bresenham`` (:func:`bench_bresenham.bresenham`) from each origin's cell to
  its window end's: no exact traversal, window, rule or mark, fewer cells (one a step);
- ``gridfuse``: :func:`~framework.beam_update.apply_beams`, one core.

All four run interleaved on one grid. Each row prints its rate and its time per beam next
to the time the bar allows a beam (gridfuse's cell updates a beam over the bar's rate). The
floor checks itself: its update count and observed cells equal gridfuse's.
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
FREE_VALUE = np.float32(-0.85)
WORKLOADS = [
    ("room 250x200 @0.1 m, 5 m", GridGeometry(0.1, 250, 200), 500e6),
    ("large 2000x2000 @0.1 m, 5 m", GridGeometry(0.1, 2000, 2000), 450e6),
]
"""Name, grid and issue 7's one-core bar (cell updates/s)."""


@njit(cache=True, nogil=True, error_model="numpy")
def floor_marked(lo, obs, cells, value, lmin, lmax):
    """``lo[f] = clamp(lo[f] + value)`` and ``obs[f] = True`` for every flat cell ``f`` of
    ``cells``, in order; returns the updates."""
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


def scan_cells(g: GridGeometry, batch: BeamBatch) -> np.ndarray:
    """Flat indices of every cell ``apply_beams`` updates for ``batch``, in its order."""
    parts = []
    for b in range(len(batch)):
        origin, angle, start = batch.origins_m[b], batch.angles_rad[b], batch.window_start_m[b]
        masses = batch.masses[b, : batch.n_bins[b]]
        parts.append(free_cells(g, origin, angle, start, "center_point", batch.bin_width_m))
        parts.append(rasterize_beam(g, origin, angle, start, masses, batch.bin_width_m,
                                    "center_point")[0])  # fmt: skip
    cells = np.concatenate(parts)
    return (cells[:, 1] * g.width + cells[:, 0]).astype(np.int64)


def bresenham_args(g: GridGeometry, batch: BeamBatch) -> tuple:
    """``bench_bresenham.bresenham``'s beam arguments: origin cell to window-end cell."""
    reach = batch.window_start_m + batch.n_bins * batch.bin_width_m
    xy = batch.origins_m - np.array([g.origin_x_m, g.origin_y_m])
    end = xy + reach[:, None] * np.column_stack([np.cos(batch.angles_rad),
                                                 np.sin(batch.angles_rad)])  # fmt: skip
    start = np.floor(xy / g.resolution_m).astype(np.int64)
    stop = np.clip(np.floor(end / g.resolution_m).astype(np.int64), 0, [g.width - 1, g.height - 1])
    return start[:, 0], start[:, 1], stop[:, 0], stop[:, 1]


def _workload(name: str, g: GridGeometry, bar: float) -> list[dict]:
    scans = [s[0] for s in bo.make_scans(g, 5.0, 40)]
    cells = [scan_cells(g, b) for b in scans]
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
    return [row for name, g, bar in WORKLOADS for row in _workload(name, g, bar)]


if __name__ == "__main__":
    run()
