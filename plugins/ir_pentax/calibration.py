"""IR rangefinder calibration: raw pulse width -> range (thesis 3.4.4, fig. 3.21).

Each sensor has its own table of ``(raw, distance_m)`` points, raw in units of 500 ns, both
strictly increasing. Two conversions, vectorised over arrays of raw readings, each returning
``(range_m, status)``:

- :meth:`CalibrationTable.lookup_table`, the thesis's method: "the calibration table has
  output range values as entries with each entry separated by a constant time of 32
  microseconds. The raw data ... is used as an index". Entries are 64 raw counts apart and
  the 32 us block of a reading is ``raw // 64``; the calibration points are entries too, so
  the table's own raw values return the table's own distances. A bare floor lookup is
  0.25-0.51 m off at the far end, where the curve is flat (fig. 3.21: s8 gains only 28 counts
  from 15 to 16 ft, so one entry spans 0.7 m), and even a chord between two entries is up to
  4.6 cm off there (s3: the curve bends within the 29 counts from 14 to 15 ft). So each entry
  holds its range *and* its slope (m per count) and the lookup evaluates the cubic Hermite
  through the two entries around ``raw``: the LUT stays a table indexed by raw, and agrees
  with the interpolant below to rounding (every span between entries lies inside one cubic
  piece). The entries are sampled from that interpolant; the first and last entries are
  the table's own end points (never extrapolated).
- :meth:`CalibrationTable.interpolate`: monotone piecewise-cubic Hermite interpolation
  (PCHIP) through the table points.

Readings outside a sensor's table are never extrapolated: the range is NaN and ``status``
has :data:`STATUS_TOO_NEAR` (raw below the first point) or :data:`STATUS_BEYOND_RANGE`
(above the last, or not a number). The flag values match the device protocol's status bits
(bit 0 NO_ECHO, bit 1 TOO_NEAR).

Tables load from and save to YAML or CSV (:func:`load_calibration`, :func:`save_calibration`);
``plugins.ir_pentax.calibrate_cli.fit_calibration`` builds one from many readings per
distance, as the thesis did (``gridfuse calibrate``).
"""

from __future__ import annotations

import bisect
import csv
import json
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from framework.config.loader import load
from plugins.ir_pentax.calibration_data import (
    DISTANCES_M,
    FOOT_M,
    LUT_STEP_RAW,
    SENSOR_NAMES,
    sensor_column,
)

STATUS_OK = np.uint8(0)
STATUS_BEYOND_RANGE = np.uint8(0b01)
STATUS_TOO_NEAR = np.uint8(0b10)

RAW_MAX = 65535
"""The raw datum is a 16-bit number."""

ConversionMethod = Literal["lookup_table", "interpolate"]
SensorKey = int | str
_OneSensor = Callable[["SensorCalibration", np.ndarray], tuple[np.ndarray, np.ndarray]]


# -- monotone cubic interpolation (Fritsch-Carlson) ---------------------------------------


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Knot derivatives of the monotone cubic Hermite interpolant through ``(x, y)``.

    Fritsch-Carlson (1980) monotone PCHIP with the Fritsch-Butland/Brodlie weighted harmonic
    mean at interior knots (as SLATEC PCHIM): zero where the secants change sign, otherwise
    ``(w1 + w2) / (w1 / d_{k-1} + w2 / d_k)`` with ``w1 = 2 h_k + h_{k-1}``,
    ``w2 = h_k + 2 h_{k-1}``; the end slopes use the shape-preserving three-point formula.
    With these slopes every cubic piece stays between its two knot values (no overshoot).
    """
    h = np.diff(x)
    delta = np.diff(y) / h
    m = np.zeros_like(y, dtype=np.float64)
    if len(x) == 2:
        m[:] = delta[0]
        return m
    d0, d1 = delta[:-1], delta[1:]
    w1 = 2.0 * h[1:] + h[:-1]
    w2 = h[1:] + 2.0 * h[:-1]
    same = d0 * d1 > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / d0 + w2 / d1)
    m[1:-1] = np.where(same, harmonic, 0.0)
    m[0] = _end_slope(h[0], h[1], delta[0], delta[1])
    m[-1] = _end_slope(h[-1], h[-2], delta[-1], delta[-2])
    return m


def _end_slope(h0: float, h1: float, d0: float, d1: float) -> float:
    s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    if np.sign(s) != np.sign(d0):
        return 0.0
    if np.sign(d0) != np.sign(d1) and abs(s) > 3.0 * abs(d0):
        return 3.0 * d0
    return float(s)


def hermite(
    x0: np.ndarray, x1: np.ndarray, y0: np.ndarray, y1: np.ndarray,
    m0: np.ndarray, m1: np.ndarray, xq: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The cubic through ``(x0, y0)`` and ``(x1, y1)`` with slopes ``m0``, ``m1`` at ``xq``."""
    h = x1 - x0
    t = (xq - x0) / h
    t2, t3 = t * t, t * t * t
    return (
        (2 * t3 - 3 * t2 + 1) * y0
        + (t3 - 2 * t2 + t) * h * m0
        + (3 * t2 - 2 * t3) * y1
        + (t3 - t2) * h * m1
    )


