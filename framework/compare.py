"""``gridfuse compare A.yaml B.yaml ...``: run pipelines on identical raw data, side by side.

Each pipeline is loaded, assembled and run without a recording. Every :class:`RawReading` a
sensor posts (what the physical device reported, DESIGN "Recording") is hashed as it is
posted: per source, in posting order, the reading's stamp, units, dtype, shape and value
bytes. Sources of the same name must give equal streams in every pipeline that has them;
that is what makes a comparison of fusion strategies, update rules or decision rules fair
("identical raw data"). The summaries' numeric metrics are then printed in columns.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from framework.config.paths import PathPolicy, add_path_option
from framework.observations import RawReading
from framework.plugin_manager import Plugins
from framework.runner import Runner

TOP_LEVEL_KEYS = ("beams", "cell_updates", "wall_s", "realtime_factor")


@dataclass
class RawStream:
    """The raw readings of one source in one run: ``stamps_ns[i]`` and a 16-byte digest of
    reading ``i``; ``digest`` hashes the whole stream."""

    source: str
    stamps_ns: list[int] = field(default_factory=list)
    digests: list[bytes] = field(default_factory=list)

    def add(self, reading: RawReading) -> None:
        values = np.ascontiguousarray(reading.values)
        h = hashlib.blake2b(digest_size=16)
        h.update(int(reading.stamp_ns).to_bytes(8, "little", signed=True))
        h.update(f"{reading.units}|{values.dtype.str}|{values.shape}|".encode())
        h.update(values.tobytes())
        self.stamps_ns.append(int(reading.stamp_ns))
        self.digests.append(h.digest())

    def __len__(self) -> int:
        return len(self.digests)

    @property
    def digest(self) -> str:
        return hashlib.blake2b(b"".join(self.digests), digest_size=16).hexdigest()

    def first_difference(self, other: RawStream) -> int | None:
        """Index of the first reading that differs (or that only one stream has), or None."""
        for i, (a, b) in enumerate(zip(self.digests, other.digests, strict=False)):
            if a != b:
                return i
        return None if len(self) == len(other) else min(len(self), len(other))


class RawTapRunner(Runner):
    """A :class:`Runner` that also hashes every raw reading posted to the blackboard."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.raw_streams: dict[str, RawStream] = {}

    def _post_all(self, postings: list[tuple[str, object]]) -> None:
        for _, obs in postings:
            if isinstance(obs, RawReading):
                stream = self.raw_streams.get(obs.source)
                if stream is None:
                    stream = self.raw_streams[obs.source] = RawStream(obs.source)
                stream.add(obs)
        super()._post_all(postings)


@dataclass
class PipelineRun:
    """One column of the comparison."""

    label: str
    path: Path
    config: dict[str, Any]
    summary: dict[str, Any]
    metrics: dict[str, float]
    raw_streams: dict[str, RawStream]


@dataclass(frozen=True)
class RawComparison:
    """One source's raw streams across the runs that have it. The first run with the source is
    the reference; ``differences`` maps the label of every run whose stream differs from it
    to the index of its first differing reading (a reading only one stream has counts)."""

    source: str
    reference: str
    readings: dict[str, int]
    differences: dict[str, int] = field(default_factory=dict)

    @property
    def equal(self) -> bool:
        return not self.differences


@dataclass
class ComparisonResult:
    runs: list[PipelineRun]
    raw: list[RawComparison]

    @property
    def raw_identical(self) -> bool:
        """Every source shared by two or more runs gave equal raw streams."""
        return all(r.equal for r in self.raw)

    def metric_keys(self) -> list[str]:
        """Metric names in order of first appearance over the runs."""
        return list(dict.fromkeys(k for run in self.runs for k in run.metrics))

    def as_dict(self) -> dict[str, Any]:
        return {
            "runs": [
                {"label": r.label, "path": str(r.path), "config": r.config, "summary": r.summary}
                for r in self.runs
            ],
            "raw_identical": self.raw_identical,
            "raw": [
                {
                    "source": c.source,
                    "equal": c.equal,
                    "readings": c.readings,
                    "reference": c.reference,
                    "first_difference": c.differences,
                }
                for c in self.raw
            ],
        }


def flatten_metrics(tree: dict[str, Any], prefix: str = "") -> dict[str, float]:
    """Numeric leaves of a nested dict as ``{"a.b.c": value}`` (bools, strings, lists and
    None are left out)."""
    out: dict[str, float] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten_metrics(value, name + "."))
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[name] = value
    return out


def _labels(names: list[str], paths: list[Path]) -> list[str]:
    """Column labels: pipeline names, else file stems, else ``<index>:<stem>``."""
    for candidate in (names, [p.stem for p in paths]):
        if len(set(candidate)) == len(candidate):
            return candidate
    return [f"{i}:{p.stem}" for i, p in enumerate(paths)]


def _config_facts(config: Any) -> dict[str, Any]:
    fusion = config.fusion
    return {
        "fusion": getattr(fusion, "kind", None),
        "rule": getattr(fusion, "rule", None),
        "rasterizer": getattr(fusion, "rasterizer", None),
        "inverse_model": getattr(fusion, "inverse_model", None),
        "wheel_scale": "on" if getattr(fusion, "wheel_scale", None) is not None else "off",
        "decision": config.decision.kind,
        "seed": config.run.seed,
        "duration_s": config.run.duration_s,
    }


