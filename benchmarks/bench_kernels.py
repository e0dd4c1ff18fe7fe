"""Benchmark of the ray update kernels (``framework.beam_update.apply_beams``), one and two cores.

Workload: the Appendix C global map (250 x 200 cells of 0.1 m), 50 seeded poses inside it
(kept 5.5 m from the border so every beam stays in the grid), one 360-beam scan of 5 m
range per pose (readings 1-30 cm short of 5 m), the 9-bin Gaussian-ish pdf of the thesis's
simulation (3.4.5) with q = 0.1 m, centred on the reading. Each rasterizer x rule variant is
warmed up (compiled), then all 50 scans are applied, ``REPETITIONS`` times on a reset grid;
the median counts (the best is recorded too). Two workloads: one ``apply_beams`` call per
scan (what a pipeline does, Python overhead included), and the 50 scans as one batch (the
kernel alone). Cell updates are those ``apply_beams`` reports (free plus window cells).
Each row carries the 1-minute load average before and after it (the machine is shared), and
``exhaustive`` rows their ratio to ``center_point`` with the same rule. Every repetition runs
on newly allocated grids (the earlier ones kept): where a grid lies in memory changed a
kernel's time by up to 20 % from one allocation to the next, so one grid reused for every
repetition could make a whole row, or one side of a two-core ratio, slow or fast by luck.

Two cores (``threads=2``, ``bayes`` only), both merges: ``composed`` (the second core
composes the later part of the batch into per-cell clamp maps, merged after; grids equal to
one core's up to float32 rounding, checked) and ``increments`` (it sums its part's
increments into a private grid, added and clamped once, the two cores claiming beams from
either end of the batch until they meet; counts and ``observed`` checked
equal, the largest log-odds difference to one core printed: the clamps bind on this
workload). The one-core and two-core runs alternate repetition by repetition, so
both see the same machine load; the row's ``ratio`` is the median one-core time over the
median two-core time, with both medians, the CPU time of the process per run (both threads)
and the load. On a machine whose other processes keep both cores busy the second thread gets
no core of its own, and the ratio says so. Each row also carries the machine's own ceiling,
timed in the same repetitions: two copies of the one-core run at once on two threads, each
on its own grid (nothing shared, nothing merged), their throughput over one copy's.
"""

from __future__ import annotations

import os
import time

import numpy as np

from framework.beam_update import RASTERIZERS, UPDATE_RULES, BeamBatch, apply_beams
from framework.grid import GridGeometry, OccupancyGrid

GEOMETRY = GridGeometry(0.1, 250, 200)
N_POSES = 50
BEAMS_PER_SCAN = 360
RANGE_M = 5.0
BIN_M = 0.1
MODEL = np.array([0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01])
REPETITIONS = 31
SEED = 1994


def make_scans(seed: int = SEED) -> list[BeamBatch]:
    """One :class:`BeamBatch` per pose; built once, outside the timed region."""
    rng = np.random.default_rng(seed)
    w, h = GEOMETRY.extent_m
    margin = RANGE_M + 0.5
    n_bins = MODEL.shape[0]
    scans = []
    for _ in range(N_POSES):
        xy = rng.uniform([margin, margin], [w - margin, h - margin])
        heading = rng.uniform(-np.pi, np.pi)
        angles = heading + np.linspace(0.0, 2 * np.pi, BEAMS_PER_SCAN, endpoint=False)
        readings = RANGE_M - rng.uniform(0.01, 0.3, BEAMS_PER_SCAN)
        scans.append(
            BeamBatch(
                origins_m=np.tile(xy, (BEAMS_PER_SCAN, 1)),
                angles_rad=angles,
                window_start_m=readings - 0.5 * n_bins * BIN_M,
                masses=np.tile(MODEL, (BEAMS_PER_SCAN, 1)),
                n_bins=np.full(BEAMS_PER_SCAN, n_bins, np.int32),
                bin_width_m=BIN_M,
            )
        )
    return scans


