"""The end-of-run summary: printed as a table and written as JSON with ``--json``."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from framework.decisions import LABEL_NAMES
from framework.map_quality import assembly_map_quality
from framework.objects import find_objects

if TYPE_CHECKING:
    from framework.runner import Runner


@dataclass
class RunSummary:
    """Counts, timings and metrics of one run (keys of :meth:`as_dict` are stable)."""

    pipeline: str
    observations: dict[str, dict[str, int]]
    beams: int
    cell_updates: int
    drops: dict[str, Any]
    steps: int
    recorded_steps: int
    wall_s: float
    sim_s: float
    metrics: dict[str, Any] = field(default_factory=dict)
    sensors: dict[str, dict[str, int]] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    startup_s: float = 0.0
    accounting: dict[str, Any] = field(default_factory=dict)
    health: dict[str, Any] = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    @classmethod
    def build(cls, runner: Runner, wall_s: float) -> RunSummary:
        asm = runner.asm
        labels = asm.decision.decide(asm.fusion.global_map)
        counts = np.bincount(labels.ravel(), minlength=3)
        metrics: dict[str, Any] = {
            "decision": {
                "rule": asm.config.decision.kind,
                **{LABEL_NAMES[i]: int(counts[i]) for i in range(3)},
            },
            "observed_cells": int(asm.fusion.global_map.observed.sum()),
        }
        report = getattr(asm.fusion, "calibration_report", None)
        if report is not None:
            metrics["wheel_scale"] = report()
        quality = assembly_map_quality(asm, labels)
        if quality is not None:
            metrics["map_quality"] = quality.as_dict()
        objects = find_objects(labels, asm.geometry)
        metrics["objects"] = [
            {
                "centre_m": list(o.centre_m),
                "size_m": list(o.size_m),
                "angle_deg": o.angle_deg,
                "area_m2": o.area_m2,
            }
            for o in objects
        ]
        if runner.profiles:
            metrics["radial_profile"] = {
                "rule": asm.config.fusion.rule,
                "rasterizer": asm.config.fusion.rasterizer,
                "snapshots": {k: p.as_dict() for k, p in runner.profiles.items()},
            }
        accounting = runner.ledger.table(runner.pending_by_source())
        accounting["balanced"] = not runner.accounting_errors
        accounting["errors"] = list(runner.accounting_errors)
        accounting["time_faults"] = runner.boundary.time_faults
        health = runner.health.as_dict()
        health["clock_jumps"] = getattr(runner.clock, "jumps", 0)
        drops = asm.drops.as_dict()
        drops["by_unit"] = asm.drops.by_unit()
        return cls(
            pipeline=asm.config.name,
            observations=runner.counters.observations,
            beams=runner.counters.beams,
            cell_updates=runner.counters.cell_updates,
            drops=drops,
            steps=runner.counters.steps,
            recorded_steps=runner.counters.recorded_steps,
            wall_s=wall_s,
            sim_s=runner.end_ns * 1e-9,
            metrics=metrics,
            sensors=_sensor_counters(runner),
            events=list(runner.events),
            startup_s=runner.startup_s,
            accounting=accounting,
            health=health,
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "pipeline": self.pipeline,
            "observations": self.observations,
            "beams": self.beams,
            "cell_updates": self.cell_updates,
            "drops": self.drops,
            "steps": self.steps,
            "recorded_steps": self.recorded_steps,
            "wall_s": self.wall_s,
            "sim_s": self.sim_s,
            "realtime_factor": self.realtime_factor,
            "metrics": self.metrics,
            "sensors": self.sensors,
            "events": self.events,
            "startup_s": self.startup_s,
            "accounting": self.accounting,
            "health": self.health,
        }

    def write_json(self, path: str | Path) -> None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.as_dict(), indent=2) + "\n")

    def format(self) -> str:
        """A human-readable summary table."""
        lines = [f"pipeline {self.pipeline}: {self.steps} steps"]
        lines.append("observations by source:")
        for src, topics in sorted(self.observations.items()):
            lines.append(f"  {src:<16} " + ", ".join(f"{t} {n}" for t, n in sorted(topics.items())))
        lines.append(f"beams fused      {self.beams}")
        lines.append(f"cell updates     {self.cell_updates}")
        lines.extend(_format_drops(self.drops))
        lines.extend(_format_accounting(self.accounting, self.health))
        lines.append(
            f"wall time        {self.wall_s:.3f} s (+ {self.startup_s:.3f} s kernel start-up)"
        )
        lines.append(f"simulated time   {self.sim_s:.3f} s")
        lines.append(f"real-time factor {self.realtime_factor:.1f}x")
        dec = self.metrics.get("decision", {})
        lines.append(
            f"decision ({dec.get('rule')}): empty {dec.get('empty')}, "
            f"occupied {dec.get('occupied')}, unknown {dec.get('unknown')}"
        )
        q = self.metrics.get("map_quality")
        if q:
            lines.append(
                f"map quality      accuracy (observed) {q.get('accuracy_observed')}, "
                f"coverage {q.get('coverage')}, cross-entropy {q.get('cross_entropy_observed')}"
            )
        ws = self.metrics.get("wheel_scale")
        if ws:
            lines.append(
                f"wheel scale      error estimated {100 * ws['estimate']:+.2f} %, map of the "
                f"{100 * ws['published']:+.2f} % candidate (of {ws['candidates']}, by conflict)"
            )
        for i, o in enumerate(self.metrics.get("objects", [])):
            (x, y), (ln, wd) = o["centre_m"], o["size_m"]
            lines.append(f"object {i:<9} at ({x:.2f}, {y:.2f}) m, {ln:.2f} x {wd:.2f} m")
        lines.extend(f"event            {e}" for e in self.events)
        lines.extend(_format_profiles(self.metrics.get("radial_profile")))
        return "\n".join(lines)


def _sensor_counters(runner: Runner) -> dict[str, dict[str, int]]:
    """Each sensor's own counters (a ``counters()`` that raises is reported, not fatal)."""
    out = {}
    for s in runner.asm.sensors:
        c = runner.health.call_quietly(s, "counters", s.counters, runner.end_ns)
        if c:
            out[s.name] = c
    return out


