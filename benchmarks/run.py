"""Entry point of ``make bench``: run every benchmark module, print a table and write
``benchmarks/results.json``.

Each module in ``BENCHMARKS`` (a file in this directory) exposes ``run() -> list[dict]``,
one dict per measured workload/variant with ``workload``, ``variant`` and ``repetitions``
and its figures as ``*_per_s`` keys (``beams_per_s``, ``cell_updates_per_s``,
``frames_per_s``, ...; extra keys are kept in the JSON). Add new modules to the list.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHMARKS = [
    "bench_kernels",
    "bench_bresenham",
    "bench_kernel_floor",
    "bench_octomap",
    "bench_ir_decoder",
    "bench_odometry",
    "bench_room",
    "bench_config",
    "bench_vision",
    "bench_planner",
    "bench_recording_kill",
    "bench_soak",
    "bench_scanner",
    "bench_cli",
]


def machine_info() -> dict:
    import numba
    import numpy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:  # no /proc (not Linux): keep platform's name
        pass
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "threads_used": 1,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
    }


def _rates(row: dict) -> str:
    """Every ``*_per_s`` figure of a row (beams, cell updates, frames, ...), and its ratio."""
    parts = [
        f"{key[: -len('_per_s')].replace('_', ' ')}/s {value:,.0f}"
        for key, value in row.items()
        if key.endswith("_per_s") and isinstance(value, int | float)
    ]
    if isinstance(row.get("ratio"), int | float):
        parts.append(f"ratio {row['ratio']:.2f}")
    if isinstance(row.get("machine_ceiling_ratio"), int | float):  # two-core rows
        parts.append(f"ceiling {row['machine_ceiling_ratio']:.2f}")
    if isinstance(row.get("fraction_of_ceiling"), int | float):
        parts.append(f"of ceiling {row['fraction_of_ceiling']:.2f}")
    return "  ".join(parts) or "-"


def format_table(rows: list[dict]) -> str:
    width = max([len(str(r.get("workload", ""))) for r in rows] + [8])
    head = f"{'workload':<{width}} {'variant':<28} figures"
    lines = [head, "-" * (len(head) + 40)]
    for r in rows:
        lines.append(f"{r.get('workload', '?'):<{width}} {r.get('variant', ''):<28} {_rates(r)}")
    return "\n".join(lines)


def main() -> int:
    os.environ.setdefault("NUMBA_CACHE_DIR", str(HERE.parent / ".numba_cache"))
    sys.path.insert(0, str(HERE))
    sys.path.insert(0, str(HERE.parent))
    rows: list[dict] = []
    for name in BENCHMARKS:
        module = importlib.import_module(name)
        rows.extend(module.run())
    print(format_table(rows))
    out = HERE / "results.json"
    out.write_text(json.dumps({"workloads": rows, "machine": machine_info()}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
