"""The calibration procedure (thesis 3.4.4) and the ``gridfuse calibrate`` command.

"Calibration requires compiling the sensor output for a white matte target at a number of
different measured distances": many raw readings of each sensor at each distance are
averaged (fig. 3.21 holds such averages) and made monotone, giving each sensor's table.

``gridfuse calibrate SAMPLES.csv --out TABLE.yaml|.csv`` reads samples (columns ``sensor``,
``distance_m``, ``raw``; raw in 500 ns counts) and writes the fitted table. The plugin hands
the command to the framework as :data:`COMMAND` (hook ``gridfuse_register_commands``);
:func:`calibrate_main` runs it stand-alone.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from framework.config.errors import ConfigError
from framework.registry import Command
from plugins.ir_pentax.calibration import (
    CalibrationTable,
    SensorCalibration,
    save_calibration,
)
from plugins.ir_pentax.calibration_data import FOOT_M, LUT_STEP_RAW

HELP = "fit IR calibration tables (raw -> range, thesis 3.4.4) from raw samples"


def isotonic_increasing(values: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted least-squares non-decreasing fit of ``values`` (pool adjacent violators)."""
    y = np.asarray(values, dtype=np.float64)
    w = np.ones_like(y) if weights is None else np.asarray(weights, dtype=np.float64)
    means: list[float] = []
    totals: list[float] = []
    sizes: list[int] = []
    for v, wt in zip(y, w, strict=True):
        means.append(float(v))
        totals.append(float(wt))
        sizes.append(1)
        while len(means) > 1 and means[-2] > means[-1]:  # pool the violating pair
            m1, w1, n1 = means.pop(), totals.pop(), sizes.pop()
            pooled = totals[-1] + w1
            means[-1] = (means[-1] * totals[-1] + m1 * w1) / pooled
            totals[-1] = pooled
            sizes[-1] += n1
    return np.repeat(np.array(means), sizes)


def fit_calibration(
    samples: Mapping[str, np.ndarray] | Sequence[np.ndarray],
    distances_m: Sequence[float] | np.ndarray,
    tolerance_m: float = 1e-3,
    lut_step_raw: int = LUT_STEP_RAW,
) -> CalibrationTable:
    """Build a table from readings: per sensor an ``(n, 2)`` array of ``(distance_m, raw)``.

    Each sample belongs to the grid distance nearest it (within ``tolerance_m``, else an
    error); the raw readings at each distance are averaged, then made non-decreasing by
    isotonic regression weighted by the sample counts. Distances that PAV pools to one raw
    value cannot be told apart by the sensor: they become one table point at their
    sample-weighted mean distance (a table must be strictly increasing). A sequence of
    arrays names the sensors ``s1``, ``s2``, ...
    """
    grid = np.asarray(distances_m, dtype=np.float64)
    if grid.ndim != 1 or len(grid) < 2 or not np.all(np.diff(grid) > 0):
        raise ValueError("distances_m must be at least 2 strictly increasing distances")
    if not isinstance(samples, Mapping):
        samples = {f"s{i + 1}": s for i, s in enumerate(samples)}
    return CalibrationTable(
        [_fit_sensor(name, s, grid, tolerance_m, lut_step_raw) for name, s in samples.items()]
    )


def _fit_sensor(
    name: str, sample: np.ndarray, grid: np.ndarray, tolerance_m: float, lut_step_raw: int
) -> SensorCalibration:
    arr = np.asarray(sample, dtype=np.float64).reshape(-1, 2)
    nearest = np.argmin(np.abs(arr[:, :1] - grid[None, :]), axis=1)
    bad = ~(np.abs(arr[:, 0] - grid[nearest]) <= tolerance_m) | ~np.isfinite(arr[:, 1])
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ValueError(
            f"sensor {name}: sample {k} ({arr[k, 0]:g} m, raw {arr[k, 1]:g}) is not a finite "
            f"reading within {tolerance_m:g} m of a grid distance"
        )
    counts = np.bincount(nearest, minlength=len(grid))
    if np.any(counts == 0):
        raise ValueError(f"sensor {name}: no samples at {grid[counts == 0].tolist()} m")
    mean_raw = np.bincount(nearest, weights=arr[:, 1], minlength=len(grid)) / counts
    fitted = isotonic_increasing(mean_raw, counts)
    starts = np.flatnonzero(np.r_[True, np.diff(fitted) > 0])
    dist = np.add.reduceat(grid * counts, starts) / np.add.reduceat(counts, starts)
    if len(starts) < 2:
        raise ValueError(f"sensor {name}: readings do not increase with distance at all")
    return SensorCalibration(name, fitted[starts], dist, lut_step_raw)