def one_batch(scans: list[BeamBatch]) -> BeamBatch:
    return BeamBatch(
        np.concatenate([s.origins_m for s in scans]),
        np.concatenate([s.angles_rad for s in scans]),
        np.concatenate([s.window_start_m for s in scans]),
        np.concatenate([s.masses for s in scans]),
        np.concatenate([s.n_bins for s in scans]),
        scans[0].bin_width_m,
    )


def _time(batches: list[BeamBatch], rasterizer: str, rule: str) -> tuple[float, float, float, int]:
    """``(median wall s, best wall s, median CPU s of this thread, cell updates)``: the CPU
    time leaves out the time the thread waited for a core on a shared machine."""
    apply_beams(OccupancyGrid(GEOMETRY), batches[0], rasterizer=rasterizer, rule=rule)  # compile
    times, cpu, updates = [], [], 0
    kept = []  # every repetition's grid stays allocated: the next one gets other pages
    for _ in range(REPETITIONS):
        grid = OccupancyGrid(GEOMETRY)
        kept.append(grid)
        t0, c0 = time.perf_counter(), time.thread_time()
        updates = 0
        for batch in batches:
            updates += apply_beams(grid, batch, rasterizer=rasterizer, rule=rule)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return float(np.median(times)), float(np.min(times)), float(np.median(cpu)), updates


def _time_two_cores(
    batches: list[BeamBatch], rasterizer: str, rule: str, merge: str = "composed"
) -> tuple[float, float, float, float, int, float, float]:
    """``(median wall s one core, median wall s two cores, median process CPU s of each,
    cell updates, largest |log-odds difference|, the machine's ceiling)``, repetitions of
    the runs interleaved; counts and ``observed`` are checked equal, and (``composed``) the
    log-odds too. The ceiling, timed in the same repetitions: two copies of the one-core
    run at once on two threads, each on its own grid (nothing shared, nothing merged), as
    a throughput ratio to one copy alone. This machine's two cores have periods of seconds
    in which that ratio falls from about 1.85 to 1.2-1.4, so a two-core ratio only means
    something beside the ceiling measured with it."""
    from concurrent.futures import ThreadPoolExecutor

    grids = {t: OccupancyGrid(GEOMETRY) for t in (1, 2)}
    kw = {"rasterizer": rasterizer, "rule": rule, "merge": merge}
    for t, grid in grids.items():  # compile or load cache, start the second thread
        for batch in batches:
            apply_beams(grid, batch, threads=t, **kw)
    one_kw = {"rasterizer": rasterizer, "rule": rule}
    pair_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bench-pair")

    def one_core(grid: OccupancyGrid) -> None:
        for b in batches:
            apply_beams(grid, b, **one_kw)

    pair_pool.submit(one_core, OccupancyGrid(GEOMETRY)).result()  # its thread started
    wall: dict[int, list[float]] = {1: [], 2: []}
    cpu: dict[int, list[float]] = {1: [], 2: []}
    pair: list[float] = []
    updates = {1: 0, 2: 0}
    kept = []  # every repetition's grids stay allocated: the next ones get other pages
    for _ in range(REPETITIONS):
        for t in (1, 2):
            grid = grids[t] = OccupancyGrid(GEOMETRY)
            kept.append(grid)
            t0, c0 = time.perf_counter(), time.process_time()
            updates[t] = sum(apply_beams(grid, b, threads=t, **kw) for b in batches)
            wall[t].append(time.perf_counter() - t0)
            cpu[t].append(time.process_time() - c0)
        copies = (OccupancyGrid(GEOMETRY), OccupancyGrid(GEOMETRY))
        kept.append(copies)
        t0 = time.perf_counter()
        far = pair_pool.submit(one_core, copies[0])
        one_core(copies[1])
        far.result()
        pair.append(time.perf_counter() - t0)
    pair_pool.shutdown()
    diff = float(np.abs(grids[1].log_odds - grids[2].log_odds).max())
    same = np.array_equal(grids[1].observed, grids[2].observed)
    if updates[1] != updates[2] or not same or (merge == "composed" and diff > 1e-4):
        raise AssertionError(f"two cores differ from one core ({rule}/{rasterizer}, {merge})")
    med = {t: float(np.median(wall[t])) for t in wall}
    cpu1, cpu2 = float(np.median(cpu[1])), float(np.median(cpu[2]))
    ceiling = 2.0 * med[1] / float(np.median(pair))
    return med[1], med[2], cpu1, cpu2, updates[1], diff, ceiling


