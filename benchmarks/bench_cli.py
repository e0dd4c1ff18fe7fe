"""Start to exit of a small run (issue 7, item 3): ``gridfuse run pipelines/cylinder.yaml
--no-record`` with the kernels already in numba's cache, bar under 3 s of wall time.

Each repetition starts a fresh process (the console script of the venv), timed from spawn to
exit; the run's own breakdown is read from what it prints (``start-up`` line: imports and
plugins, config and assembly, kernel cache load or compile; ``wall time``: the run). The
rest (interpreter start, summary, exit) is the difference. One run before the timed ones
fills the cache if it is cold. The peer is a bare interpreter start (``python -c pass``) in
the same session; ``ratio`` is the run's median over the peer's.

Run alone: ``.venv/bin/python benchmarks/bench_cli.py``.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPETITIONS = 5
BAR_S = 3.0
COMMAND = [str(Path(sys.executable).with_name("gridfuse")), "run", "pipelines/cylinder.yaml",
           "--no-record"]  # fmt: skip
_START_UP = re.compile(
    r"imports and plugins ([\d.]+) s, config and assembly ([\d.]+) s, kernels ([\d.]+) s"
)
_RUN = re.compile(r"wall time\s+([\d.]+) s")


def _timed(command: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, done.stdout


def _breakdown(stdout: str) -> dict[str, float]:
    start = _START_UP.search(stdout)
    run = _RUN.search(stdout)
    if start is None or run is None:
        raise RuntimeError(f"no start-up breakdown in the output of {' '.join(COMMAND)}")
    imports, assembly, kernels = (float(v) for v in start.groups())
    return {"imports_s": imports, "assembly_s": assembly, "kernels_s": kernels,
            "run_s": float(run.group(1))}  # fmt: skip


def run() -> list[dict]:
    _timed(COMMAND)  # fills numba's cache if it is cold
    runs = []
    for _ in range(REPETITIONS):
        total, stdout = _timed(COMMAND)
        runs.append({"total_s": total, **_breakdown(stdout)})
    peer = statistics.median(_timed([sys.executable, "-c", "pass"])[0] for _ in range(REPETITIONS))
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    rest = med["total_s"] - med["imports_s"] - med["assembly_s"] - med["kernels_s"] - med["run_s"]
    load = os.getloadavg()[0]
    print(
        f"gridfuse run pipelines/cylinder.yaml --no-record, cached kernels: {med['total_s']:.2f} s "
        f"start to exit (bar {BAR_S:.0f} s: {'met' if med['total_s'] < BAR_S else 'NOT met'}) = "
        f"imports and plugins {med['imports_s']:.2f} + config and assembly "
        f"{med['assembly_s']:.3f} + kernel cache load {med['kernels_s']:.2f} + run "
        f"{med['run_s']:.2f} + interpreter, summary and exit {rest:.2f} s; a bare interpreter "
        f"starts in {peer:.3f} s (load {load:.2f})"
    )
    return [
        {
            "workload": "cli/cylinder run, start to exit",
            "variant": "cached kernels, --no-record",
            "repetitions": REPETITIONS,
            "runs_per_s": 1.0 / med["total_s"],
            **med,
            "rest_s": rest,
            "bar_s": BAR_S,
            "meets_bar": med["total_s"] < BAR_S,
            "peer": "python -c pass",
            "peer_s": peer,
            "ratio": med["total_s"] / peer,
            "load_avg_1min": load,
        }
    ]


if __name__ == "__main__":
    run()