# -- samples file and distance grid ---------------------------------------------------------


def read_samples(path: str | Path) -> dict[str, np.ndarray]:
    """``sensor,distance_m,raw`` rows -> ``{sensor: (n, 2) array of (distance_m, raw)}``,
    sensors in natural order (s2 before s10). Bad rows raise ``ValueError`` at FILE:LINE."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        if sorted(header) != ["distance_m", "raw", "sensor"]:
            raise ValueError(f"{path}:1: header must be sensor,distance_m,raw (got {header})")
        col = {h: i for i, h in enumerate(header)}
        rows: dict[str, list[tuple[float, float]]] = {}
        for cells in reader:
            if not any(c.strip() for c in cells):
                continue
            try:
                if len(cells) != 3:
                    raise ValueError(f"{len(cells)} values, expected 3")
                name = cells[col["sensor"]].strip()
                d, r = float(cells[col["distance_m"]]), float(cells[col["raw"]])
                if not (name and np.isfinite(d) and np.isfinite(r)):
                    raise ValueError("empty sensor name or non-finite number")
            except ValueError as exc:
                raise ValueError(f"{path}:{reader.line_num}: {exc}") from None
            rows.setdefault(name, []).append((d, r))
    if not rows:
        raise ValueError(f"{path}: no samples")

    def natural(name: str) -> list[Any]:
        return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]

    return {name: np.array(rows[name]) for name in sorted(rows, key=natural)}


def distance_grid(distances_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """The measured distances: sorted sample distances grouped where gaps exceed the
    tolerance, each group replaced by its mean."""
    d = np.sort(np.asarray(distances_m, dtype=np.float64))
    groups = np.split(d, np.flatnonzero(np.diff(d) > tolerance_m) + 1)
    return np.array([g.mean() for g in groups])


# -- command line ---------------------------------------------------------------------------


def _distance_list(text: str) -> list[float]:
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated number list: {text!r}") from None


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``calibrate`` arguments to ``parser``."""
    parser.add_argument("samples", metavar="SAMPLES.csv", help="columns sensor,distance_m,raw")
    parser.add_argument("--out", required=True, metavar="TABLE", help="output .yaml or .csv")
    grid = parser.add_mutually_exclusive_group()
    grid.add_argument("--distances-m", type=_distance_list, help="table distances, m (a,b,..)")
    grid.add_argument("--distances-ft", type=_distance_list, help="table distances, feet")
    parser.add_argument(
        "--tolerance-m", type=float, default=1e-3, help="sample-to-distance match (default 1 mm)"
    )
    parser.add_argument(
        "--distance-unit", choices=("m", "ft"), default="m", help="unit written (default m)"
    )


def run(args: argparse.Namespace) -> int:
    """Fit and write the table; 0 on success, 1 on a data or file error (printed)."""
    try:
        samples = read_samples(args.samples)
        if args.distances_m:
            grid = np.array(args.distances_m)
        elif args.distances_ft:
            grid = np.array(args.distances_ft) * FOOT_M
        else:
            grid = distance_grid(
                np.concatenate([s[:, 0] for s in samples.values()]), args.tolerance_m
            )
        table = fit_calibration(samples, grid, args.tolerance_m)
        save_calibration(table, args.out, args.distance_unit)
    except (ValueError, OSError, ConfigError) as exc:
        print(f"gridfuse calibrate: {exc}", file=sys.stderr)
        return 1
    for s in table:
        pooled = len(grid) - len(s.raw)
        note = f", {pooled} distance(s) pooled to keep it monotone" if pooled else ""
        print(f"{s.name}: {len(s.raw)} points from {len(samples[s.name])} samples{note}")
    print(f"wrote {args.out}")
    return 0


def add_parser(subparsers: Any) -> None:
    """Add ``calibrate`` to an ``argparse`` subparsers object (``add_subparsers()``)."""
    parser = subparsers.add_parser("calibrate", help=HELP, description=__doc__)
    configure(parser)
    parser.set_defaults(func=run)


def calibrate_main(argv: list[str]) -> int:
    """Run ``calibrate`` with ``argv`` (no program name); returns the exit code."""
    parser = argparse.ArgumentParser(prog="gridfuse calibrate", description=HELP)
    configure(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return int(exc.code or 0)
    return run(args)


COMMAND = Command(name="calibrate", help=HELP, configure=configure, run=run)
"""For the plugin's ``gridfuse_register_commands``: ``registry.add(COMMAND)``."""
