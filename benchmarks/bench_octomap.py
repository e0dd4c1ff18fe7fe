"""gridfuse's ray updates side by side with OctoMap (issue 7), one core, in one process.

Workloads: room-sized maps (250 x 200 cells of 0.1 m, 500 x 400 of 0.05 m) and a large one
(2000 x 2000 of 0.1 m, scans spread all over it); 360-beam scans of 5 m and 10 m range from
seeded poses. A beam's reading is its range less 1-30 cm, or, where the map's border comes
first (a 10 m beam in a 25 x 20 m room), the distance to the border less 0.3 m: the border
stands for the room's walls, so every ray ends inside the map and both libraries see the
same rays. gridfuse: ``bayes`` + ``center_point``, the thesis's 9-bin pdf (q = the grid
step), one ``apply_beams`` call per scan (what a pipeline does); cell updates are what it
reports (free plus window cells).

OctoMap (``octomap-python``, the C++ library's binding, extra ``bench``; skipped with a
message when absent): ``insertPointCloud`` of the scan's end points at z = 0 from the
scan's origin, resolution equal to the grid step, a fresh tree per repetition. Its voxel
updates are counted as the cells each ray traverses (origin key to end key, both
included: ``|dkx| + |dky| + 1`` with its own keys ``floor(x / res)``, z constant), summed
over rays. That is generous to OctoMap: ``insertPointCloud`` merges the keys of one scan
before updating, so it writes fewer voxels than it traverses.

Repetitions of the two are interleaved so both see the same machine load; medians are
reported, with the load average (``os.getloadavg``) when the workload ran. The ratio is
gridfuse's median cell updates/s over OctoMap's. Start-up (import and numba cache load,
and a compile from an empty cache) is measured in subprocesses.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from framework.beam_update import BeamBatch, apply_beams, warm_up
from framework.grid import GridGeometry, OccupancyGrid

ROOT = Path(__file__).resolve().parents[1]
MODEL = np.array([0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01])
BEAMS_PER_SCAN = 360
SEED = 7
REPETITIONS = 7
WORKLOADS = [  # (name, geometry, range_m, scans)
    ("room 250x200 @0.1 m, 5 m", GridGeometry(0.1, 250, 200), 5.0, 40),
    ("room 250x200 @0.1 m, 10 m", GridGeometry(0.1, 250, 200), 10.0, 40),
    ("room 500x400 @0.05 m, 5 m", GridGeometry(0.05, 500, 400), 5.0, 20),
    ("large 2000x2000 @0.1 m, 5 m", GridGeometry(0.1, 2000, 2000), 5.0, 40),
    ("large 2000x2000 @0.1 m, 10 m", GridGeometry(0.1, 2000, 2000), 10.0, 20),
]

try:
    import octomap  # type: ignore[import-not-found]
except ImportError:  # optional: pip install -e '.[bench]'
    octomap = None


def _border_distance(xy: np.ndarray, angles: np.ndarray, extent: tuple[float, float]):
    """Distance from ``xy`` (inside the box ``[0, w] x [0, h]``) to its border along each
    heading."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (np.array(extent) - xy) / d, np.where(d < 0, -xy / d, np.inf))
    return t.min(axis=1)


