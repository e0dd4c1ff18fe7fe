"""The encoder feed path as it was before issue 4's speed work (commit 02609a1), kept as the
peer that :mod:`bench_odometry` times in the same process, so its ratio does not depend on how
loaded the machine is. Not used by gridfuse itself.

Only the per-observation hot paths are kept, verbatim in logic: the blackboard's ``post`` and
``release`` (a heap per topic, sets and a deque for duplicates, a sort per release), the pose
track's ``add``, ``at`` and ``covariance_at`` (numpy checks and arithmetic on 3x3 arrays), and
the odometry's wheel sample (a kernel returning a new covariance array, the frozen
dataclasses' own constructors). The odometry's step itself is the current
:func:`plugins.encoders.odometry._step` (the same arithmetic), wrapped to return what the old
kernel returned.
"""

from __future__ import annotations

import bisect
import heapq
import math
import operator
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from framework.blackboard import DropCounter, DropReason
from framework.geometry import Pose2D, interpolate_pose
from framework.observations import Observation, PoseObservation
from framework.pose_track import PoseTrack, PoseUnavailable
from framework.sensors import TOPIC_POSE, Posting, SensorContext
from plugins.encoders.observations import EncoderCounts
from plugins.encoders.odometry import _HALF, _MASK, OdometryConfig, OdometrySensor, _read, _step


@dataclass(slots=True)
class _Topic:
    watermark_ns: int | None
    dedup_window: int
    heap: list[tuple[int, int, Observation]] = field(default_factory=list)
    pending_keys: set[tuple[str, int]] = field(default_factory=set)
    released_keys: set[tuple[str, int]] = field(default_factory=set)
    released_order: deque[tuple[str, int]] = field(default_factory=deque)
    newest_ns: int | None = None

    def remember_released(self, key: tuple[str, int]) -> None:
        self.pending_keys.discard(key)
        self.released_keys.add(key)
        self.released_order.append(key)
        if len(self.released_order) > self.dedup_window:
            self.released_keys.discard(self.released_order.popleft())


class BaselineBlackboard:
    """The old :class:`framework.blackboard.Blackboard` (``add_topic``, ``post``, ``release``)."""

    def __init__(self, *, max_buffer: int = 10_000, dedup_window: int = 4096) -> None:
        self.max_buffer, self.dedup_window = max_buffer, dedup_window
        self.drops = DropCounter()
        self.counts: dict[str, int] = {}
        self.reordered = self.released = self._seq = 0
        self._topics: dict[str, _Topic] = {}
        self._watermark_ns: int | None = None

    def add_topic(self, topic: str) -> None:
        if topic not in self._topics:
            self._topics[topic] = _Topic(self._watermark_ns, self.dedup_window)

    def post(self, topic: str, obs: Observation) -> bool:
        stamp = operator.index(obs.stamp_ns)
        source = obs.source
        counts = self.counts
        counts[source] = counts.get(source, 0) + 1
        t = self._topics.get(topic)
        key = (source, stamp)
        if t is None:
            reason: DropReason | None = DropReason.UNKNOWN_TOPIC
        elif key in t.pending_keys or key in t.released_keys:
            reason = DropReason.DUPLICATE
        elif t.watermark_ns is not None and stamp < t.watermark_ns:
            reason = DropReason.LATE
        elif len(t.heap) >= self.max_buffer:
            reason = DropReason.OVERFLOW
        else:
            reason = None
        if reason is not None:
            self.drops.add(source, reason)
            return False
        assert t is not None
        if t.newest_ns is not None and stamp < t.newest_ns:
            self.reordered += 1
        else:
            t.newest_ns = stamp
        heapq.heappush(t.heap, (stamp, self._seq, obs))
        t.pending_keys.add(key)
        self._seq += 1
        return True

    def release(self, watermark_ns: int) -> list[tuple[str, Observation]]:
        w = operator.index(watermark_ns)
        if self._watermark_ns is not None and w < self._watermark_ns:
            w = self._watermark_ns
        self._watermark_ns = w
        out: list[tuple[int, str, int, Observation]] = []
        pop = heapq.heappop
        for name, t in self._topics.items():
            if t.watermark_ns is None or w > t.watermark_ns:
                t.watermark_ns = w
            heap = t.heap
            while heap and heap[0][0] <= w:
                stamp, seq, obs = pop(heap)
                t.remember_released((obs.source, stamp))
                out.append((stamp, name, seq, obs))
        if len(out) > 1:
            out.sort()
        self.released += len(out)
        return [(name, obs) for _, name, _, obs in out]