TWO_CORE_VARIANTS = [
    ("bayes", "center_point", "composed"),
    ("bayes", "exhaustive", "composed"),
    ("bayes", "center_point", "increments"),
]


def two_core_rows(workloads: dict[str, list[BeamBatch]], n_beams: int) -> list[dict]:
    """Two cores against one core, same run (issue 7: at least 1.8 on the room map), each
    with the machine's ceiling measured in the same repetitions."""
    rows = []
    for name, batches in workloads.items():
        variants = TWO_CORE_VARIANTS if len(batches) == 1 else TWO_CORE_VARIANTS[:1]
        for rule, rasterizer, merge in variants:
            load = os.getloadavg()[0]
            one, two, cpu1, cpu2, updates, diff, ceiling = _time_two_cores(
                batches, rasterizer, rule, merge
            )
            label = "two cores" if merge == "composed" else "two cores, increments"
            rows.append(
                {
                    "workload": name,
                    "variant": f"{rule}/{rasterizer} {label}",
                    "merge": merge,
                    "max_log_odds_difference_to_one_core": diff,
                    "beams_per_s": n_beams / two,
                    "cell_updates_per_s": updates / two,
                    "one_core_cell_updates_per_s": updates / one,
                    "ratio": one / two,  # the two-core speed-up
                    # two independent one-core runs at once, in the same repetitions
                    "machine_ceiling_ratio": ceiling,
                    # = the two-core run's throughput over the two independent runs'
                    "fraction_of_ceiling": (one / two) / ceiling,
                    "seconds_median_one_core": one,
                    "seconds_median_two_cores": two,
                    "process_cpu_seconds_one_core": cpu1,
                    "process_cpu_seconds_two_cores": cpu2,
                    "cell_updates": updates,
                    "repetitions": REPETITIONS,
                    "load_avg_1min": [load, os.getloadavg()[0]],
                }
            )
    return rows


def run() -> list[dict]:
    """Time every rasterizer x rule on both workloads; the rows of ``results.json``."""
    scans = make_scans()
    n_beams = sum(len(s) for s in scans)
    workloads = {
        f"{N_POSES} scans x {BEAMS_PER_SCAN} beams, 5 m, 250x200 grid, one call per scan": scans,
        f"{N_POSES} scans x {BEAMS_PER_SCAN} beams, 5 m, 250x200 grid, one batch": [
            one_batch(scans)
        ],
    }
    rows = []
    for name, batches in workloads.items():
        for rule in UPDATE_RULES:
            for rasterizer in RASTERIZERS:
                load = os.getloadavg()[0]
                seconds, best, cpu, updates = _time(batches, rasterizer, rule)
                rows.append(
                    {
                        "workload": name,
                        "variant": f"{rule}/{rasterizer}",
                        "beams_per_s": n_beams / seconds,
                        "cell_updates_per_s": updates / seconds,
                        # the machine is shared: the fastest repetition shows the kernel
                        "cell_updates_per_s_best": updates / best,
                        # per second of this thread's CPU time: robust to other load
                        "cpu_cell_updates_per_s": updates / cpu,
                        "cell_updates": updates,
                        "seconds_median": seconds,
                        "repetitions": REPETITIONS,
                        "load_avg_1min": [load, os.getloadavg()[0]],
                    }
                )
    # exhaustive against center_point, same rule and workload (issue 7)
    rate = {(r["workload"], r["variant"]): r["cell_updates_per_s"] for r in rows}
    for r in rows:
        rule, rasterizer = r["variant"].split("/")
        if rasterizer == "exhaustive":
            r["ratio"] = r["cell_updates_per_s"] / rate[(r["workload"], f"{rule}/center_point")]
    return rows + two_core_rows(workloads, n_beams)


if __name__ == "__main__":
    for row in run():
        print(row)
