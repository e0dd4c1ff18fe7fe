"""The whole pipeline under a dense sensor (issue 7, item 4): ``pipelines/scanner.yaml``.

The car-like vehicle drives the room loop with odometry and a simulated 360-beam scanning
rangefinder at 10 Hz (36,000 beams a simulated second), without recording and with it (to an
.rrd file; the pipeline's ``recording`` section logs the maps every 50 steps of 20 ms, every
10 scans). Printed: the real-time factor (simulated s per wall s, numba start-up excluded)
against its bar (issue 7: 20 without recording, 5 with), beams/s and cell updates/s of the
whole run, and the share of the wall time spent inside the grid kernels (``apply_beams``,
timed by a wrapper in this process) against the Python around them. Median of several runs.

Run alone: ``.venv/bin/python benchmarks/bench_scanner.py``.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):
    sys.path.insert(0, str(ROOT))

import framework.fusion.global_grid as global_grid  # noqa: E402
from framework.assembly import assemble  # noqa: E402
from framework.config.pipeline import load_pipeline  # noqa: E402
from framework.plugin_manager import load_plugins  # noqa: E402
from framework.recording import Recorder  # noqa: E402
from framework.runner import Runner  # noqa: E402

REPETITIONS = int(os.environ.get("GRIDFUSE_BENCH_SCANNER_REPETITIONS", "3"))
PIPELINE = ROOT / "pipelines" / "scanner.yaml"
BARS = {"no recording": 20.0, "recording (.rrd)": 5.0}


def _one_run(plugins, rrd: Path | None) -> dict:
    kernel_s = [0.0]
    inner = global_grid.apply_beams

    def timed(*args, **kwargs):  # type: ignore[no-untyped-def]
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            kernel_s[0] += time.perf_counter() - t0

    config = load_pipeline(PIPELINE, plugins.registry)
    recorder = Recorder("gridfuse-bench-scanner", path=rrd)
    runner = Runner(assemble(config, plugins.registry, PIPELINE), recorder, None)
    global_grid.apply_beams = timed
    try:
        summary = runner.run()
    finally:
        global_grid.apply_beams = inner
        recorder.close()
    return {
        "rtf": summary.realtime_factor,
        "wall_s": summary.wall_s,
        "sim_s": summary.sim_s,
        "beams_per_s": summary.beams / summary.wall_s,
        "cell_updates_per_s": summary.cell_updates / summary.wall_s,
        "kernel_share": kernel_s[0] / summary.wall_s,
        "kernel_cell_updates_per_s": summary.cell_updates / max(kernel_s[0], 1e-12),
    }


def run() -> list[dict]:
    plugins = load_plugins()
    rows = []
    with tempfile.TemporaryDirectory(prefix="gridfuse-bench-") as tmp:
        for variant, bar in BARS.items():
            rrd = Path(tmp) / "scanner.rrd" if variant != "no recording" else None
            runs = [_one_run(plugins, rrd) for _ in range(REPETITIONS)]
            med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            load = os.getloadavg()[0]
            print(
                f"scanner pipeline, {variant}: {med['rtf']:.1f}x real time (bar {bar:.0f}: "
                f"{'met' if med['rtf'] >= bar else 'NOT met'}; {med['sim_s']:.0f} simulated s "
                f"in {med['wall_s']:.2f} s), {med['beams_per_s']:,.0f} beams/s, "
                f"{med['cell_updates_per_s'] / 1e6:.1f} M cell updates/s over the run; kernels "
                f"{100 * med['kernel_share']:.0f}% of the wall time at "
                f"{med['kernel_cell_updates_per_s'] / 1e6:.0f} M/s (load {load:.2f})"
            )
            rows.append(
                {
                    "workload": "pipeline/scanner (360 beams, 10 Hz, room)",
                    "variant": variant,
                    "repetitions": REPETITIONS,
                    "beams_per_s": med["beams_per_s"],
                    "cell_updates_per_s": med["cell_updates_per_s"],
                    "realtime_factor": med["rtf"],
                    "bar_realtime_factor": bar,
                    "meets_bar": med["rtf"] >= bar,
                    "kernel_share": med["kernel_share"],
                    "kernel_cell_updates_per_s_inside": med["kernel_cell_updates_per_s"],
                    "ratio": med["kernel_share"],
                    "peer": "share of the wall time inside apply_beams",
                    "load_avg_1min": load,
                }
            )
    return rows


if __name__ == "__main__":
    run()