def _format_drops(drops: dict[str, Any]) -> list[str]:
    """``drops`` a line per source that dropped anything, its reasons with their counts."""
    by_source = drops.get("by_source", {})
    if not by_source:
        return ["drops            none"]
    return [
        f"{'drops' if i == 0 else '':<16} {src}: "
        + ", ".join(f"{r} {n}" for r, n in sorted(reasons.items()))
        for i, (src, reasons) in enumerate(sorted(by_source.items()))
    ]


def _format_accounting(acc: dict[str, Any], health: dict[str, Any]) -> list[str]:
    if not acc:
        return []
    out = ["accounting (observations: produced = delivered + dropped; rays at the fusion):"]
    for src, r in acc.get("observations", {}).items():
        rays = acc.get("rays", {}).get(src)
        ray_txt = (
            f"; rays {rays['handed']} = {rays['fused']} fused + {rays['dropped']} dropped"
            if rays
            else ""
        )
        out.append(
            f"  {src:<16} {r['produced']} = {r['delivered']} delivered + {r['dropped']} dropped"
            + (f" + {r['pending']} pending" if r["pending"] else "")
            + ray_txt
        )
    if not acc.get("balanced", True):
        out.extend(f"  ACCOUNTING FAILED: {e}" for e in acc.get("errors", []))
    for src, faults in sorted(acc.get("time_faults", {}).items()):
        out.append(
            f"  time faults {src}: " + ", ".join(f"{k} {n}" for k, n in sorted(faults.items()))
        )
    for name, h in sorted(health.get("sensors", {}).items()):
        flags = {k: v for k, v in h.items() if v and k not in ("stale", "max_poll_ms")}
        if flags or h.get("stale"):
            out.append(
                f"  health {name}: "
                + ", ".join(f"{k} {v}" for k, v in sorted(flags.items()))
                + (" (stale at the end)" if h.get("stale") else "")
            )
    if health.get("clock_jumps"):
        out.append(f"  host clock jumps {health['clock_jumps']}")
    return out


def _format_profiles(prof: dict[str, Any] | None) -> list[str]:
    if not prof:
        return []
    snaps = prof["snapshots"]
    labels = list(snaps)
    first = snaps[labels[0]]
    out = [f"radial occupancy profile, rule {prof['rule']}, rasterizer {prof['rasterizer']}:"]
    out.append("  ring (m)   " + "".join(f"{lab:>12}" for lab in labels))
    for i, inner in enumerate(first["inner_m"]):
        w = first["inner_m"][1] - first["inner_m"][0] if len(first["inner_m"]) > 1 else 0
        vals = []
        for lab in labels:
            v = snaps[lab]["mean_p"][i]
            vals.append(f"{'-' if v is None else f'{v:.3f}':>12}")
        out.append(f"  {inner:4.2f}-{inner + w:4.2f}" + "".join(vals))
    for lab in labels:
        means = [(v if v is not None else -1.0) for v in snaps[lab]["mean_p"]]
        k = int(np.argmax(means))
        w = first["inner_m"][1] - first["inner_m"][0]
        out.append(f"  peak after {lab}: {means[k]:.3f} at {first['inner_m'][k] + w / 2:.2f} m")
    return out