_KnotTable = tuple[list[float], list[float], list[float]]  # knots (raw), values (m), slopes


def _convert_scan(v: list[float], tables: list[_KnotTable]) -> tuple[np.ndarray, np.ndarray]:
    """``CalibrationTable.convert_each`` on plain floats: reading ``v[i]`` (raw counts) of
    sensor ``i`` through its knot table -> ``(range_m, status)``. The same status rules, the
    same knot interval (the count of knots at or below the reading, by bisection) and the
    same :func:`hermite` arithmetic as the array path, so bit-identical; a scan has only
    eight readings, where numpy's per-call cost dominates."""
    out, status = [], []
    for r, (x, y, m) in zip(v, tables, strict=True):
        n = len(x)
        if r < x[0]:
            status.append(STATUS_TOO_NEAR)
        elif not r <= x[n - 1]:  # NaN too
            status.append(STATUS_BEYOND_RANGE)
        else:
            status.append(STATUS_OK)
            j = min(max(bisect.bisect_right(x, r) - 1, 0), n - 2)
            out.append(hermite(x[j], x[j + 1], y[j], y[j + 1], m[j], m[j + 1], r))
            continue
        out.append(math.nan)
    return np.array(out, dtype=np.float64), np.array(status, dtype=np.uint8)


def pchip_eval(x: np.ndarray, y: np.ndarray, m: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """The cubic Hermite interpolant with knot slopes ``m`` at ``xq`` (inside ``[x0, xn]``)."""
    i = np.clip(np.searchsorted(x, xq, side="right") - 1, 0, len(x) - 2)
    return hermite(x[i], x[i + 1], y[i], y[i + 1], m[i], m[i + 1], xq)


def pchip_derivative(x: np.ndarray, y: np.ndarray, m: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """d(pchip_eval)/dx at ``xq`` (inside ``[x0, xn]``; the interpolant is C1, so one value)."""
    i = np.clip(np.searchsorted(x, xq, side="right") - 1, 0, len(x) - 2)
    h = x[i + 1] - x[i]
    t = (xq - x[i]) / h
    t2 = t * t
    return (
        (6 * t2 - 6 * t) * (y[i] - y[i + 1]) / h
        + (3 * t2 - 4 * t + 1) * m[i]
        + (3 * t2 - 2 * t) * m[i + 1]
    )


def pchip_invert(x: np.ndarray, y: np.ndarray, m: np.ndarray, yq: np.ndarray) -> np.ndarray:
    """``xq`` with ``pchip_eval(xq) == yq`` for increasing data (``yq`` inside ``[y0, yn]``).

    Each piece is monotone, so bisection on its parameter converges; 64 halvings take the
    parameter to 2**-64 of a piece, far below a raw count.
    """
    i = np.clip(np.searchsorted(y, yq, side="right") - 1, 0, len(y) - 2)
    lo = np.zeros_like(yq, dtype=np.float64)
    hi = np.ones_like(yq, dtype=np.float64)
    h = x[i + 1] - x[i]
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        below = pchip_eval(x, y, m, x[i] + mid * h) < yq
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return x[i] + 0.5 * (lo + hi) * h


# -- one sensor's table ---------------------------------------------------------------------


def order_issue(raw: np.ndarray, distance: np.ndarray, unit: str = "m") -> tuple[int, str] | None:
    """The first point (index, reason) breaking finite, strictly increasing raw and distance."""
    for k in range(len(raw)):
        if not (math.isfinite(raw[k]) and math.isfinite(distance[k])):
            return k, "raw and distance must be finite numbers"
        if not 0 <= raw[k] <= RAW_MAX:
            return k, f"raw {raw[k]:g} outside the 16-bit range 0..{RAW_MAX}"
        if k and raw[k] <= raw[k - 1]:
            return k, f"raw {raw[k]:g} is not above the previous point's {raw[k - 1]:g}"
        if k and distance[k] <= distance[k - 1]:
            u = f" {unit}" if unit else ""
            return k, (
                f"distance {distance[k]:g}{u} is not above the previous point's "
                f"{distance[k - 1]:g}{u}"
            )
    return None


@dataclass(frozen=True, eq=False)
class SensorCalibration:
    """One sensor's calibration points: ``raw`` (500 ns units) -> ``distance_m``, increasing.

    Also holds what the conversions need: the PCHIP knot slopes and the lookup table
    (``lut_raw``: entry positions, every 64 counts plus the calibration points; ``lut_m``:
    their ranges in m; ``lut_slope``: d range / d raw there, m per count; ``lut_block``: for
    each 32 us block ``raw // step`` counted from ``raw[0] // step``, its first entry).
    """

    name: str
    raw: np.ndarray
    distance_m: np.ndarray
    lut_step_raw: int = LUT_STEP_RAW
    slopes: np.ndarray = field(init=False, repr=False)
    lut_raw: np.ndarray = field(init=False, repr=False)
    lut_m: np.ndarray = field(init=False, repr=False)
    lut_slope: np.ndarray = field(init=False, repr=False)
    lut_block: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        raw = np.array(self.raw, dtype=np.float64).reshape(-1)
        dist = np.array(self.distance_m, dtype=np.float64).reshape(-1)
        if len(raw) != len(dist):
            raise ValueError(f"sensor {self.name}: {len(raw)} raw values, {len(dist)} distances")
        if len(raw) < 2:
            raise ValueError(f"sensor {self.name}: a table needs at least 2 points")
        issue = order_issue(raw, dist)
        if issue is not None:
            raise ValueError(f"sensor {self.name}: points[{issue[0]}]: {issue[1]}")
        if self.lut_step_raw < 1:
            raise ValueError("lut_step_raw must be a positive number of counts")
        raw.flags.writeable = dist.flags.writeable = False
        slopes = pchip_slopes(raw, dist)
        step = self.lut_step_raw
        inner = step * np.arange(math.floor(raw[0] / step) + 1, math.ceil(raw[-1] / step))
        # entries every `step` counts, plus the calibration points themselves, so that the
        # table's own raw values return the table's own distances exactly
        lut_raw = np.unique(np.concatenate((raw, inner[inner < raw[-1]])))
        first = math.floor(raw[0] / step)
        blocks = step * np.arange(first, math.floor(raw[-1] / step) + 1)
        # the entry at or below each block's start (block `first` starts before raw[0])
        lut_block = np.maximum(np.searchsorted(lut_raw, blocks, side="right") - 1, 0)
        for name, value in (
            ("raw", raw),
            ("distance_m", dist),
            ("slopes", slopes),
            ("lut_raw", lut_raw),
            ("lut_m", pchip_eval(raw, dist, slopes, lut_raw)),
            ("lut_slope", pchip_derivative(raw, dist, slopes, lut_raw)),
            ("lut_block", lut_block.astype(np.intp)),
        ):
            object.__setattr__(self, name, value)

    def interpolate(self, raw: np.ndarray) -> np.ndarray:
        """PCHIP range (m) of in-table raw readings."""
        return pchip_eval(self.raw, self.distance_m, self.slopes, raw)

    def lookup(self, raw: np.ndarray) -> np.ndarray:
        """LUT range (m) of in-table raw readings: ``raw // step`` picks the 32 us block and
        its first entry, a calibration point inside the block moves to the next entry, and
        the cubic Hermite through the two entries around ``raw`` (their ranges and slopes)
        gives the range."""
        block = np.floor(raw / self.lut_step_raw) - math.floor(self.raw[0] / self.lut_step_raw)
        block = np.clip(block, 0, len(self.lut_block) - 1).astype(np.intp)
        j = self.lut_block[block]
        last = len(self.lut_raw) - 2
        # at most a few calibration points fall inside one block: step past them
        while True:
            ahead = (j < last) & (self.lut_raw[np.minimum(j + 1, last + 1)] <= raw)
            if not ahead.any():
                break
            j = j + ahead
        j = np.minimum(j, last)
        x, y, m = self.lut_raw, self.lut_m, self.lut_slope
        return hermite(x[j], x[j + 1], y[j], y[j + 1], m[j], m[j + 1], raw)

    def range_to_raw(self, range_m: np.ndarray) -> np.ndarray:
        """Raw (fractional counts) whose PCHIP range is ``range_m`` (inside the table)."""
        return pchip_invert(self.raw, self.distance_m, self.slopes, range_m)


def _flag_outside(
    values: np.ndarray, low: float, high: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Status per value (below ``low``: too near; above ``high`` or NaN: beyond range)."""
    status = np.full(values.shape, STATUS_OK, dtype=np.uint8)
    status[values < low] = STATUS_TOO_NEAR
    status[~(values <= high) & ~(values < low)] = STATUS_BEYOND_RANGE
    inside = status == STATUS_OK
    return status, inside, np.full(values.shape, np.nan)


# -- the table of all sensors ---------------------------------------------------------------


class CalibrationTable:
    """Per-sensor calibration tables (any number of sensors; the thesis has eight).

    ``sensor`` arguments are a 0-based index, a name, or an integer array of indices
    broadcast against the readings (one scan of several sensors at once).
    """

    def __init__(self, sensors: Sequence[SensorCalibration]) -> None:
        if not sensors:
            raise ValueError("a calibration table needs at least one sensor")
        names = [s.name for s in sensors]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate sensor names: {dupes}")
        self.sensors: tuple[SensorCalibration, ...] = tuple(sensors)
        self._stacks: dict[str, tuple[np.ndarray, ...]] = {}  # see _stacked
        self._scalar: dict[str, list[_KnotTable] | None] = {}  # see _scalar_tables

    @classmethod
    def from_points(
        cls,
        points: dict[str, Sequence[tuple[float, float]]],
        lut_step_raw: int = LUT_STEP_RAW,
    ) -> CalibrationTable:
        """Build from ``{name: [(raw, distance_m), ...]}``, near to far."""
        rows = []
        for name, pts in points.items():
            arr = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
            rows.append(SensorCalibration(name, arr[:, 0], arr[:, 1], lut_step_raw))
        return cls(rows)

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.sensors]

    def __len__(self) -> int:
        return len(self.sensors)

    def __iter__(self) -> Iterator[SensorCalibration]:
        return iter(self.sensors)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CalibrationTable):
            return NotImplemented
        return len(self) == len(other) and all(
            a.name == b.name
            and np.array_equal(a.raw, b.raw)
            and np.array_equal(a.distance_m, b.distance_m)
            for a, b in zip(self.sensors, other.sensors, strict=True)
        )

    __hash__ = None  # type: ignore[assignment]

    def index(self, sensor: SensorKey) -> int:
        if isinstance(sensor, str):
            if sensor not in self.names:
                raise KeyError(f"no sensor {sensor!r}; sensors: {self.names}")
            return self.names.index(sensor)
        if not 0 <= int(sensor) < len(self):
            raise IndexError(f"sensor index {sensor} outside 0..{len(self) - 1}")
        return int(sensor)

    def sensor(self, sensor: SensorKey) -> SensorCalibration:
        return self.sensors[self.index(sensor)]

    def interpolate(
        self, sensor: SensorKey | np.ndarray, raw: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Raw (500 ns counts) -> (range_m float64, status uint8) by monotone cubic."""
        return self.convert(sensor, raw, "interpolate")

    def lookup_table(
        self, sensor: SensorKey | np.ndarray, raw: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Raw (500 ns counts) -> (range_m float64, status uint8) by the 32 us table."""
        return self.convert(sensor, raw, "lookup_table")

    def convert(
        self,
        sensor: SensorKey | np.ndarray,
        raw: np.ndarray | float,
        method: ConversionMethod = "lookup_table",
    ) -> tuple[np.ndarray, np.ndarray]:
        """Raw -> (range_m, status) with ``method``; out-of-table readings NaN and flagged."""
        if method not in ("lookup_table", "interpolate"):
            raise ValueError(f"unknown method {method!r}; valid: lookup_table, interpolate")
        values = np.asarray(raw, dtype=np.float64)

        def one(cal: SensorCalibration, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            status, inside, out = _flag_outside(v, cal.raw[0], cal.raw[-1])
            fn = cal.lookup if method == "lookup_table" else cal.interpolate
            out[inside] = fn(v[inside])
            return out, status

        return self._per_sensor(sensor, values, one)

    def convert_each(
        self, raw: np.ndarray, method: ConversionMethod = "lookup_table"
    ) -> tuple[np.ndarray, np.ndarray]:
        """One reading per sensor (``raw[i]`` of sensor ``i``, a whole scan) -> ``(range_m,
        status)`` in one pass of array operations: bit-identical to :meth:`convert` sensor
        by sensor (the same knot interval and the same cubic), without a numpy call per
        sensor."""
        if method not in ("lookup_table", "interpolate"):
            raise ValueError(f"unknown method {method!r}; valid: lookup_table, interpolate")
        v = np.asarray(raw, dtype=np.float64).reshape(-1)
        if len(v) != len(self.sensors):
            raise ValueError(f"need one reading per sensor ({len(self.sensors)}), got {len(v)}")
        scalar = self._scalar_tables(method)
        if scalar is not None:
            return _convert_scan(v.tolist(), scalar)
        x, y, m, n = self._stacked(method)
        rows = np.arange(len(v))
        status = np.full(len(v), STATUS_OK, dtype=np.uint8)
        status[v < x[:, 0]] = STATUS_TOO_NEAR
        status[~(v <= x[rows, n - 1]) & ~(v < x[:, 0])] = STATUS_BEYOND_RANGE
        j = np.clip((x <= v[:, None]).sum(axis=1) - 1, 0, n - 2)
        out = hermite(
            x[rows, j], x[rows, j + 1], y[rows, j], y[rows, j + 1], m[rows, j], m[rows, j + 1], v
        )
        out[status != STATUS_OK] = np.nan
        return out, status

    def _scalar_tables(self, method: ConversionMethod) -> list[_KnotTable] | None:
        """Every sensor's knots (raw), values (m) and slopes for ``method`` as float lists,
        for :func:`_convert_scan`; None if some sensor's knots are not sorted (then the
        array path's count of knots below a reading is not a bisection). Built once."""
        key = f"scalar/{method}"
        if key not in self._scalar:
            tables: list[_KnotTable] | None = []
            for c in self.sensors:
                tx, ty, tm = (
                    (c.lut_raw, c.lut_m, c.lut_slope) if method == "lookup_table"
                    else (c.raw, c.distance_m, c.slopes)
                )  # fmt: skip
                knots = [float(k) for k in tx]
                if any(b < a for a, b in zip(knots, knots[1:], strict=False)) or len(knots) < 2:
                    tables = None
                    break
                tables.append((knots, [float(k) for k in ty], [float(k) for k in tm]))
            self._scalar[key] = tables
        return self._scalar[key]

    def _stacked(self, method: ConversionMethod) -> tuple[np.ndarray, ...]:
        """Every sensor's knots (raw), values (m) and slopes for ``method``, padded to one
        width (``+inf`` raw past a sensor's last knot), and the knot counts; built once."""
        cache = self._stacks
        if method not in cache:
            tables = [
                (c.lut_raw, c.lut_m, c.lut_slope) if method == "lookup_table"
                else (c.raw, c.distance_m, c.slopes)
                for c in self.sensors
            ]  # fmt: skip
            n = np.array([len(t[0]) for t in tables])
            width = int(n.max())
            x = np.full((len(tables), width), np.inf)
            y, m = np.zeros_like(x), np.zeros_like(x)
            for i, (tx, ty, tm) in enumerate(tables):
                x[i, : n[i]], y[i, : n[i]], m[i, : n[i]] = tx, ty, tm
            cache[method] = (x, y, m, n)
        return cache[method]

    def range_to_raw(
        self, sensor: SensorKey | np.ndarray, range_m: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Range (m) -> (raw float64 in 500 ns counts, status) through the inverse PCHIP.

        For the device emulator. Ranges outside the table give NaN and a flag: nearer than
        the first point :data:`STATUS_TOO_NEAR`, farther than the last
        :data:`STATUS_BEYOND_RANGE` (no echo).
        """
        values = np.asarray(range_m, dtype=np.float64)

        def one(cal: SensorCalibration, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            status, inside, out = _flag_outside(v, cal.distance_m[0], cal.distance_m[-1])
            out[inside] = cal.range_to_raw(v[inside])
            return out, status

        return self._per_sensor(sensor, values, one)

    def _per_sensor(
        self, sensor: SensorKey | np.ndarray, values: np.ndarray, one: _OneSensor
    ) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(sensor, (str, int, np.integer)):
            return one(self.sensor(sensor), values)
        which = np.asarray(sensor)
        if not np.issubdtype(which.dtype, np.integer):
            raise TypeError("sensor must be an index, a name, or an integer index array")
        which, values = np.broadcast_arrays(which, values)
        out = np.full(values.shape, np.nan)
        status = np.zeros(values.shape, dtype=np.uint8)
        for k in np.unique(which):
            sel = which == k
            out[sel], status[sel] = one(self.sensor(int(k)), values[sel])
        return out, status


def default_calibration(lut_step_raw: int = LUT_STEP_RAW) -> CalibrationTable:
    """The thesis's table (fig. 3.21), sensors ``s1``..``s8``, distances in metres."""
    return CalibrationTable(
        [
            SensorCalibration(name, np.array(sensor_column(i)), np.array(DISTANCES_M), lut_step_raw)
            for i, name in enumerate(SENSOR_NAMES)
        ]
    )


# -- files: YAML and CSV --------------------------------------------------------------------

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)
DistanceUnit = Literal["m", "ft"]
_UNIT_M = {"m": 1.0, "ft": FOOT_M}


class CalibrationUnits(BaseModel):
    model_config = STRICT
    raw: Literal["500ns"] = Field("500ns", description="Raw pulse width unit: 500 ns counts.")
    distance: DistanceUnit = Field("m", description="Unit of the distances: m or ft.")


class SensorPointsConfig(BaseModel):
    model_config = STRICT
    name: str = Field(min_length=1, description="Sensor name, e.g. s1.")
    points: list[tuple[float, float]] = Field(
        min_length=2, description="(raw, distance) pairs, both strictly increasing."
    )

    @field_validator("points")
    @classmethod
    def _increasing(
        cls, points: list[tuple[float, float]], info: ValidationInfo
    ) -> list[tuple[float, float]]:
        arr = np.asarray(points, dtype=np.float64)
        issue = order_issue(arr[:, 0], arr[:, 1], "")
        if issue is not None:
            name = info.data.get("name", "?")
            raise ValueError(f"sensor {name}: points[{issue[0]}]: {issue[1]}")
        return points


class CalibrationFileConfig(BaseModel):
    """A calibration file: ``units`` (optional) and one entry per sensor, near to far."""

    model_config = STRICT
    units: CalibrationUnits = Field(
        default_factory=lambda: CalibrationUnits.model_validate({}),
        description="Units of raw and distance values (default 500ns, m).",
    )
    sensors: list[SensorPointsConfig] = Field(min_length=1, description="Per-sensor tables.")

    @model_validator(mode="after")
    def _unique_names(self) -> CalibrationFileConfig:
        names = [s.name for s in self.sensors]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate sensor names: {dupes}")
        return self


def load_calibration(path: str | Path, lut_step_raw: int = LUT_STEP_RAW) -> CalibrationTable:
    """Read a table from ``.yaml``/``.yml`` (located ``ConfigError``) or ``.csv``.

    CSV: a header ``distance_m,s1,...`` (or ``distance_ft,...``), then one row per distance
    with each sensor's raw reading; blank lines and ``#`` comment lines are skipped. Bad
    rows raise ``ValueError`` naming ``FILE:LINE``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        cfg = load(CalibrationFileConfig, path)
        scale = _UNIT_M[cfg.units.distance]
        return CalibrationTable(
            [
                SensorCalibration(
                    s.name,
                    np.array([p[0] for p in s.points]),
                    np.array([p[1] * scale for p in s.points]),
                    lut_step_raw,
                )
                for s in cfg.sensors
            ]
        )
    if suffix == ".csv":
        return _load_csv(path, lut_step_raw)
    raise ValueError(f"{path}: calibration files are .yaml, .yml or .csv")


def _load_csv(path: Path, lut_step_raw: int) -> CalibrationTable:
    lines = [
        (n, next(csv.reader([text])))
        for n, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if text.strip() and not text.lstrip().startswith("#")
    ]
    if not lines:
        raise ValueError(f"{path}:1: empty calibration CSV")
    head_line, header = lines[0]
    header = [h.strip() for h in header]
    unit = header[0].removeprefix("distance_")
    names = header[1:]
    if header[0] not in ("distance_m", "distance_ft") or not names or not all(names):
        raise ValueError(
            f"{path}:{head_line}: header must be distance_m or distance_ft, then sensor names"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"{path}:{head_line}: duplicate sensor names in the header")
    rows = []
    for n, cells in lines[1:]:
        if len(cells) != len(header):
            raise ValueError(f"{path}:{n}: {len(cells)} values, the header has {len(header)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise ValueError(f"{path}:{n}: not a number in {','.join(cells)!r}") from None
    if len(rows) < 2:
        raise ValueError(f"{path}:{head_line}: a table needs at least 2 rows")
    data = np.array(rows)
    line_of = [n for n, _ in lines[1:]]
    sensors = []
    for col, name in enumerate(names, 1):
        issue = order_issue(data[:, col], data[:, 0], unit)
        if issue is not None:
            raise ValueError(f"{path}:{line_of[issue[0]]}: sensor {name}: {issue[1]}")
        dist = data[:, 0] * _UNIT_M[unit]
        sensors.append(SensorCalibration(name, data[:, col], dist, lut_step_raw))
    return CalibrationTable(sensors)


def save_calibration(
    table: CalibrationTable, path: str | Path, distance_unit: DistanceUnit = "m"
) -> None:
    """Write ``table`` as YAML or CSV (by suffix), distances in ``distance_unit``.

    Feet are written to 12 significant digits so that a table defined in feet (fig. 3.21)
    reads back bit-identical; metres are written exactly (shortest round-trip repr). CSV
    needs one distance column shared by all sensors.
    """
    path = Path(path)
    scale = _UNIT_M[distance_unit]

    def dist(d: float) -> str:
        return _fmt(float(f"{d / scale:.12g}") if distance_unit == "ft" else d)

    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        out = [
            "# IR rangefinder calibration (thesis 3.4.4): raw pulse width -> distance.",
            f"units: {{raw: 500ns, distance: {distance_unit}}}",
            "sensors:",
        ]
        for s in table:
            out += [f"  - name: {json.dumps(s.name)}", "    points:"]
            pairs = zip(s.raw, s.distance_m, strict=True)
            out += [f"      - [{_fmt(r)}, {dist(d)}]" for r, d in pairs]
    elif suffix == ".csv":
        first = table.sensors[0].distance_m
        if any(not np.array_equal(s.distance_m, first) for s in table):
            raise ValueError("CSV needs the same distances for every sensor; write YAML instead")
        if any("," in n or '"' in n for n in table.names):
            raise ValueError("CSV sensor names cannot contain ',' or '\"'; write YAML instead")
        out = [",".join([f"distance_{distance_unit}", *table.names])]
        for k, d in enumerate(first):
            out.append(",".join([dist(d), *(_fmt(s.raw[k]) for s in table)]))
    else:
        raise ValueError(f"{path}: calibration files are .yaml, .yml or .csv")
    path.write_text("\n".join(out) + "\n", encoding="utf-8")


def _fmt(x: float) -> str:
    """Shortest exact text for ``x`` that YAML 1.1 and CSV both read back as the same number."""
    x = float(x)
    if x.is_integer() and abs(x) < 2**53:
        return str(int(x))
    text = repr(x)
    if "e" in text:  # YAML 1.1 floats need a dot and a signed exponent
        mantissa, exponent = text.split("e")
        mantissa += "" if "." in mantissa else ".0"
        text = f"{mantissa}e{'' if exponent[0] in '+-' else '+'}{exponent}"
    return text
