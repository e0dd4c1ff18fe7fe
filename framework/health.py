"""Sensor health and plugin faults (issue 8 items 2 and 4): what the runner does when a
sensor goes quiet, repeats itself, raises, or takes too long. Each sensor's limits are in
its config's ``health`` section (:class:`framework.sensors.SensorHealthConfig`).

Staleness (after nav2's "sensor not current"): a sensor's *expected period* is its
``health.expected_period_s``, else its ``period_s`` (a consumer without either is not
watched). At every tick, a sensor whose newest admitted stamp (or, before its first, its
phase) is more than ``stale_after_periods`` expected periods behind the clock is marked
**stale**: an event names it and the age of its newest data. While stale, its range views are
left out of the fusion (dropped as ``stale_sensor``); it is **restored** (event again, with
the outage) by the ``restore_after``-th fresh observation (one whose stamp is within the
limit). With ``restore_after: 1`` the first fresh view is fused; with more, the views before
are dropped, for a sensor that must prove itself after an outage.

Stuck: a raw channel whose value stays exactly the same for ``stuck_scans`` raw readings
taken while the vehicle moves (speed above :data:`MOVING_SPEED_M_S`) is flagged (an event,
counted per sensor); only channels that have changed at least once are watched (status words
and constant frame fields are not readings). Flagging does not remove the sensor.

Faults: a ``poll`` or ``consume`` that raises is contained: the first failure of a sensor is
reported with its name, kind, module and traceback; every failure is counted; after
``max_failures`` in a row the sensor is **disabled** (no longer polled, nor given topics) and
the rest of the run goes on. Budget: every poll is timed (``LogicalSensor.poll_cost_ns`` when
the sensor measures itself, else the policy's timer around the call); a poll over
``poll_budget_s`` (default: its period) is counted, and after ``max_over_budget`` in a row the
sensor is disabled, so a slow sensor costs the others at most that many budgets. The budget
is enforced on host-timed polls only in wall-clock runs (``FaultPolicy.wall_budget``): in a
simulated run a slow poll stalls no one's simulated time, and enforcing the host's timing
would make the run depend on the machine's load; there the longest poll is reported
(``max_poll_ms``) and only self-reported costs are held to the budget. In a wall-clock run
each watched poll runs on the sensor's own worker thread and the loop waits for it at most
its budget (``HealthMonitor._poll_within_budget``): a poll that hangs costs the others one
budget, not the hang.
"""

from __future__ import annotations

import os
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from framework.observations import seconds_to_ns
from framework.sensors import LogicalSensor

MOVING_SPEED_M_S = 0.01


@dataclass
class FaultPolicy:
    """Run-wide settings of the runner's checks (per-sensor ones are in ``health``)."""

    future_tolerance_ns: int = 0  # stamps may lead the clock by this much (boundary.py)
    # an accounting imbalance raises; default: env GRIDFUSE_STRICT_ACCOUNTING=1 (the tests)
    strict_accounting: bool = field(
        default_factory=lambda: os.environ.get("GRIDFUSE_STRICT_ACCOUNTING") == "1"
    )
    timer: Callable[[], int] = time.perf_counter_ns  # clock of the poll budget, ns
    # enforce the budget on polls timed by ``timer`` (the host's time); None: only when the
    # run is paced by the wall clock. A simulated run stays deterministic: its polls are timed
    # and reported, and only sensors that report their own cost are held to the budget.
    wall_budget: bool | None = None


@dataclass
class Event:
    stamp_ns: int
    level: str  # INFO / WARN / ERROR
    kind: str  # stale, restored, stuck, error, over_budget, disabled, rejected, clock_jump
    sensor: str
    message: str
    detail: str = ""  # a traceback

    def as_dict(self) -> dict[str, Any]:
        return {
            "stamp_ns": self.stamp_ns, "level": self.level, "kind": self.kind,
            "sensor": self.sensor, "message": self.message, "detail": self.detail,
        }  # fmt: skip


