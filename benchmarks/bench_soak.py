"""Soak benchmark (issue 8 item 7): the room world, the car-like vehicle looping its route,
the eight IR sensors (``ir_pentax``, backend ``sim``) at 1 kHz and the wheel encoder and
steering potentiometer at 200 Hz with odometry, for 10 simulated minutes, no recording.

Figures: peak memory growth (process RSS from ``/proc/self/status``, sampled every simulated
second; the baseline is taken after the first simulated second, when numba's kernels and the
buffers are warm) against the bar of 50 MB; the peak of every bounded queue (blackboard
topics against ``run.max_buffer``, views waiting for a pose, pose-track samples against its
``max_samples``, the blackboard's remembered duplicate keys) against its bound; the
accounting identity, checked by the runner. ``GRIDFUSE_SOAK_S`` shortens the run (seconds
of simulated time, default 600).

Run alone: ``.venv/bin/python benchmarks/bench_soak.py``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):
    sys.path.insert(0, str(ROOT))
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))

import yaml  # noqa: E402

from framework.assembly import assemble  # noqa: E402
from framework.config.pipeline import load_pipeline  # noqa: E402
from framework.health import FaultPolicy  # noqa: E402
from framework.plugin_manager import load_plugins  # noqa: E402
from framework.recording import Recorder  # noqa: E402
from framework.runner import Runner  # noqa: E402

SOAK_S = float(os.environ.get("GRIDFUSE_SOAK_S", "600"))
MEMORY_BAR_MB = 50.0
NS = 1_000_000_000


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def soak_pipeline(duration_s: float, out: Path) -> Path:
    """pipelines/room.yaml with the soak's rates, the sim backend and ``duration_s``."""
    cfg = yaml.safe_load((ROOT / "pipelines" / "room.yaml").read_text())
    cfg["name"] = "soak"
    cfg["world"] = str(ROOT / "pipelines" / "worlds" / "room.yaml")
    cfg["sensors"] = [
        {"name": "wheel", "kind": "wheel_encoder", "period_s": 0.005},
        {"name": "steer", "kind": "steering_pot", "period_s": 0.005},
        {"name": "odo", "kind": "odometry", "start": "true_pose"},
        {"name": "ir", "kind": "ir_pentax", "backend": "sim", "period_s": 0.001},
    ]
    cfg["run"] = {"duration_s": duration_s, "seed": 0}
    out.write_text(yaml.safe_dump(cfg))
    return out


class SoakRunner(Runner):
    """Samples memory every simulated second and every queue before each release."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.peaks = {"blackboard": 0, "parked": 0, "pose_track": 0, "dedup_keys": 0}
        self.per_topic: dict[str, int] = {}
        self.rss: list[tuple[float, float]] = []
        self._next_sample = 0
        release = self.board.release

        def sampled_release(w: int) -> list:
            self._sample()
            return release(w)

        self.board.release = sampled_release  # type: ignore[method-assign]

    def _sample(self) -> None:
        board, p = self.board, self.peaks
        p["blackboard"] = max(p["blackboard"], board.pending())
        p["parked"] = max(p["parked"], len(self._parked))
        p["pose_track"] = max(p["pose_track"], len(self.poses))
        now = self.clock.now_ns
        if now >= self._next_sample:
            self._next_sample = now + NS
            for name in board.topics:
                self.per_topic[name] = max(self.per_topic.get(name, 0), board.pending(name))
            keys = max((len(t.keys) for t in board._topics.values()), default=0)
            p["dedup_keys"] = max(p["dedup_keys"], keys)
            self.rss.append((now / NS, _rss_mb()))


def run() -> list[dict]:
    import tempfile

    plugins = load_plugins(strict=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = soak_pipeline(SOAK_S, Path(tmp) / "soak.yaml")
        cfg = load_pipeline(path, plugins.registry)
        asm = assemble(cfg, plugins.registry, path)
        runner = SoakRunner(
            asm, Recorder("soak", path=None), None, FaultPolicy(strict_accounting=True)
        )
        t0 = time.perf_counter()
        summary = runner.run()
        wall_s = time.perf_counter() - t0
    rss = runner.rss
    base = next((m for t, m in rss if t >= 1.0), rss[0][1] if rss else float("nan"))
    peak = max((m for _, m in rss), default=float("nan"))
    growth = peak - base
    bounds = {
        "blackboard": runner.board.max_buffer * max(len(runner.board.topics), 1),
        "parked": runner.board.max_buffer,
        "pose_track": runner.poses.max_samples,
        "dedup_keys": runner.board.dedup_window + 2 * 1024 + runner.board.max_buffer,
    }
    topic_ok = all(n <= runner.board.max_buffer for n in runner.per_topic.values())
    queues_ok = topic_ok and all(runner.peaks[k] <= bounds[k] for k in bounds)
    acc = summary.accounting
    produced = sum(r["produced"] for r in acc["observations"].values())
    row = {
        "workload": f"soak {SOAK_S:.0f} s simulated: 8 IR at 1 kHz, encoders at 200 Hz",
        "variant": "sim backend, no recording",
        "repetitions": 1,
        "sim_s": summary.sim_s,
        "wall_s": wall_s,
        "observations_per_s": produced / wall_s,
        "rss_base_mb": base,
        "rss_peak_mb": peak,
        "rss_growth_mb": growth,
        "memory_bar_mb": MEMORY_BAR_MB,
        "memory_ok": growth < MEMORY_BAR_MB,
        "queue_peaks": dict(runner.peaks),
        "topic_peaks": dict(runner.per_topic),
        "queue_bounds": bounds,
        "queues_ok": queues_ok,
        "observations_produced": produced,
        "rays_fused": summary.beams,
        "drops": summary.drops["by_reason"],
        "balanced": acc["balanced"],
        "note": (
            f"RSS growth {growth:.1f} MB (bar {MEMORY_BAR_MB:.0f}: "
            f"{'met' if growth < MEMORY_BAR_MB else 'NOT met'}); queues "
            + ", ".join(f"{k} {runner.peaks[k]}/{bounds[k]}" for k in bounds)
            + f"; per topic peak {runner.per_topic} of {runner.board.max_buffer}"
            + f"; accounting {'balanced' if acc['balanced'] else 'FAILED'}"
        ),
    }
    return [row]


if __name__ == "__main__":
    for r in run():
        for k, v in r.items():
            print(f"{k:>22}: {v}")
