"""How fast the config loader rejects hostile files (issue 8: each under 100 ms).

Workloads (``tests/config/hostile.py``): a billion-laughs alias bomb (9**10 values once
expanded), a 10 MB file, 10,000 levels of nesting. Each is written to a temporary file and
read with ``framework.config.read_yaml`` (the limits every pipeline is read with); the time
from the call to the ``ConfigError`` counts, median of several repetitions. The peer is the
shipped room pipeline, read and validated the same way: a hostile file should cost no more
than a few ordinary ones.

Run alone: ``.venv/bin/python benchmarks/bench_config.py``.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from framework.config import ConfigError, read_yaml  # noqa: E402
from tests.config import hostile  # noqa: E402

REPETITIONS = 7
BAR_S = 0.100
ROOT = Path(__file__).resolve().parents[1]


def _time_rejection(path: Path) -> tuple[float, str]:
    times, message = [], ""
    for _ in range(REPETITIONS):
        t0 = time.perf_counter()
        try:
            read_yaml(path)
        except ConfigError as exc:
            message = str(exc).splitlines()[0]
        else:
            raise AssertionError(f"{path} was accepted")
        times.append(time.perf_counter() - t0)
    return statistics.median(times), message


def _time_valid(path: Path) -> float:
    times = []
    for _ in range(REPETITIONS):
        t0 = time.perf_counter()
        read_yaml(path)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run() -> list[dict]:
    peer_s = _time_valid(ROOT / "pipelines" / "room.yaml")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in (
            ("alias bomb (9**10 values)", hostile.alias_bomb()),
            ("10 MB file", hostile.oversize(10.0)),
            ("10,000 levels of nesting", hostile.deep(10_000)),
        ):
            path = Path(tmp) / "hostile.yaml"
            path.write_text(text)
            median_s, message = _time_rejection(path)
            print(
                f"config/reject {name:<26} {1e3 * median_s:7.2f} ms (bar {1e3 * BAR_S:.0f} ms, "
                f"{'met' if median_s < BAR_S else 'NOT met'}); reading room.yaml "
                f"{1e3 * peer_s:.2f} ms; {message[:90]}"
            )
            rows.append(
                {
                    "workload": f"config/reject {name}",
                    "variant": "read_yaml",
                    "repetitions": REPETITIONS,
                    "rejections_per_s": 1.0 / median_s,
                    "median_ms": 1e3 * median_s,
                    "bar_ms": 1e3 * BAR_S,
                    "bar_met": median_s < BAR_S,
                    "ratio": median_s / peer_s,
                    "peer": "read_yaml(pipelines/room.yaml)",
                    "message": message,
                }
            )
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
