"""Autonomous exploration of the room (issue 9) over several seeds: for each, the finish
reason and time, the path length, collisions, the share of the room's free cells observed
and the thresholded map's accuracy (the room experiment's bar: 0.95).

Run: ``.venv/bin/python scripts/explore_seeds.py [N_SEEDS] [OVERRIDES_JSON] [--true-pose]
[--first SEED]`` (default 5 seeds from 0 of ``pipelines/room_explore.yaml``;
OVERRIDES_JSON is merged into the pipeline, e.g.
``'{"vehicle": {"route": {"view_distance_m": null}}}'``; ``--true-pose`` registers the
views at the simulated true pose, as ``scripts/room_seeds.py`` does). Each seed draws
other sensor noise and another wheel scale error, so other routes.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from room_seeds import at_true_pose  # noqa: E402

from framework.assembly import assemble  # noqa: E402
from framework.config.pipeline import load_pipeline  # noqa: E402
from framework.map_quality import assembly_map_quality  # noqa: E402
from framework.plugin_manager import load_plugins  # noqa: E402
from framework.recording import Recorder  # noqa: E402
from framework.runner import Runner  # noqa: E402
from framework.sim.ground_truth import ground_truth_raster  # noqa: E402


def merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` merged in, mappings recursively (a null sets null)."""
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def room_free_cells(runner: Runner) -> np.ndarray:
    """Bool ``(height, width)``: the cells inside the route's ``bounds_m`` that the world's
    ground truth holds free (the room's free cells)."""
    asm = runner.asm
    geo = asm.geometry
    truth = ground_truth_raster(asm.world, geo)
    xs = geo.origin_x_m + (np.arange(geo.width) + 0.5) * geo.resolution_m
    ys = geo.origin_y_m + (np.arange(geo.height) + 0.5) * geo.resolution_m
    x0, y0, x1, y1 = asm.config.vehicle.route.bounds_m
    inside = ((ys > y0) & (ys < y1))[:, None] & ((xs > x0) & (xs < x1))[None, :]
    free: np.ndarray = inside & ~truth
    return free


def explore(doc: dict[str, Any], plugins) -> dict[str, Any]:
    """Run the pipeline ``doc`` (its ``world`` an absolute path); the figures as a dict."""
    with tempfile.TemporaryDirectory(prefix="gridfuse-explore-") as tmp:
        path = Path(tmp) / "room_explore.yaml"
        path.write_text(yaml.safe_dump(doc))
        asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
        runner = Runner(asm, Recorder("explore", path=None), None)
        runner.run()
    vehicle, route = asm.vehicle, asm.vehicle.route
    free = room_free_cells(runner)
    seen = free & asm.fusion.global_map.observed
    quality = assembly_map_quality(asm)
    assert quality is not None, "the pipeline has no simulated world"
    collisions = [e for e in runner.events if "collision" in e]
    return {
        "reason": route.finish_reason or "not finished",
        "end_s": route.finished_ns * 1e-9 if route.finished_ns is not None else float("nan"),
        "path_m": route.path_length_m,
        "collisions": len(collisions) + int(vehicle.stopped_by_collision),
        "coverage": float(seen.sum() / free.sum()),
        "accuracy": quality.accuracy_observed,
        "false_occupied": quality.false_occupied_rate,
        "false_empty": quality.false_empty_rate,
    }


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--true-pose"]
    true_pose = len(args) < len(sys.argv) - 1
    first = 0
    if "--first" in args:
        i = args.index("--first")
        first = int(args[i + 1])
        del args[i : i + 2]
    n = int(args[0]) if args else 5
    extra = json.loads(args[1]) if len(args) > 1 else {}
    source = ROOT / "pipelines" / "room_explore.yaml"
    base = yaml.safe_load(source.read_text())
    base["world"] = str(source.parent / base["world"])
    doc = merge(base, extra)
    if true_pose:
        at_true_pose(doc)
    plugins = load_plugins()
    print("seed  finish (t s)  path m  collisions  coverage  accuracy  false occ/empty")
    rows = []
    for seed in range(first, first + n):
        r = explore(merge(doc, {"run": {"seed": seed}}), plugins)
        rows.append(r)
        print(
            f"{seed:4d}  {r['reason']} ({r['end_s']:.1f})  {r['path_m']:.1f}  "
            f"{r['collisions']}  {100 * r['coverage']:.1f} %  {r['accuracy']:.3f}  "
            f"{r['false_occupied']:.3f}/{r['false_empty']:.3f}",
            flush=True,
        )
    ok = [r["collisions"] == 0 and r["coverage"] >= 0.9 and r["accuracy"] >= 0.95 for r in rows]
    print(f"{sum(ok)} of {n} seeds: no collision, >= 90 % coverage and accuracy >= 0.95")


if __name__ == "__main__":
    main()
