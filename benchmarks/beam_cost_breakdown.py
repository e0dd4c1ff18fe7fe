"""Where one core's time per beam goes: a diagnostic, not part of ``make bench``.

Run: ``.venv/bin/python benchmarks/beam_cost_breakdown.py [range_m ...]`` (default 1 and 5).
The workload is bench_kernels' one-batch room batch (50 scans of 360 beams, 250 x 200 grid,
``bayes`` + ``center_point``) at each beam range. Kernels that stop a beam after a stage,
built from the batch kernel's own pieces (:mod:`framework.kernels._beam_update` and
``_traverse``), run interleaved with the real kernel on fresh grids; the medians give the
cost of each stage per beam, as the difference to the stage before:

- ``frame``: the beam's direction (``cos``/``sin``) and window in cells;
- ``clip``: :func:`ray_start` (the grid box, the first cell);
- ``columns``: the column walk over the free cells (:func:`free_columns`, from the origin);
- ``free tail``: the rest of the free cells (:func:`free_cells_all` instead of the columns);
- ``window``: the centre-point cells (:func:`center_point_cells_inside`);
- ``rule``: ``bayes`` on them (:func:`_bayes_center_memo`).

Each of these kernels is one specialisation of its own, so their sum need not equal the real
kernel's time (printed last); the differences are what the stages cost, to a few ns.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import benchmarks.bench_kernels as bk  # noqa: E402
import framework.beam_update as bu  # noqa: E402
from framework.grid import OccupancyGrid  # noqa: E402
from framework.kernels import _beam_update as k  # noqa: E402
from framework.kernels import _traverse as tr  # noqa: E402

STAGES = ("frame", "clip", "columns", "free tail", "window", "rule")
REPETITIONS = 21


@njit(nogil=True, _nrt=False, error_model="numpy")
def truncated(log_odds, observed, origins, angles, window_start, masses, n_bins, ox, oy, res,
              bin_width, free_value, pmin, pmax, lmin, lmax, rasterizer, rule, fs, ks,
              stage):  # fmt: skip
    """The batch kernel for ``bayes`` + ``center_point`` on beams whose bin centres lie in
    the grid, each beam stopped after stage ``stage`` (an index into :data:`STAGES`).
    Returns the cell updates done (and a dummy of the frame and clip stages' results, so
    that they are not optimised away)."""
    height, width = observed.shape
    obs = observed.reshape(width * height)
    lo = log_odds.reshape(log_odds.size)
    win, _, _, memo = k._split_scratch(fs, ks, masses.shape[1])
    memo[4][0] = -1
    bits = tr.fixed_point_bits(width, height)
    target = (lo, obs, tr.MODE_ADD, np.float32(free_value), np.float32(lmin), np.float32(lmax),
              ks[:0], ks[:0], width, height)  # fmt: skip
    total = 0
    keep = 0.0
    qc = bin_width / res
    for b in range(angles.shape[0]):
        n = n_bins[b]
        cx, cy = (origins[b, 0] - ox) / res, (origins[b, 1] - oy) / res
        dx, dy, uw, u_free, t_hi = k._beam_window(qc, angles[b], window_start[b] / res, n,
                                                  rasterizer)  # fmt: skip
        if stage == 0:
            keep += dx + dy + u_free
            continue
        t1, ray, state = tr.ray_start(cx, cy, dx, dy, 0.0, t_hi, width, height)
        if stage == 1:
            keep += t1 + state[0] + state[3]
            continue
        if stage == 2:
            nf, state = tr.free_columns(target, ray, state, 0, bits,
                                        min(u_free, t1 - tr.COLUMN_MARGIN))  # fmt: skip
            total += nf
            continue
        nf, _, state = tr.free_cells_all(target, ray, state, t1, bits, u_free)
        total += nf
        if stage == 3:
            continue
        kc = k.center_point_cells_inside(n, qc, uw, ray, win, width)
        total += kc
        if stage == 4:
            continue
        k._bayes_center_memo(lo, obs, width, win, kc, masses, b, n, pmin, pmax, lmin, lmax, memo,
                             tr.MODE_ADD)  # fmt: skip
    return total + int(keep * 0.0)


def breakdown(range_m: float) -> tuple[list[float], float, float]:
    """Median ns per beam after each stage, the real kernel's, and its cell updates a beam."""
    bk.RANGE_M = range_m
    batch = bk.one_batch(bk.make_scans())
    g = bk.GEOMETRY
    r, u = bu._codes("center_point", "bayes")
    fs, ks = bu._scratch(batch.masses.shape[1], batch.bin_width_m / g.resolution_m, g.width,
                         g.height)  # fmt: skip

    def timed(fn, *extra) -> tuple[float, int]:
        args = bu._kernel_args(OccupancyGrid(g), batch, r, u, 0.3)
        t0 = time.perf_counter()
        n = fn(*args, fs, ks, *extra)
        return time.perf_counter() - t0, int(n)

    for s in range(len(STAGES)):
        timed(truncated, s)
    timed(k.apply_beams_kernel)
    times: list[list[float]] = [[] for _ in range(len(STAGES) + 1)]
    cells = 0
    for _ in range(REPETITIONS):
        for s in range(len(STAGES)):
            times[s].append(timed(truncated, s)[0])
        t, cells = timed(k.apply_beams_kernel)
        times[-1].append(t)
    per_beam = [float(np.median(t)) / len(batch) * 1e9 for t in times]
    return per_beam[:-1], per_beam[-1], cells / len(batch)


def main() -> None:
    ranges = [float(a) for a in sys.argv[1:]] or [1.0, 5.0]
    for range_m in ranges:
        stages, real, cells = breakdown(range_m)
        steps = [stages[0]] + [b - a for a, b in zip(stages, stages[1:], strict=False)]
        parts = ", ".join(f"{name} {ns:.0f}" for name, ns in zip(STAGES, steps, strict=True))
        print(f"{range_m:g} m beams ({cells:.1f} cell updates a beam): {parts} ns; the stages "
              f"{stages[-1]:.0f} ns, the real kernel {real:.0f} ns a beam "
              f"({cells / real * 1e3:.0f} M cell updates/s)")  # fmt: skip


if __name__ == "__main__":
    main()