@dataclass
class SensorHealth:
    """One sensor's state and counts."""

    sensor: LogicalSensor
    expected_ns: int | None
    budget_ns: int | None
    newest_ns: int | None = None
    stale_since_ns: int | None = None
    fresh: int = 0
    failures_in_row: int = 0
    over_in_row: int = 0
    disabled: str | None = None
    counts: dict[str, int] = field(default_factory=dict)
    raw_last: np.ndarray | None = None
    raw_changed: np.ndarray | None = None
    raw_run: np.ndarray | None = None
    stuck_flagged: bool = False
    max_poll_ns: int = 0
    worker: ThreadPoolExecutor | None = None  # wall-clock budgets: the poll's own thread
    pending: Future | None = None  # a poll still running past its budget

    def count(self, what: str) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1


class HealthMonitor:
    """Calls sensors on the runner's behalf and watches them (module docstring)."""

    def __init__(self, sensors: list[LogicalSensor], policy: FaultPolicy) -> None:
        self.policy = policy
        self.events: list[Event] = []
        self._new: list[Event] = []
        self.sensors: dict[str, SensorHealth] = {}
        for s in sensors:
            h = s.config.health
            expected = h.expected_period_s if h.expected_period_s is not None else s.config.period_s
            budget = h.poll_budget_s if h.poll_budget_s is not None else s.config.period_s
            self.sensors[s.name] = SensorHealth(
                s,
                None if expected is None else seconds_to_ns(expected),
                None if budget is None else seconds_to_ns(budget),
            )

    # -- events -----------------------------------------------------------------------------
    def emit(
        self, stamp_ns: int, level: str, kind: str, sensor: str, msg: str, detail: str = ""
    ) -> None:  # noqa: E501
        ev = Event(stamp_ns, level, kind, sensor, msg, detail)
        self.events.append(ev)
        self._new.append(ev)

    def take_new(self) -> list[Event]:
        """Events since the last call (for the recording's event log)."""
        new, self._new = self._new, []
        return new

    def _describe(self, s: LogicalSensor) -> str:
        return f"sensor {s.name!r} (kind {getattr(s, 'kind', '?')}, {type(s).__module__})"

    # -- calls ------------------------------------------------------------------------------
    def enabled(self, name: str) -> bool:
        h = self.sensors.get(name)
        return h is None or h.disabled is None

    def poll(self, sensor: LogicalSensor, stamp_ns: int) -> Any:
        """``sensor.poll(stamp_ns)``, contained and timed; ``[]`` if it raised. In a run that
        enforces host-timed budgets (wall clock), the poll runs on the sensor's own worker
        thread and the loop waits for it at most its budget (:meth:`_poll_within_budget`)."""
        h = self.sensors[sensor.name]
        if self.policy.wall_budget and h.budget_ns is not None:
            return self._poll_within_budget(h, sensor, stamp_ns)
        timer = self.policy.timer
        t0 = timer()
        try:
            result = sensor.poll(stamp_ns)
        except Exception as exc:  # noqa: BLE001 - a plugin's failure is the plugin's
            self._failed(h, stamp_ns, "poll", exc)
            return []
        cost = sensor.poll_cost_ns()
        enforce = True
        if cost is None:
            cost, enforce = timer() - t0, bool(self.policy.wall_budget)
        h.failures_in_row = 0
        h.max_poll_ns = max(h.max_poll_ns, int(cost))
        if enforce:
            self._budget(h, stamp_ns, int(cost))
        return result

    def _poll_within_budget(self, h: SensorHealth, sensor: LogicalSensor, stamp_ns: int) -> Any:
        """The poll on the sensor's worker thread, waited for at most ``budget``: a poll that
        takes longer is counted over budget and left to finish on its own while the loop
        goes on; until it has, the sensor's later polls are skipped (counted ``busy``), and
        what the late poll returns is dropped (counted ``late_poll``: its stamp is past).
        After ``max_over_budget`` in a row the sensor is disabled, as for a timed poll. So
        a slow sensor holds the others up by its budget at the most, once per poll."""
        if h.pending is not None:
            if not h.pending.done():
                h.count("busy")
                return []
            late, h.pending = h.pending, None
            if late.exception() is None:
                h.count("late_poll")
        if h.worker is None:
            h.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"poll-{h.sensor.name}")
        t0 = self.policy.timer()
        future = h.worker.submit(sensor.poll, stamp_ns)
        try:
            result = future.result(timeout=h.budget_ns * 1e-9)  # type: ignore[operator]
        except FutureTimeout:
            h.pending = future
            h.max_poll_ns = max(h.max_poll_ns, int(h.budget_ns))  # type: ignore[arg-type]
            self._budget(h, stamp_ns, int(h.budget_ns) + 1)  # type: ignore[arg-type]
            return []
        except Exception as exc:  # noqa: BLE001 - a plugin's failure is the plugin's
            self._failed(h, stamp_ns, "poll", exc)
            return []
        reported = sensor.poll_cost_ns()
        cost = self.policy.timer() - t0 if reported is None else reported
        h.failures_in_row = 0
        h.max_poll_ns = max(h.max_poll_ns, int(cost))
        self._budget(h, stamp_ns, int(cost))
        return result

    def shutdown(self) -> None:
        """Stop the poll workers (a poll still running is left to end on its own)."""
        for h in self.sensors.values():
            if h.worker is not None:
                h.worker.shutdown(wait=False, cancel_futures=True)
                h.worker = None

    def consume(self, sensor: LogicalSensor, topic: str, obs: Any, stamp_ns: int) -> Any:
        """``sensor.consume(topic, obs)``, contained; ``[]`` if it raised."""
        h = self.sensors[sensor.name]
        try:
            result = sensor.consume(topic, obs)
        except Exception as exc:  # noqa: BLE001
            self._failed(h, stamp_ns, "consume", exc)
            return []
        h.failures_in_row = 0
        return result

    def call_quietly(
        self, sensor: LogicalSensor, what: str, fn: Callable[[], Any], stamp_ns: int
    ) -> Any:  # noqa: E501
        """A lifecycle call (``close``, ``counters``) contained: reported, counted, None."""
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001
            self._failed(self.sensors[sensor.name], stamp_ns, what, exc, disable=False)
            return None

    def _failed(
        self, h: SensorHealth, stamp_ns: int, what: str, exc: Exception, disable: bool = True
    ) -> None:  # noqa: E501
        h.count("errors")
        h.failures_in_row += 1
        s = h.sensor
        if h.counts["errors"] == 1:
            tb = "".join(traceback.format_exception(exc))
            self.emit(
                stamp_ns, "ERROR", "error", s.name,
                f"{self._describe(s)}: {what} raised {type(exc).__name__}: {exc}", tb,
            )  # fmt: skip
        if disable and h.failures_in_row >= s.config.health.max_failures:
            self._disable(h, stamp_ns, f"{h.failures_in_row} failures in a row")

    def _budget(self, h: SensorHealth, stamp_ns: int, cost_ns: int) -> None:
        if h.budget_ns is None or cost_ns <= h.budget_ns:
            h.over_in_row = 0
            return
        h.count("over_budget")
        h.over_in_row += 1
        s = h.sensor
        if h.counts["over_budget"] == 1:
            self.emit(
                stamp_ns, "WARN", "over_budget", s.name,
                f"{self._describe(s)}: poll took {cost_ns * 1e-6:.3f} ms, budget "
                f"{h.budget_ns * 1e-6:.3f} ms",
            )  # fmt: skip
        if h.over_in_row >= s.config.health.max_over_budget:
            self._disable(h, stamp_ns, f"{h.over_in_row} polls over budget in a row")

    def _disable(self, h: SensorHealth, stamp_ns: int, why: str) -> None:
        h.disabled = why
        h.count("disabled")
        self.emit(
            stamp_ns,
            "ERROR",
            "disabled",
            h.sensor.name,
            f"{self._describe(h.sensor)} disabled: {why}",
        )  # noqa: E501

    # -- staleness --------------------------------------------------------------------------
    def _limit(self, h: SensorHealth) -> int | None:
        if h.expected_ns is None:
            return None
        return int(h.expected_ns * h.sensor.config.health.stale_after_periods)

    def observed(self, name: str, stamp_ns: int, now_ns: int) -> None:
        """``name`` posted an admitted observation stamped ``stamp_ns``."""
        h = self.sensors.get(name)
        if h is None:
            return
        is_new = h.newest_ns is None or stamp_ns > h.newest_ns
        if is_new:
            h.newest_ns = stamp_ns
        if h.stale_since_ns is None or not is_new:
            return  # a scan's raw reading and view count once, by their stamp
        limit = self._limit(h)
        if limit is not None and now_ns - stamp_ns <= limit:
            h.fresh += 1
            if h.fresh >= h.sensor.config.health.restore_after:
                out = (now_ns - h.stale_since_ns) * 1e-9
                h.stale_since_ns, h.fresh = None, 0
                h.count("restored")
                self.emit(
                    now_ns,
                    "INFO",
                    "restored",
                    name,
                    f"sensor {name!r} restored after {out:.3f} s stale",
                )  # noqa: E501

    def check(self, now_ns: int) -> None:
        """Mark the sensors whose newest data is too old as stale (once per outage)."""
        for name, h in self.sensors.items():
            limit = self._limit(h)
            if limit is None or h.stale_since_ns is not None or h.disabled is not None:
                continue
            ref = h.newest_ns if h.newest_ns is not None else h.sensor.phase_ns
            age = now_ns - ref
            if age > limit:
                h.stale_since_ns, h.fresh = now_ns, 0
                h.count("stale")
                self.emit(
                    now_ns, "WARN", "stale", name,
                    f"sensor {name!r} stale: newest data {age * 1e-9:.3f} s old (expected "
                    f"every {h.expected_ns * 1e-9:.3f} s)",  # type: ignore[operator]
                )  # fmt: skip

    def is_stale(self, name: str) -> bool:
        h = self.sensors.get(name)
        return h is not None and h.stale_since_ns is not None

    # -- stuck ------------------------------------------------------------------------------
    def raw(self, name: str, values: np.ndarray, moving: bool, stamp_ns: int) -> None:
        """A raw reading of ``name``; flags channels stuck while ``moving``."""
        h = self.sensors.get(name)
        k = None if h is None else h.sensor.config.health.stuck_scans
        if h is None or k is None:
            return
        v = np.asarray(values, dtype=np.float64).reshape(-1)[h.sensor.raw_readings]
        if h.raw_last is None or h.raw_last.shape != v.shape:
            h.raw_last, h.raw_changed = v.copy(), np.zeros(v.shape, bool)
            h.raw_run = np.zeros(v.shape, np.int64)
            return
        assert h.raw_changed is not None and h.raw_run is not None
        same = v == h.raw_last
        h.raw_changed |= ~same
        h.raw_run[~same] = 0
        if moving:
            h.raw_run[same] += 1
        h.raw_last = v.copy()
        stuck = h.raw_changed & (h.raw_run >= k - 1)
        if stuck.any() and not h.stuck_flagged:
            h.stuck_flagged = True
            h.count("stuck")
            ch = np.flatnonzero(stuck).tolist()
            self.emit(
                stamp_ns, "WARN", "stuck", name,
                f"sensor {name!r} stuck: raw channel(s) {ch} unchanged for {k} scans while "
                "the vehicle moves",
            )  # fmt: skip
        elif not stuck.any():
            h.stuck_flagged = False

    def as_dict(self) -> dict[str, Any]:
        return {
            "sensors": {
                n: {
                    **h.counts,
                    "disabled": h.disabled,
                    "stale": h.stale_since_ns is not None,
                    "max_poll_ms": h.max_poll_ns * 1e-6,
                }
                for n, h in self.sensors.items()
            },
            "events": [e.as_dict() for e in self.events],
        }
