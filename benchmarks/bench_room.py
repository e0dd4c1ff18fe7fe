"""Benchmark of the room experiment end to end (issue 5): ``pipelines/room.yaml`` and, if it
exists, ``pipelines/room_opinion_pool.yaml``, each run without recording (``--no-record``)
and with recording to an .rrd file (the pipeline's own ``recording`` section).

Figure: the real-time factor, simulated seconds per wall second (``sim_s_per_s``). The wall
time is the runner's loop plus, with recording, closing the file (its last flush); numba's
compile or cache load is measured apart (``startup_s``: the kernels' warm-up, once per
process, before anything is timed), and so is building the pipeline (``assemble_s``: the
IR emulator's pty, the world raster, ...). Bars: 50 without recording, 10 with it.

Each variant runs ``REPETITIONS`` times (default 3; the median is kept): one run is 1-2 s of
wall time.

Run alone: ``.venv/bin/python benchmarks/bench_room.py``.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):
    sys.path.insert(0, str(ROOT))
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))

from framework.assembly import assemble  # noqa: E402
from framework.beam_update import warm_up  # noqa: E402
from framework.config.pipeline import load_pipeline  # noqa: E402
from framework.plugin_manager import load_plugins  # noqa: E402
from framework.recording import Recorder  # noqa: E402
from framework.runner import Runner  # noqa: E402

PIPELINES = ROOT / "pipelines"
ROOM_PIPELINES = ("room.yaml", "room_opinion_pool.yaml")
REPETITIONS = int(os.environ.get("GRIDFUSE_BENCH_ROOM_REPETITIONS", "3"))
BARS = {"no recording": 50.0, "recording (.rrd)": 10.0}


def _run_once(path: Path, plugins, rrd: Path | None) -> dict:
    """One run of the pipeline at ``path``; ``rrd``: record to that file, else nothing."""
    cfg = load_pipeline(path, plugins.registry)
    t0 = time.perf_counter()
    asm = assemble(cfg, plugins.registry, path)
    assemble_s = time.perf_counter() - t0
    rec = Recorder(f"gridfuse-bench-{cfg.name}", path=rrd)
    runner = Runner(asm, rec, progress=None)
    t0 = time.perf_counter()
    try:
        summary = runner.run()
    finally:
        rec.close()
    wall_s = time.perf_counter() - t0 - runner.startup_s
    if rec.write_error is not None:
        raise RuntimeError(rec.write_error)
    return {
        "wall_s": wall_s,
        "sim_s": summary.sim_s,
        "startup_s": runner.startup_s,
        "assemble_s": assemble_s,
        "steps": summary.steps,
        "beams": summary.beams,
        "rrd_mb": rrd.stat().st_size / 1e6 if rrd is not None else 0.0,
    }


def run() -> list[dict]:
    """Time each pipeline both ways; returns the result rows of ``results.json``."""
    plugins = load_plugins(strict=True)
    t0 = time.perf_counter()
    warm_up("center_point", "bayes")  # numba compile or cache load: not run time
    startup_s = time.perf_counter() - t0
    rows = []
    with tempfile.TemporaryDirectory(prefix="gridfuse-bench-") as tmp:
        for name in ROOM_PIPELINES:
            path = PIPELINES / name
            if not path.exists():
                continue
            for variant, bar in BARS.items():
                rrd = Path(tmp) / f"{path.stem}.rrd" if variant != "no recording" else None
                runs = sorted(
                    (_run_once(path, plugins, rrd) for _ in range(REPETITIONS)),
                    key=lambda r: r["wall_s"],
                )
                best = runs[len(runs) // 2]
                rtf = best["sim_s"] / best["wall_s"]
                row = {
                    "workload": f"room/{path.stem}",
                    "variant": variant,
                    "sim_s_per_s": rtf,
                    "ratio": rtf / bar,
                    "bar_sim_s_per_s": bar,
                    "meets_bar": rtf >= bar,
                    "repetitions": REPETITIONS,
                    "kernel_startup_s": startup_s,
                    **best,
                }
                rows.append(row)
                print(
                    f"room/{path.stem:<20} {variant:<18} real-time factor {rtf:6.1f} "
                    f"(bar {bar:.0f}: {'met' if rtf >= bar else 'NOT met'}); "
                    f"{best['sim_s']:.0f} s simulated in {best['wall_s']:.2f} s wall "
                    f"(+ {best['assemble_s']:.2f} s assembly, {startup_s:.2f} s kernel start-up)"
                )
    return rows


if __name__ == "__main__":
    run()