class BaselinePoseTrack(PoseTrack):
    """:class:`framework.pose_track.PoseTrack` with the old ``add``, ``at``, ``covariance_at``."""

    def add(self, stamp_ns: int, pose: Pose2D, covariance: np.ndarray | None = None) -> bool:
        stamp = operator.index(stamp_ns)
        x, y, th = float(pose.x), float(pose.y), float(pose.theta)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise ValueError(f"pose at stamp {stamp} ns is not finite: {pose}")
        cov = None
        if covariance is not None:
            cov = np.asarray(covariance, dtype=np.float64)
            if cov.shape != (3, 3) or not np.isfinite(cov).all():
                raise ValueError(f"covariance must be a finite 3x3 array, got shape {cov.shape}")
        if self._last is not None and stamp <= self._last:
            reason = "duplicate" if stamp == self._last else "out_of_order"
            self.rejected[reason] += 1
            return False
        if len(self) == self.max_samples:
            self._lo += 1
            self.evicted += 1
            if self._lo > self.max_samples:
                self._compact()
        self._t.append(stamp)
        self._p.append(pose if type(pose) is Pose2D else Pose2D(x, y, th))
        self._cov.append(cov)
        self._last = stamp
        return True

    def _locate(self, stamp: int) -> tuple[int, int, float]:
        if not self.covers(stamp):
            raise PoseUnavailable(stamp, self.interval, self.max_extrapolation_ns)
        t, lo, hi = self._t, self._lo, len(self._t)
        k = bisect.bisect_left(t, stamp, lo, hi)
        if k < hi and t[k] == stamp:
            return k, k, 0.0
        if k == lo:
            return lo, lo, 0.0
        if k == hi:
            return hi - 1, hi - 1, 0.0
        ta, tb = t[k - 1], t[k]
        return k - 1, k, (stamp - ta) / (tb - ta)

    def at(self, stamp_ns: int) -> Pose2D:
        a, b, w = self._locate(operator.index(stamp_ns))
        if a == b:
            return self._p[a]
        return interpolate_pose(self._p[a], self._p[b], w)

    def covariance_at(self, stamp_ns: int) -> np.ndarray | None:
        a, b, w = self._locate(operator.index(stamp_ns))
        ca, cb = self._cov[a], self._cov[b]
        if ca is None or cb is None:
            return None
        if a == b:
            return ca.copy()
        return (1.0 - w) * ca + w * cb


@njit(cache=True)
def _old_step(  # type: ignore[no-untyped-def]
    s, ds, delta, wheelbase_m, var_walk, var_q, var_eps, var_delta, new_reading
):
    """The old kernel's interface: step in place, return the pose and a new 3x3 array."""
    _step(s, ds, delta, wheelbase_m, var_walk, var_q, var_eps, var_delta, new_reading)
    return _read(s)


class BaselineOdometrySensor(OdometrySensor):
    """:class:`plugins.encoders.odometry.OdometrySensor` with the old wheel-sample path."""

    def __init__(self, config: OdometryConfig, context: SensorContext) -> None:
        super().__init__(config, context)
        self._L = config.wheelbase_m
        self._var_eps = config.slip_sigma**2
        self._k_d = config.slip_walk_sigma_m**2
        self._offset = config.rear_axle_offset_m

    def _wheel(self, obs: EncoderCounts) -> list[Posting]:
        if obs.source != self._wheel_src:
            if self._wheel_src is not None:
                self._ignored += 1
                return []
            self._wheel_src = obs.source
        if obs.counts_per_rev != self._cpr:
            self._set_resolution(obs.counts_per_rev)
        stamp, count, s = obs.stamp_ns, obs.counter, self._s
        if s is None:
            if not self._have_steering:
                self._no_steering += 1
                self.context.drops.add(self.name, "no_steering")
                return []
            s = self._s = np.array(self._start_state(stamp))
            x, y, th, cov = _read(s)
        else:
            diff = ((count - self._ref + _HALF) & _MASK) - _HALF
            limit = self._counts_per_ns * (stamp - self._last_ns) + 1.0
            if diff > limit or -diff > limit or diff == -_HALF:
                self._ref, self._last_ns = count, stamp
                self._jumps += 1
                self.context.drops.add(self.name, "counter_jump")
                return []
            if diff:
                ds = diff * self._c
                x, y, th, cov = _old_step(
                    s,
                    ds,
                    self._delta,
                    self._L,
                    self._k_d * (ds if ds > 0.0 else -ds),
                    self._var_q,
                    self._var_eps,
                    self._var_d,
                    self._new_reading,
                )
                self._new_reading = False
                self._steps += 1
            else:
                x, y, th, cov = _read(s)
        self._ref, self._last_ns = count, stamp
        self._poses += 1
        if self._offset:
            off = self._offset
            c, sn = math.cos(th), math.sin(th)
            j = np.array(((1.0, 0.0, -off * sn), (0.0, 1.0, off * c), (0.0, 0.0, 1.0)))
            x, y, cov = x + off * c, y + off * sn, j @ cov @ j.T
        return [(TOPIC_POSE, PoseObservation(stamp, self.name, Pose2D(x, y, th), cov))]