def make_scans(geometry: GridGeometry, range_m: float, n_scans: int, seed: int = SEED):
    """``(BeamBatch, end points (n, 3), origin (3,))`` per scan, built outside the timing."""
    rng = np.random.default_rng(seed)
    extent = geometry.extent_m
    margin = min(range_m + 0.5, 0.25 * min(extent))
    n_bins, q = MODEL.shape[0], geometry.resolution_m
    scans = []
    for _ in range(n_scans):
        xy = rng.uniform([margin, margin], [extent[0] - margin, extent[1] - margin])
        angles = rng.uniform(-np.pi, np.pi) + np.linspace(0, 2 * np.pi, BEAMS_PER_SCAN, False)
        readings = np.minimum(
            range_m - rng.uniform(0.01, 0.3, BEAMS_PER_SCAN),
            _border_distance(np.tile(xy, (BEAMS_PER_SCAN, 1)), angles, extent) - 0.3,
        )
        origin = np.array([geometry.origin_x_m + xy[0], geometry.origin_y_m + xy[1]])
        batch = BeamBatch(
            np.tile(origin, (BEAMS_PER_SCAN, 1)),
            angles,
            np.maximum(readings - 0.5 * n_bins * q, 0.0),
            np.tile(MODEL, (BEAMS_PER_SCAN, 1)),
            np.full(BEAMS_PER_SCAN, n_bins, np.int32),
            q,
        )
        ends = origin + readings[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
        cloud = np.column_stack([ends, np.zeros(BEAMS_PER_SCAN)])
        scans.append((batch, cloud, np.array([origin[0], origin[1], 0.0])))
    return scans


def octomap_voxels(scans, resolution: float) -> int:
    """Cells traversed by every ray of every scan, counted with OctoMap's own keys."""
    total = 0
    for _, cloud, origin in scans:
        k0 = np.floor(origin[:2] / resolution)
        k1 = np.floor(cloud[:, :2] / resolution)
        total += int(np.abs(k1 - k0).sum()) + cloud.shape[0]
    return total


def _time_gridfuse(grid: OccupancyGrid, scans) -> tuple[float, int]:
    grid.reset()
    t0 = time.perf_counter()
    n = 0
    for batch, _, _ in scans:
        n += apply_beams(grid, batch, rasterizer="center_point", rule="bayes")
    return time.perf_counter() - t0, n


def _time_octomap(scans, resolution: float) -> float:
    tree = octomap.OcTree(resolution)
    t0 = time.perf_counter()
    for _, cloud, origin in scans:
        tree.insertPointCloud(cloud, origin)
    return time.perf_counter() - t0


def startup() -> dict:
    """Seconds to import the kernels and load them from numba's cache (the project's
    ``.numba_cache``), and to compile them from an empty cache, in fresh interpreters."""
    code = (
        "import time, json; t0 = time.perf_counter()\n"
        "import framework.beam_update as b; t1 = time.perf_counter()\n"
        "[b.warm_up(r, u) for r in b.RASTERIZERS for u in b.UPDATE_RULES]\n"
        "print(json.dumps([t1 - t0, time.perf_counter() - t1]))\n"
    )
    out = {}
    cached = os.environ.get("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    with tempfile.TemporaryDirectory() as empty:
        for label, cache in (("compile", empty), ("cached", cached), ("cached_again", cached)):
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            res = subprocess.run(
                [sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True
            )
            imp, kern = json.loads(res.stdout.strip().splitlines()[-1])
            out[label] = {"import_s": imp, "kernels_s": kern}
    return out


def run() -> list[dict]:
    warm_up("center_point", "bayes")
    rows = []
    if octomap is None:
        print("bench_octomap: octomap-python not installed (pip install -e '.[bench]'): "
              "OctoMap columns skipped")  # fmt: skip
    for name, geometry, range_m, n_scans in WORKLOADS:
        scans = make_scans(geometry, range_m, n_scans)
        grid = OccupancyGrid(geometry)
        load = os.getloadavg()[0]
        g_times, o_times, updates = [], [], 0
        for _ in range(REPETITIONS):
            seconds, updates = _time_gridfuse(grid, scans)
            g_times.append(seconds)
            if octomap is not None:
                o_times.append(_time_octomap(scans, geometry.resolution_m))
        n_beams = n_scans * BEAMS_PER_SCAN
        g_s = float(np.median(g_times))
        row = {
            "workload": name,
            "variant": "gridfuse bayes/center_point",
            "beams_per_s": n_beams / g_s,
            "cell_updates_per_s": updates / g_s,
            "cell_updates": updates,
            "seconds_median": g_s,
            "repetitions": REPETITIONS,
            "load_avg_1min": [load, os.getloadavg()[0]],
        }
        if octomap is not None:
            o_s = float(np.median(o_times))
            voxels = octomap_voxels(scans, geometry.resolution_m)
            row["ratio"] = (updates / g_s) / (voxels / o_s)
            rows.append(row)
            rows.append(
                {
                    "workload": name,
                    "variant": "octomap insertPointCloud",
                    "beams_per_s": n_beams / o_s,
                    "voxel_updates_per_s": voxels / o_s,
                    "voxel_updates": voxels,
                    "seconds_median": o_s,
                    "repetitions": REPETITIONS,
                    "load_avg_1min": row["load_avg_1min"],
                }
            )
        else:
            row["octomap"] = "skipped: octomap-python not installed"
            rows.append(row)
    times = startup()
    print("kernel start-up, fresh interpreter, all 4 variants: " + "; ".join(
        f"{label}: import {d['import_s']:.2f} s + kernels {d['kernels_s']:.2f} s"
        for label, d in times.items()))  # fmt: skip
    rows.append(
        {
            "workload": "kernel start-up (fresh interpreter, all 4 variants)",
            "variant": "import + numba cache load / compile",
            "repetitions": 1,
            **{f"{k}_{part}": v for k, d in times.items() for part, v in d.items()},
        }
    )
    return rows


if __name__ == "__main__":
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    for r in run():
        print(r)