def _run_one(
    path: Path, plugins: Plugins, seed_override: int | None, confine_paths: bool = True
) -> tuple[Any, RawTapRunner]:
    from framework.assembly import assemble
    from framework.config.pipeline import load_pipeline
    from framework.recording import Recorder

    config = load_pipeline(path, plugins.registry)
    if seed_override is not None:
        run_cfg = config.run.model_copy(update={"seed": seed_override})
        config = config.model_copy(update={"run": run_cfg})
    paths = PathPolicy.for_config(path, confine=confine_paths)
    runner = RawTapRunner(
        assemble(config, plugins.registry, path, paths=paths),
        Recorder("gridfuse-compare", path=None),
        None,
    )
    return config, runner


def compare_raw(runs: Iterable[PipelineRun]) -> list[RawComparison]:
    """Compare the raw streams of same-named sources across ``runs``, sources in name order
    (a source in one run only is listed as equal: there is nothing to differ from)."""
    by_source: dict[str, list[tuple[str, RawStream]]] = {}
    for run in runs:
        for source, stream in run.raw_streams.items():
            by_source.setdefault(source, []).append((run.label, stream))
    out = []
    for source in sorted(by_source):
        (ref_label, ref), *others = by_source[source]
        differences = {}
        for label, stream in others:
            i = ref.first_difference(stream)
            if i is not None:
                differences[label] = i
        readings = {ref_label: len(ref), **{label: len(s) for label, s in others}}
        out.append(RawComparison(source, ref_label, readings, differences))
    return out


def compare_pipelines(
    paths: list[Path],
    plugins: Plugins,
    *,
    seed_override: int | None = None,
    confine_paths: bool = True,
) -> ComparisonResult:
    """Run every pipeline in ``paths`` (no recording) and compare their raw data and metrics.

    Raises what loading and assembling raise (``ConfigError``, ``AssemblyError``, ``OSError``).
    ``seed_override`` replaces every pipeline's ``run.seed``.
    """
    paths = [Path(p) for p in paths]
    done = []
    for path in paths:
        config, runner = _run_one(path, plugins, seed_override, confine_paths)
        summary = runner.run().as_dict()
        done.append((config, summary, runner.raw_streams))
    labels = _labels([c.name for c, _, _ in done], paths)
    runs = []
    for label, path, (config, summary, streams) in zip(labels, paths, done, strict=True):
        metrics = flatten_metrics(summary.get("metrics", {}), "metrics.")
        metrics.update({k: summary[k] for k in TOP_LEVEL_KEYS if k in summary})
        runs.append(PipelineRun(label, path, _config_facts(config), summary, metrics, streams))
    return ComparisonResult(runs, compare_raw(runs))


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def format_comparison(result: ComparisonResult) -> str:
    """The side-by-side table: config facts, metrics, then the raw-stream check."""
    labels = [r.label for r in result.runs]
    rows: list[tuple[str, list[str]]] = []
    for fact in result.runs[0].config if result.runs else []:
        rows.append((fact, [_cell(r.config.get(fact)) for r in result.runs]))
    for key in result.metric_keys():
        rows.append((key, [_cell(r.metrics.get(key)) for r in result.runs]))
    name_w = max([len("metric"), *(len(k) for k, _ in rows)])
    col_w = [max([len(lab), *(len(v[i]) for _, v in rows)]) for i, lab in enumerate(labels)]
    lines = [
        "  ".join(
            [
                f"{'metric':<{name_w}}",
                *(f"{lab:>{w}}" for lab, w in zip(labels, col_w, strict=True)),
            ]
        )
    ]
    for key, vals in rows:
        lines.append(
            "  ".join(
                [f"{key:<{name_w}}", *(f"{v:>{w}}" for v, w in zip(vals, col_w, strict=True))]
            )
        )
    lines.append(f"raw streams: {'identical' if result.raw_identical else 'DIFFERENT'}")
    for c in result.raw:
        counts = ", ".join(f"{lab} {n}" for lab, n in c.readings.items())
        if c.equal:
            lines.append(f"  {c.source}: equal ({counts} readings)")
        else:
            where = ", ".join(f"{lab} from reading {i}" for lab, i in c.differences.items())
            lines.append(f"  {c.source}: DIFFERENT ({counts} readings): {where} vs {c.reference}")
    return "\n".join(lines)


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gridfuse compare``."""
    parser.add_argument("pipelines", nargs="+", type=Path, help="two or more pipeline YAML files")
    parser.add_argument("--seed", type=int, default=None, help="override every run.seed")
    parser.add_argument("--json", metavar="PATH", help="write the comparison as JSON")
    parser.add_argument(
        "--require-identical-raw",
        action="store_true",
        help="exit 1 if the raw streams of same-named sources differ",
    )
    add_path_option(parser)


def run(args: argparse.Namespace) -> int:
    """``gridfuse compare``: 0 on success, 1 if raw data differ and that was required, 2 on
    a bad pipeline file."""
    from framework.assembly import AssemblyError
    from framework.config.errors import ConfigError

    if len(args.pipelines) < 2:
        print("gridfuse compare: give at least two pipeline files", file=sys.stderr)
        return 2
    if args.seed is not None and args.seed < 0:
        print("gridfuse compare: --seed must be >= 0", file=sys.stderr)
        return 2
    try:
        result = compare_pipelines(
            args.pipelines,
            args.plugins,
            seed_override=args.seed,
            confine_paths=not args.allow_outside_paths,
        )
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except (AssemblyError, OSError, ValueError) as exc:
        print(f"gridfuse compare: {exc}", file=sys.stderr)
        return 2
    print(format_comparison(result))
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return 1 if args.require_identical_raw and not result.raw_identical else 0
