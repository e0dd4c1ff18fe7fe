"""The room experiment's map bars over several seeds (issue 5): accuracy of decided observed
cells, cross-entropy, and the wall recall (truth-occupied observed cells decided occupied).

Each seed draws other sensor noise and another wheel scale error (the odometry's drift), so
the spread shows how much of a single run's figure is the draw. Run:
``.venv/bin/python scripts/room_seeds.py [PIPELINE] [N_SEEDS] [--true-pose]`` (default
``room``, 10). ``--true-pose`` registers every view at the simulated true pose instead of
dead reckoning (the pipeline's ``odometry`` sensor replaced by ``true_pose`` and the
wheel-scale calibration dropped, as ``room_true_pose.yaml`` does): what the inverse model
gives without the drift.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from framework.assembly import assemble  # noqa: E402
from framework.config.pipeline import load_pipeline  # noqa: E402
from framework.map_quality import assembly_map_quality, wall_cells_reached  # noqa: E402
from framework.plugin_manager import load_plugins  # noqa: E402
from framework.recording import Recorder  # noqa: E402
from framework.runner import Runner  # noqa: E402
from framework.sim.ground_truth import ground_truth_raster  # noqa: E402


def at_true_pose(data: dict) -> None:
    """Replace the pipeline's odometry sensors by ``true_pose`` ones of the same name (and
    drop the wheel-scale calibration: the true pose has no scale error to estimate)."""
    for i, sensor in enumerate(data["sensors"]):
        if sensor["kind"] == "odometry":
            data["sensors"][i] = {"name": sensor["name"], "kind": "true_pose", "period_s": 0.02}
    data["fusion"].pop("wheel_scale", None)


def one_seed(
    source: Path, seed: int, plugins, true_pose: bool = False
) -> tuple[float, float, float, str]:
    """``(accuracy, cross-entropy, wall recall, calibration note)`` of the pipeline at
    ``source`` with ``seed``."""
    data = yaml.safe_load(source.read_text())
    data["run"]["seed"] = seed
    if true_pose:
        at_true_pose(data)
    data["world"] = str(source.parent / data["world"])
    with tempfile.TemporaryDirectory(prefix="gridfuse-seeds-") as tmp:
        path = Path(tmp) / source.name
        path.write_text(yaml.safe_dump(data))
        asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
        Runner(asm, Recorder("seeds", path=None), None).run()
    quality = assembly_map_quality(asm)
    assert quality is not None, "the pipeline has no simulated world"
    grid = asm.fusion.global_map
    labels = asm.decision.decide(grid)
    walls = wall_cells_reached(labels, ground_truth_raster(asm.world, asm.geometry), grid.observed)
    fraction = walls.fraction or 0.0
    return quality.accuracy_observed, quality.cross_entropy_observed, fraction, _calibration(asm)


def _calibration(asm) -> str:
    """``wheel scale error drawn +x %, estimated +y %`` with ``fusion.wheel_scale``, else ''
    (the drawn error is the simulated wheel encoder's ``scale``, the truth of the run)."""
    estimate = getattr(asm.fusion, "estimate", None)
    drawn = [s.scale - 1.0 for s in asm.sensors if hasattr(s, "scale")]
    if estimate is None or not drawn:
        return ""
    return f"  wheel scale error drawn {drawn[0]:+.2%}, estimated {estimate:+.2%}"


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "--true-pose"]
    true_pose = len(args) < len(sys.argv) - 1
    name = args[0] if args else "room"
    n = int(args[1]) if len(args) > 1 else 10
    source = ROOT / "pipelines" / f"{name}.yaml"
    plugins = load_plugins()
    rows = []
    where = " at the true pose" if true_pose else ""
    print(f"{name}{where}: seed, accuracy (observed), cross-entropy (observed), wall recall")
    for seed in range(n):
        acc, ce, walls, note = one_seed(source, seed, plugins, true_pose)
        rows.append((acc, ce, walls))
        print(
            f"  {seed:3d}  {acc:.4f}  {ce:.4f}  {100 * walls:5.1f} %{note}",
            flush=True,
        )
    acc, _, walls = (np.array(c) for c in zip(*rows, strict=True))
    print(
        f"accuracy {acc.min():.3f}-{acc.max():.3f} (median {np.median(acc):.3f}, bar 0.95); "
        f"wall recall {100 * walls.min():.0f}-{100 * walls.max():.0f} % "
        f"({int((walls >= 0.8).sum())} of {n} seeds at 80 % or more; "
        f"{int(((acc >= 0.95) & (walls >= 0.8)).sum())} of {n} meet both bars)"
    )


if __name__ == "__main__":
    main()
