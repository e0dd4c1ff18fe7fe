"""Peer of ``bench_kernels``: a textbook integer Bresenham in numba on the same beams.

Issue 7 quotes 500-770 M cell updates/s for integer-error DDA and Bresenham kernels in
numba "on this kind of machine". This measures the simplest such kernel here, in the same
process and on ``bench_kernels``'s workload (50 poses x 360 beams, 250 x 200 grid at 0.1 m):
each beam walks from its origin's cell to the cell of its window's end, one cell a step
(no exact traversal, no pdf window, no rule), adding a constant to each float32 cell with
the grid's clamps. Its rate is the ceiling of that kind of kernel on this machine; the
``ratio`` is gridfuse's ``bayes`` + ``center_point`` (one batch, same run) over it. The
counts differ: gridfuse updates 65.2 cells a beam here (its exact traversal has both cells
of a diagonal step, and the pdf window's cells are added), Bresenham 47.7, so in time per
beam gridfuse is slower than the rate ratio says.
"""

from __future__ import annotations

import os
import time

import bench_kernels as bk
import numpy as np
from numba import njit

from framework.beam_update import apply_beams
from framework.grid import OccupancyGrid

REPETITIONS = 15


@njit(cache=True, nogil=True, error_model="numpy")
def bresenham(lo, x0s, y0s, x1s, y1s, width, value, lmin, lmax):
    """Every beam's cells from ``(x0, y0)`` to ``(x1, y1)`` (exclusive), one a step, each
    ``clamp(L + value)``; returns the cell updates."""
    total = 0
    for b in range(x0s.shape[0]):
        x0, y0, x1, y1 = x0s[b], y0s[b], x1s[b], y1s[b]
        dx, dy = abs(x1 - x0), -abs(y1 - y0)
        sx = 1 if x0 < x1 else -1
        sy = width if y0 < y1 else -width
        err = dx + dy
        f = y0 * width + x0
        n = max(dx, -dy)
        for _ in range(n):
            lo[f] = min(max(lo[f] + value, lmin), lmax)
            e2 = 2 * err
            if e2 >= dy:
                err += dy
                f += sx
            if e2 <= dx:
                err += dx
                f += sy
        total += n
    return total


def run() -> list[dict]:
    batch = bk.one_batch(bk.make_scans())
    res = bk.GEOMETRY.resolution_m
    reach = batch.window_start_m + batch.n_bins * batch.bin_width_m  # the window's end, m
    start = np.floor(batch.origins_m / res).astype(np.int64)
    end_xy = batch.origins_m + reach[:, None] * np.column_stack(
        [np.cos(batch.angles_rad), np.sin(batch.angles_rad)]
    )
    end = np.floor(end_xy / res).astype(np.int64)
    grid = OccupancyGrid(bk.GEOMETRY)
    lo = grid.log_odds.reshape(-1)
    lmin, lmax = grid.clamp_log_odds
    args = (lo, start[:, 0], start[:, 1], end[:, 0], end[:, 1], bk.GEOMETRY.width,
            np.float32(-0.85), lmin, lmax)  # fmt: skip
    bresenham(*args)  # compile or load the cache
    apply_beams(grid, batch)
    load = os.getloadavg()[0]
    peer, ours, n_peer, n_ours = [], [], 0, 0
    for _ in range(REPETITIONS):  # interleaved: both see the same machine
        grid.reset()
        t0 = time.perf_counter()
        n_peer = bresenham(*args)
        peer.append(time.perf_counter() - t0)
        grid.reset()
        t0 = time.perf_counter()
        n_ours = apply_beams(grid, batch)
        ours.append(time.perf_counter() - t0)
    rate_peer = n_peer / float(np.median(peer))
    rate_ours = n_ours / float(np.median(ours))
    name = f"{bk.N_POSES} scans x {bk.BEAMS_PER_SCAN} beams, 5 m, 250x200 grid, one batch"
    print(
        f"textbook Bresenham (numba, one cell a step, clamped add): {rate_peer / 1e6:.0f} M cell "
        f"updates/s; gridfuse bayes/center_point {rate_ours / 1e6:.0f} M/s in the same run "
        f"(ratio {rate_ours / rate_peer:.2f}; load {load:.2f})"
    )
    return [
        {
            "workload": name,
            "variant": "peer: textbook Bresenham",
            "cell_updates_per_s": rate_peer,
            "gridfuse_cell_updates_per_s": rate_ours,
            "ratio": rate_ours / rate_peer,
            "cell_updates": int(n_peer),
            "repetitions": REPETITIONS,
            "load_avg_1min": [load, os.getloadavg()[0]],
        }
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
