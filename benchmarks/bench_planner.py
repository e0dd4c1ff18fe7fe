"""Planning time (issue 9 item 1: bar 50 ms on the room map), one thread.

Workloads:

* ``room``: the room world (``pipelines/worlds/room.yaml``: walls 0.1 m thick, a 1 m door
  in the west wall, a table, two boxes, a cylinder) rasterized at 0.1 m into its 250 x 200
  map; P(occ) seeded noise (occupied 0.7-0.99, empty 0.01-0.3), everything observed.
  From outside the door (7.0, 10.0) to the east side of the room (14.9, 9.0).
* ``large``: 2000 x 2000 cells of 0.1 m (200 x 200 m), 600 seeded boxes and 300 seeded
  walls, the same noise; corner to corner, (1, 1) to (199, 199) m.

Variants, each the median of ``REPETITIONS`` after one warm-up (compilation): ``astar``
(the search alone), ``plan_path`` (cost map given; search, shortcut, corners), ``cost_map``
(building it from labels and probabilities: the inflation), and the peers ``dijkstra``
(the same kernel without heuristic) and, on the room only, the tests' pure-Python Dijkstra
(``tests/framework/planning/reference.py``; fewer repetitions). ``ratio`` is the peer's
time over ``astar``'s. Rows carry the 1-minute load average before and after.

Run alone: ``.venv/bin/python benchmarks/bench_planner.py``.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))

import numpy as np  # noqa: E402

from framework.decisions import EMPTY, OCCUPIED  # noqa: E402
from framework.grid import GridGeometry  # noqa: E402
from framework.planning import build_cost_map, plan_path, search_cells  # noqa: E402
from framework.sim.ground_truth import ground_truth_raster  # noqa: E402
from framework.sim.world import load_world  # noqa: E402
from tests.framework.planning.reference import dijkstra_cost  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REPETITIONS = 15
LARGE_REPETITIONS = 5
BAR_S = 0.050
SEED = 1994


def _noisy(rng: np.random.Generator, occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    labels = np.where(occupied, OCCUPIED, EMPTY).astype(np.uint8)
    prob = np.where(
        occupied, rng.uniform(0.7, 0.99, occupied.shape), rng.uniform(0.01, 0.3, occupied.shape)
    )
    return labels, prob


def room_map() -> tuple[GridGeometry, np.ndarray, np.ndarray]:
    geo = GridGeometry(0.1, 250, 200)
    occupied = ground_truth_raster(load_world(ROOT / "pipelines/worlds/room.yaml"), geo)
    return (geo, *_noisy(np.random.default_rng(SEED), occupied))


def large_map() -> tuple[GridGeometry, np.ndarray, np.ndarray]:
    geo = GridGeometry(0.1, 2000, 2000)
    rng = np.random.default_rng(SEED)
    occ = np.zeros(geo.shape, dtype=np.bool_)
    for _ in range(600):
        x, y = rng.integers(20, 1960, size=2)
        occ[y : y + rng.integers(5, 40), x : x + rng.integers(5, 40)] = True
    for _ in range(300):
        x, y = rng.integers(20, 1900, size=2)
        if rng.random() < 0.5:
            occ[y : y + 2, x : x + rng.integers(50, 100)] = True
        else:
            occ[y : y + rng.integers(50, 100), x : x + 2] = True
    occ[:15, :15] = occ[-15:, -15:] = False
    return (geo, *_noisy(rng, occ))


def _median(fn, reps: int) -> float:
    fn()  # warm-up: compiles or loads the kernels
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _row(workload, variant, reps, median_s, peer_s=None, **extra) -> dict:
    row = {
        "workload": f"planner/{workload}",
        "variant": variant,
        "repetitions": reps,
        "plans_per_s": 1.0 / median_s,
        "median_ms": 1e3 * median_s,
    }
    if peer_s is not None:
        row["ratio"] = peer_s / median_s
    row.update(extra)
    return row


def _bench(name, geo, labels, prob, start, goal, reps, python_peer) -> list[dict]:
    load0 = os.getloadavg()[0]
    cm = build_cost_map(labels, prob, geo)
    s, t = (tuple(int(v) for v in geo.world_to_cell(np.array(p))[0]) for p in (start, goal))
    t_cm = _median(lambda: build_cost_map(labels, prob, geo), reps)
    t_astar = _median(lambda: search_cells(cm, s, t), reps)
    t_plan = _median(lambda: plan_path(cm, start, goal), reps)
    t_dij = _median(lambda: search_cells(cm, s, t, heuristic=False), reps)
    found, result = search_cells(cm, s, t), plan_path(cm, start, goal)
    load1 = os.getloadavg()[0]
    info = {
        "load_before": load0,
        "load_after": load1,
        "cells": geo.width * geo.height,
        "expanded": found.expanded,
        "cost_m": found.cost_m,
        "sharp_corners": len(result.smoothed.sharp_corners_m),
        "waypoints": len(result.waypoints_m),
    }
    rows = [
        _row(name, "astar", reps, t_astar, t_dij, bar_ms=1e3 * BAR_S, **info),
        _row(name, "plan_path (astar+smoothing)", reps, t_plan, **info),
        _row(name, "cost_map (inflation)", reps, t_cm, **info),
        _row(name, "dijkstra (numba, peer)", reps, t_dij, **info),
    ]
    if python_peer:
        t_py = _median(lambda: dijkstra_cost(cm.penalty, s, t), 2)
        rows[0]["ratio_python"] = t_py / t_astar
        rows.append(_row(name, "dijkstra (pure Python, peer)", 2, t_py, **info))
    bar = "met" if t_plan < BAR_S else "NOT met"
    print(
        f"planner/{name} {geo.width}x{geo.height}: astar {1e3 * t_astar:.2f} ms "
        f"({found.expanded} cells expanded, cost {found.cost_m:.2f} m), plan_path "
        f"{1e3 * t_plan:.2f} ms ({len(result.waypoints_m)} waypoints, "
        f"{len(result.smoothed.sharp_corners_m)} sharp corners), cost map "
        f"{1e3 * t_cm:.2f} ms, dijkstra {1e3 * t_dij:.2f} ms (x{t_dij / t_astar:.1f})"
        + (f", python dijkstra {1e3 * t_py:.0f} ms (x{t_py / t_astar:.0f})" if python_peer else "")
        + (f"; bar {1e3 * BAR_S:.0f} ms {bar}" if name == "room" else "")
        + f"; load {load0:.2f} -> {load1:.2f}"
    )
    return rows


def run() -> list[dict]:
    rows = _bench("room", *room_map(), (7.0, 10.0), (14.9, 9.0), REPETITIONS, True)
    rows += _bench("large", *large_map(), (1.0, 1.0), (199.0, 199.0), LARGE_REPETITIONS, False)
    return rows


if __name__ == "__main__":
    for r in run():
        print(r)
