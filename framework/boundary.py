"""The boundary between a logical sensor and the blackboard (issue 8 items 1, 3 and 4).

Everything a sensor's ``poll`` or ``consume`` returns passes :meth:`Boundary.admit` before
the blackboard or the pose track sees it. Each item is counted as *produced* under the
sensor's name (:mod:`framework.accounting`), then, first match wins:

- ``invalid_observation`` (wrong type or shape, rejected with the sensor's name): the return
  value is not a list or tuple (counted as one item); an item is not a ``(str, Observation)``
  pair; the observation's ``source`` is not the sensor's name; an observation of another
  class on one of the framework's own topics (``range``: ``RangeObservation``, ``pose``:
  ``PoseObservation``, ``raw``: ``RawReading``); a ``RangeObservation`` whose arrays are not
  ``origins_m (n, 2)``, ``angles_rad``, ``ranges_m``, ``valid`` ``(n,)``, the first three
  numbers (integer or float) and ``valid`` boolean; a ``RawReading`` whose ``values`` are
  not a 1-D array of numbers (or booleans); a ``PoseObservation`` whose covariance is not
  ``None`` or 3x3.
- ``invalid_value``: the stamp is not an integer (a float, a bool); a pose or a pose
  covariance that is not finite.

Time rules (stamps are integer ns of the run's clock; ``now`` is the clock's current tick):

- ``zero_stamp``: a negative stamp, or a stamp of 0 from a source that already posted a later
  one (a device or driver that lost its time base). A first stamp of 0 is a normal first
  sample (phase 0).
- ``future_stamp``: a stamp more than ``future_tolerance_ns`` after ``now``: it would hold
  back the blackboard's buffer and, as a pose, make every later pose out of order.
- backwards (older than the source's previous stamp on the topic) and repeated (equal) stamps
  are counted in :attr:`Boundary.time_faults` and passed on: the blackboard re-orders them
  within its latency window, or drops them as ``late`` / ``duplicate``; the pose track drops
  them as ``out_of_order`` / ``duplicate``. Either way the grid sees views in stamp order.

Every rejection is counted each time and reported once per (sensor, reason) as an event.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from framework.accounting import Ledger
from framework.blackboard import DropCounter
from framework.observations import Observation, PoseObservation, RangeObservation, RawReading
from framework.sensors import TOPIC_POSE, TOPIC_RANGE, TOPIC_RAW

Posting = tuple[str, Observation]
TOPIC_CLASSES: dict[str, type[Observation]] = {
    TOPIC_RANGE: RangeObservation,
    TOPIC_POSE: PoseObservation,
    TOPIC_RAW: RawReading,
}
"""The class an observation on each of the framework's own topics must have."""
_NUMBERS = "iuf"  # numpy dtype kinds of integers and floats
Report = Callable[[str, str, str], None]  # (level, sensor, message)


def _shape_error(obs: Observation) -> str | None:
    """Why ``obs`` has the wrong type or shape for its class, or None."""
    if isinstance(obs, RangeObservation):
        arrays = (obs.origins_m, obs.angles_rad, obs.ranges_m, obs.valid)
        if not all(isinstance(a, np.ndarray) for a in arrays):
            return "range view arrays must be numpy arrays"
        n = obs.ranges_m.shape[0] if obs.ranges_m.ndim == 1 else -1
        if (
            n < 0
            or obs.origins_m.shape != (n, 2)
            or obs.angles_rad.shape != (n,)
            or obs.valid.shape != (n,)
        ):
            return (
                f"range view shapes origins {obs.origins_m.shape}, angles "
                f"{obs.angles_rad.shape}, ranges {obs.ranges_m.shape}, valid {obs.valid.shape}"
                " (need (n, 2), (n,), (n,), (n,))"
            )
        if obs.valid.dtype != np.bool_:
            return f"valid must be boolean, got {obs.valid.dtype}"
        for name, a in (("origins_m", obs.origins_m), ("angles_rad", obs.angles_rad),
                        ("ranges_m", obs.ranges_m)):  # fmt: skip
            if a.dtype.kind not in _NUMBERS:
                return f"{name} must hold numbers, got dtype {a.dtype}"
    elif isinstance(obs, RawReading):
        if not isinstance(obs.values, np.ndarray) or obs.values.ndim != 1:
            return "raw values must be a 1-D numpy array"
        if obs.values.dtype.kind not in "b" + _NUMBERS:
            return f"raw values must be numbers, got dtype {obs.values.dtype}"
    elif isinstance(obs, PoseObservation):
        cov = obs.covariance
        if cov is not None and np.shape(cov) != (3, 3):
            return f"pose covariance must be 3x3, got shape {np.shape(cov)}"
    return None


