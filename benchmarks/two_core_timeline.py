"""Where a two-core batch spends its time: a diagnostic, not part of ``make bench``.

Run: ``.venv/bin/python benchmarks/two_core_timeline.py [repetitions]``. The workload is
bench_kernels' one-batch room batch (50 scans of 360 beams, 250 x 200 grid). Three runs
alternate, repetition by repetition, each on a newly allocated grid:

- one core;
- ``threads=2, merge="increments"``;
- the pair: two one-core runs at once on two threads, each on its own grid.

It prints their medians, the two-core ratio and the pair's (the machine's ceiling). Then,
from a second set of two-core runs with each core's claim loop wrapped (its claims and the
end of the batch, one call with the GIL released), it prints the median time from the call
to the start of each core's loop, to its end (the second core's once both cores have met;
the caller's once both halves are merged), to the end of the second core's half of the
merge, and to the caller's return. The README's two-core figures at quiet times come from
this script: this machine's two cores change speed within minutes, so run it a few times.
"""

from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import framework.beam_update as bu  # noqa: E402
from benchmarks.bench_kernels import GEOMETRY, make_scans, one_batch  # noqa: E402
from framework.grid import OccupancyGrid  # noqa: E402

KW = {"rasterizer": "center_point", "rule": "bayes"}


def ratios(batch: bu.BeamBatch, reps: int) -> dict[str, float]:
    """Median seconds of one core, two cores (increments) and the pair, interleaved."""
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="timeline-pair")

    def one(grid: OccupancyGrid) -> None:
        bu.apply_beams(grid, batch, **KW)

    pool.submit(one, OccupancyGrid(GEOMETRY)).result()
    times: dict[str, list[float]] = {"one": [], "two": [], "pair": []}
    for _ in range(reps):
        t0 = time.perf_counter()
        one(OccupancyGrid(GEOMETRY))
        times["one"].append(time.perf_counter() - t0)
        grid = OccupancyGrid(GEOMETRY)
        t0 = time.perf_counter()
        bu.apply_beams(grid, batch, threads=2, merge="increments", **KW)
        times["two"].append(time.perf_counter() - t0)
        g1, g2 = OccupancyGrid(GEOMETRY), OccupancyGrid(GEOMETRY)
        t0 = time.perf_counter()
        other = pool.submit(one, g2)
        one(g1)
        other.result()
        times["pair"].append(time.perf_counter() - t0)
    pool.shutdown()
    return {k: float(np.median(v)) for k, v in times.items()}


class _Timed:
    """A module proxy whose named kernels record (thread, start, end) of every call."""

    def __init__(self, module, names: tuple[str, ...], log: list) -> None:
        self._module = module
        for name in names:
            setattr(self, name, self._wrap(name, getattr(module, name), log))

    def __getattr__(self, name: str):
        return getattr(self._module, name)

    @staticmethod
    def _wrap(name, fn, log):
        def timed(*args):
            t0 = time.perf_counter()
            out = fn(*args)
            main = threading.current_thread() is threading.main_thread()
            log.append((name, main, t0, time.perf_counter()))
            return out

        return timed


def timeline(batch: bu.BeamBatch, reps: int) -> dict[str, float]:
    """Median milliseconds from the call to the start and end of each core's claim loop, the
    end of the second core's half of the merge and the return."""
    log: list = []
    k, tc = bu._k, bu._tc
    rows = []
    try:
        bu._k = _Timed(k, ("grid_claim_loop", "sums_claim_loop"), log)
        bu._tc = _Timed(tc, ("merge_half",), log)
        for _ in range(reps):
            log.clear()
            grid = OccupancyGrid(GEOMETRY)
            t0 = time.perf_counter()
            bu.apply_beams(grid, batch, threads=2, merge="increments", **KW)
            t1 = time.perf_counter()
            mine = [e for e in log if e[0] == "grid_claim_loop" and e[1]]
            theirs = [e for e in log if e[0] == "sums_claim_loop" and not e[1]]
            merged = [e for e in log if e[0] == "merge_half" and not e[1]]
            if not theirs or not merged:
                continue  # the batch closed before the second core started
            rows.append([
                min(e[2] for e in mine) - t0, min(e[2] for e in theirs) - t0,
                max(e[3] for e in theirs) - t0, merged[0][3] - t0, max(e[3] for e in mine) - t0,
                t1 - t0,
            ])  # fmt: skip
    finally:
        bu._k, bu._tc = k, tc
    names = ("caller's loop starts", "second core's loop starts", "second core's loop ends",
             "second core's half merged", "caller's loop ends", "return")  # fmt: skip
    med = np.median(np.array(rows), axis=0) * 1e3
    return dict(zip(names, (float(v) for v in med), strict=True))


def main() -> None:
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 41
    batch = one_batch(make_scans())
    bu.warm_up("center_point", "bayes", threads=2, merge="increments")
    m = ratios(batch, reps)
    print(f"one core {m['one'] * 1e3:.3f} ms, two cores (increments) {m['two'] * 1e3:.3f} ms, "
          f"pair {m['pair'] * 1e3:.3f} ms: ratio {m['one'] / m['two']:.2f}, ceiling "
          f"{2 * m['one'] / m['pair']:.2f}, of ceiling {m['pair'] / 2 / m['two']:.2f}")  # fmt: skip
    for name, ms in timeline(batch, reps).items():
        print(f"  {name:<28} {ms:.3f} ms after the call")


if __name__ == "__main__":
    main()
