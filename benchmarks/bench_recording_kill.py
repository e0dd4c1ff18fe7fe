"""SIGKILL at 20 random moments of a recording run: every file loads, and the most lost is
at most one checkpoint interval (issue 8, item 5; framework/recording_checkpoints.py).

Each repetition starts ``gridfuse run`` on the room pipeline (an hour of simulated time,
IR backend ``sim``) with ``recording.checkpoint_every_s`` = 1 s, waits a seeded random
moment (1-5 s after the first part was sealed) and kills it with SIGKILL. Then every
``.rrd`` part is checked with ``rerun rrd verify`` and read back with ``RrdReader``; the
loss is the wall time between the kill and the moment the last readable part was sealed
(its modification time): what the partial part held. Printed per kill, with the maximum
against the interval.

Run alone: ``.venv/bin/python benchmarks/bench_recording_kill.py`` (about 2 minutes).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):
    sys.path.insert(0, str(ROOT))

from framework.recording_checkpoints import parts_dir  # noqa: E402
from framework.recording_readback import footer_error, timeline_values  # noqa: E402
from tests.long_room import long_room  # noqa: E402

KILLS = int(os.environ.get("GRIDFUSE_BENCH_KILLS", "20"))
INTERVAL_S = 1.0
SEED = 8


def _one_kill(tmp: Path, pipeline: Path, wait_s: float, k: int) -> dict:
    rrd = tmp / f"kill{k}.rrd"
    folder = parts_dir(rrd)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    cmd = [sys.executable, "-m", "framework.cli", "run", str(pipeline), "--rrd", str(rrd)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120.0
    while not list(folder.glob("*.rrd")):
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("the run ended or wrote no part")
        time.sleep(0.05)
    time.sleep(wait_s)
    proc.send_signal(signal.SIGKILL)
    killed_at = time.time()
    proc.wait(timeout=30)
    parts = sorted(folder.glob("*.rrd"))
    rerun = str(Path(sys.executable).with_name("rerun"))
    loaded = 0
    for part in parts:
        ok = subprocess.run([rerun, "rrd", "verify", str(part)], capture_output=True).returncode
        if ok == 0 and footer_error(part) is None and timeline_values(part, "world/vehicle"):
            loaded += 1
    last_sealed = max(p.stat().st_mtime for p in parts)
    return {
        "parts": len(parts),
        "loaded": loaded,
        "lost_s": killed_at - last_sealed,
        "wait_s": wait_s,
    }


def run() -> list[dict]:
    rng = random.Random(SEED)
    rows = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        pipeline = long_room(tmp, INTERVAL_S)
        results = [_one_kill(tmp, pipeline, rng.uniform(1.0, 5.0), k) for k in range(KILLS)]
    all_loaded = all(r["loaded"] == r["parts"] for r in results)
    worst = max(r["lost_s"] for r in results)
    for k, r in enumerate(results):
        print(
            f"recording/SIGKILL {k:2d}: killed {r['wait_s']:.2f} s after the first part; "
            f"{r['loaded']}/{r['parts']} parts load; lost {r['lost_s']:.2f} s of wall time"
        )
    print(
        f"recording/SIGKILL: {KILLS} kills, every part loads: {all_loaded}; most lost "
        f"{worst:.2f} s against a checkpoint interval of {INTERVAL_S:.1f} s"
    )
    rows.append(
        {
            "workload": "recording/SIGKILL at random moments",
            "variant": f"checkpoint {INTERVAL_S:g} s",
            "repetitions": KILLS,
            "every_part_loads": all_loaded,
            "most_lost_s": worst,
            "checkpoint_interval_s": INTERVAL_S,
            "ratio": worst / INTERVAL_S,
        }
    )
    return rows


if __name__ == "__main__":
    run()
