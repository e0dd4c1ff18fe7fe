"""Benchmark of the vision plugin (issue 6): frames per second of render + detect +
triangulate at 640 x 480 on one core, and of each stage alone; bar: the detector alone at
least 30 frames/s.

Workload: the default rig in the room world (pipelines/worlds/room.yaml), 24 poses around
the room's centre. Peer in the same run: ``argmax detector``, the simplest stripe
detector (per column, the brightest row of the image, no ambient removal, no blob
rejection, no subpixel fit); ``ratio`` on the detector row is its rate over the peer's.

Run alone: ``.venv/bin/python benchmarks/bench_vision.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from framework.geometry import Pose2D  # noqa: E402
from framework.sim.world import load_world  # noqa: E402
from plugins.vision.detector import StripeDetector  # noqa: E402
from plugins.vision.render import StructuredLightRenderer  # noqa: E402
from plugins.vision.rig import RigConfig  # noqa: E402
from plugins.vision.triangulation import Triangulator  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
N_POSES, REPEATS = 24, 5


def _rate(fn, items) -> float:  # type: ignore[no-untyped-def]
    best = np.inf
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for it in items:
            fn(it)
        best = min(best, time.perf_counter() - t0)
    return len(items) / best


def run() -> list[dict]:
    world = load_world(ROOT / "pipelines" / "worlds" / "room.yaml")
    cam, proj = RigConfig().build()
    ren = StructuredLightRenderer(world, cam, proj)
    det, tri = StripeDetector(), Triangulator(cam, proj)
    rng = np.random.default_rng(0)
    poses = [Pose2D(12.5, 10.0, a) for a in np.linspace(0, 2 * np.pi, N_POSES, endpoint=False)]
    ren.render(poses[0], rng)  # numba compile / cache load
    images = [ren.render(p, rng) for p in poses]
    pixels = [det.detect(img).pixels for img in images]
    full = _rate(lambda p: tri.triangulate(det.detect(ren.render(p, rng)).pixels), poses)
    detect = _rate(det.detect, images)
    peer = _rate(lambda img: np.argmax(img, axis=0), images)
    base = {"workload": "vision 640x480", "repetitions": REPEATS, "frames": N_POSES}
    return [
        {**base, "variant": "render+detect+triangulate", "frames_per_s": full},
        {**base, "variant": "render", "frames_per_s": _rate(lambda p: ren.render(p, rng), poses)},
        {
            **base,
            "variant": "detector (bar >= 30)",
            "frames_per_s": detect,
            "ratio": detect / peer,
        },  # fmt: skip
        {
            **base,
            "variant": "triangulate",
            "frames_per_s": _rate(tri.triangulate, pixels),
            "points_per_frame": float(np.mean([len(p) for p in pixels])),
        },  # fmt: skip
        {**base, "variant": "argmax detector (peer)", "frames_per_s": peer},
    ]


if __name__ == "__main__":
    import os

    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    from run import format_table  # type: ignore[import-not-found]

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    print(format_table(run()))