def _all_finite(a: Any) -> bool:
    """Whether every element of ``a`` (an array or array-like) is finite. A small float
    array (a pose covariance, once per pose) is checked as Python floats: a third of the
    time of the numpy reduction, same answer."""
    if isinstance(a, np.ndarray) and a.dtype.kind == "f" and a.size <= 16:
        return all(map(math.isfinite, a.ravel().tolist()))
    return bool(np.all(np.isfinite(a)))


def _value_error(obs: Observation) -> str | None:
    stamp = obs.stamp_ns
    if isinstance(stamp, bool) or not isinstance(stamp, int | np.integer):
        return f"stamp must be integer ns, got {type(stamp).__name__} {stamp!r}"
    if isinstance(obs, PoseObservation):
        p = obs.pose
        if not (math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(p.theta)):
            return f"pose is not finite: {p}"
        if obs.covariance is not None and not _all_finite(obs.covariance):
            return "pose covariance is not finite"
    return None


class Boundary:
    """Admits sensors' postings (module docstring); counts into ``ledger`` and ``drops``."""

    def __init__(
        self, ledger: Ledger, drops: DropCounter, report: Report, future_tolerance_ns: int = 0
    ) -> None:
        self.ledger = ledger
        self.drops = drops
        self.report = report
        self.future_tolerance_ns = int(future_tolerance_ns)
        self.time_faults: dict[str, dict[str, int]] = {}
        self._last: dict[tuple[str, str], int] = {}  # (source, topic) -> previous stamp
        self._newest: dict[str, int] = {}  # source -> newest stamp admitted
        self._reported: set[tuple[str, str]] = set()

    def _reject(self, sensor: str, reason: str, why: str) -> None:
        self.drops.add(sensor, reason)
        if reason.endswith("_stamp"):
            self.count_time_fault(sensor, reason)
        if (sensor, reason) not in self._reported:
            self._reported.add((sensor, reason))
            self.report("WARN", sensor, f"sensor {sensor!r}: {reason} rejected ({why})")

    def count_time_fault(self, source: str, kind: str) -> None:
        per = self.time_faults.setdefault(source, {})
        per[kind] = per.get(kind, 0) + 1

    def admit(self, sensor: str, result: Any, now_ns: int) -> list[Posting]:
        """The postings of ``result`` (what ``sensor`` returned) that may go on."""
        if result.__class__ is not list and not isinstance(result, list | tuple):
            self.ledger.produce(sensor)
            self._reject(
                sensor, "invalid_observation",
                f"returned {type(result).__name__}, not a list of (topic, observation)",
            )  # fmt: skip
            return []
        out: list[Posting] = []
        for item in result:
            self.ledger.produce(sensor)
            why = self._item_error(sensor, item)
            if why is not None:
                self._reject(sensor, why[0], why[1])
                continue
            topic, obs = item
            stamp = int(obs.stamp_ns)
            newest = self._newest.get(sensor)
            if stamp < 0 or (stamp == 0 and newest is not None and newest > 0):
                self._reject(sensor, "zero_stamp", f"stamp {stamp} ns after {newest} ns")
                continue
            if stamp > now_ns + self.future_tolerance_ns:
                self._reject(sensor, "future_stamp", f"stamp {stamp} ns at clock {now_ns} ns")
                continue
            key = (sensor, topic)
            last = self._last.get(key)
            if last is not None and stamp <= last:
                self.count_time_fault(sensor, "backwards" if stamp < last else "repeated")
            self._last[key] = stamp if last is None else max(stamp, last)
            if newest is None or stamp > newest:
                self._newest[sensor] = stamp
            out.append(item)
        return out

    @staticmethod
    def _item_error(sensor: str, item: Any) -> tuple[str, str] | None:
        if not (isinstance(item, tuple) and len(item) == 2):
            return "invalid_observation", f"item {type(item).__name__} is not (topic, obs)"
        topic, obs = item
        if not isinstance(topic, str) or not isinstance(obs, Observation):
            return "invalid_observation", (
                f"item ({type(topic).__name__}, {type(obs).__name__}) is not (str, Observation)"
            )
        if obs.source != sensor:
            return "invalid_observation", f"observation's source is {obs.source!r}"
        wanted = TOPIC_CLASSES.get(topic)
        if wanted is not None and not isinstance(obs, wanted):
            return "invalid_observation", (
                f"a {type(obs).__name__} on topic {topic!r}, which takes {wanted.__name__}"
            )
        why = _value_error(obs)
        if why is not None:
            return "invalid_value", why
        why = _shape_error(obs)
        return None if why is None else ("invalid_observation", why)
