"""The blackboard: bounded, time-ordered per-topic buffers (thesis 2.1.2 item 2).

Logical sensors ``post`` time-stamped observations (stamps in integer nanoseconds) to named
topics; consumers take them back through ``release(watermark_ns)`` in global stamp order.
It is a reorder buffer in the style of Stone Soup's time-buffered feeders: one heap ordered
by ``(stamp_ns, topic, seq)``, where ``seq`` is a blackboard-wide post counter, holds what
every topic has pending, so ``release`` pops in delivery order; the bounds and the duplicate
memory are kept per topic.

Policy (the project's explicit policy; every rejection is counted in a :class:`DropCounter`
under ``(obs.source, reason)``, nothing is dropped silently, and ``post`` returns ``False``):

- ``unknown_topic``: the topic was never registered with :meth:`Blackboard.add_topic`.
- ``duplicate``: an observation with the same ``(source, stamp_ns)`` is pending on the topic,
  or was released from it within the last ``dedup_window`` releases of that topic. Checked
  before lateness, so a re-sent observation is reported as a duplicate while it is remembered.
- ``late``: its stamp is ``<`` the topic's watermark (the highest watermark released so far;
  a topic registered later starts at the blackboard's current watermark). It can no longer be
  delivered in stamp order. A stamp equal to the watermark is still accepted: the delivered
  sequence stays non-decreasing in stamp.
- ``overflow``: the topic's heap already holds ``max_buffer`` observations. The new one is
  rejected; what was already accepted is never evicted.
- Out of order but not late (older than the newest stamp accepted on that topic): accepted,
  re-ordered by the heap and counted in :attr:`Blackboard.reordered`; not a drop.

``release(w)`` hands out everything with ``stamp_ns <= w`` across all topics, sorted by
``(stamp_ns, topic name, post order)``, so ties are deterministic. Watermarks never move
back: a lower ``w`` than a previous one releases nothing and keeps the old late threshold.
The runner calls ``release_until(now_ns)``, i.e. ``release(now_ns - latency_ns)``, later
capped to what the pose track covers; ``flush()`` releases everything at the end of a run.

Accounting: ``sum(counts.values()) == released + drops (of this blackboard) + pending()``.
"""

from __future__ import annotations

import heapq
import operator
from collections import Counter
from enum import StrEnum

from framework.observations import Observation

DEFAULT_DEDUP_WINDOW = 4096
_PURGE_MIN = 1024  # a topic's remembered keys are purged at most once per this many posts
_BEFORE_ALL = -(1 << 127)  # below every stamp: the late threshold before the first release
_push, _pop = heapq.heappush, heapq.heappop


class DropReason(StrEnum):
    """Why the blackboard rejected an observation. Other stages add their own reason strings."""

    LATE = "late"
    DUPLICATE = "duplicate"
    OVERFLOW = "overflow"
    NO_POSE = "no_pose"
    UNKNOWN_TOPIC = "unknown_topic"


UNIT_OBSERVATIONS, UNIT_RAYS, UNIT_READINGS = "observations", "rays", "readings"

REASON_UNITS: dict[str, str] = {
    # whole observations: the blackboard, the pose track, the runner's boundary and health
    **{r: UNIT_OBSERVATIONS for r in (
        "late", "duplicate", "overflow", "unknown_topic", "out_of_order", "no_pose",
        "no_pose_overflow", "invalid_observation", "invalid_value", "stale_sensor",
        "zero_stamp", "future_stamp",
    )},
    # rays of a sensor view handed to the fusion
    **{r: UNIT_RAYS for r in ("no_return", "invalid_range", "invalid_geometry",
                              "no_sensor_model")},
}  # fmt: skip
"""The unit each framework drop reason counts in; any other reason (a sensor's own:
``no_echo``, ``scan_failed``, ``counter_jump``, ...) counts readings unless ``add`` names
its unit. See README "Command line" for the identity that holds per unit."""


class DropCounter:
    """Counts of dropped data keyed by ``(source, reason)``; reasons are plain strings.

    Shared across the pipeline (blackboard, pose track, fusion) so that every drop of a run
    is reported in one place. Each reason counts in one unit (:data:`REASON_UNITS`:
    observations, rays or readings), fixed the first time it is used.
    """

    def __init__(self) -> None:
        self._counts: Counter[tuple[str, str]] = Counter()
        self._units: dict[str, str] = {}
        self._new_keys: list[tuple[str, str]] = []

    def add(self, source: str, reason: str, n: int = 1, unit: str | None = None) -> None:
        """Count ``n`` (>= 0) items from ``source`` dropped for ``reason``; ``unit``: what an
        item is (default: :data:`REASON_UNITS`, else readings). A reason keeps one unit."""
        if n < 0:
            raise ValueError(f"drop count must be >= 0, got {n}")
        reason = str(reason)
        known = self._units.get(reason)
        if known is None:
            known = self._units[reason] = unit or REASON_UNITS.get(reason, UNIT_READINGS)
        elif unit is not None and unit != known:
            raise ValueError(f"drop reason {reason!r} counts {known}, not {unit}")
        if n:
            key = (str(source), reason)
            if key not in self._counts:
                self._new_keys.append(key)
            self._counts[key] += n

    def take_new_keys(self) -> list[tuple[str, str]]:
        """``(source, reason)`` pairs first counted since the last call (reported once)."""
        new, self._new_keys = self._new_keys, []
        return new

    def unit_of(self, reason: str) -> str:
        """The unit ``reason`` counts in."""
        return self._units.get(reason) or REASON_UNITS.get(reason, UNIT_READINGS)

    def by_unit(self) -> dict[str, dict[str, dict[str, int]]]:
        """Drops per unit, then per source, then per reason (all sorted)."""
        out: dict[str, dict[str, dict[str, int]]] = {}
        for (s, r), n in sorted(self._counts.items()):
            out.setdefault(self.unit_of(r), {}).setdefault(s, {})[r] = n
        return dict(sorted(out.items()))

    def count(self, *, source: str | None = None, reason: str | None = None) -> int:
        """Drops matching ``source`` and/or ``reason`` (``None`` matches any)."""
        return sum(
            n
            for (s, r), n in self._counts.items()
            if (source is None or s == source) and (reason is None or r == str(reason))
        )

    def by_reason(self) -> dict[str, int]:
        """Total drops per reason, sorted by reason."""
        out: Counter[str] = Counter()
        for (_, r), n in self._counts.items():
            out[r] += n
        return dict(sorted(out.items()))

    def by_source(self) -> dict[str, dict[str, int]]:
        """Drops per source, then per reason, both sorted."""
        out: dict[str, dict[str, int]] = {}
        for (s, r), n in sorted(self._counts.items()):
            out.setdefault(s, {})[r] = n
        return out

    @property
    def total(self) -> int:
        return sum(self._counts.values())

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready summary: ``{"total", "by_reason", "by_source"}``."""
        return {"total": self.total, "by_reason": self.by_reason(), "by_source": self.by_source()}

    def __repr__(self) -> str:
        return f"DropCounter(total={self.total}, by_reason={self.by_reason()})"


class _Topic:
    """One topic's bookkeeping: how many observations it accepted and released, the newest
    stamp it accepted, and the keys its duplicate policy remembers.

    ``keys`` maps ``(source, stamp_ns)`` to ``-1`` while the observation is pending, then to
    its release ordinal on this topic (0, 1, ...): a released key is a duplicate while its
    ordinal is within the topic's last ``dedup_window`` releases. Keys that fell out of the
    window are purged in bulk, amortised O(1) per observation, not one by one per release.
    """

    __slots__ = ("accepted", "released", "keys", "newest_ns", "purge_at")

    def __init__(self) -> None:
        self.accepted = 0
        self.released = 0
        self.keys: dict[tuple[str, int], int] = {}
        self.newest_ns = _BEFORE_ALL
        self.purge_at = _PURGE_MIN

    def purge(self, dedup_window: int) -> None:
        """Forget the released keys older than the last ``dedup_window`` releases."""
        cutoff = self.released - dedup_window
        self.keys = {k: v for k, v in self.keys.items() if v < 0 or v >= cutoff}
        self.purge_at = len(self.keys) + max(dedup_window, _PURGE_MIN)


class Blackboard:
    """Time-ordered, bounded per-topic buffers with an explicit drop policy (module docstring).

    ``latency_ns``: how long the runner waits for stragglers (``release_until`` releases up to
    ``now_ns - latency_ns``). ``max_buffer``: observations a topic may hold pending.
    ``drops``: the run's shared :class:`DropCounter` (a new one if omitted).
    ``dedup_window``: released keys remembered per topic for duplicate detection.

    Storage: one heap of ``(stamp_ns, topic, seq, ...)`` entries across all topics, so that
    ``release`` pops in delivery order and never sorts; every topic's late threshold is the
    blackboard's watermark (a topic registered later starts there, and every release moves
    all topics alike), so it is kept once.
    """

    def __init__(
        self,
        *,
        latency_ns: int = 0,
        max_buffer: int = 10_000,
        drops: DropCounter | None = None,
        dedup_window: int = DEFAULT_DEDUP_WINDOW,
    ) -> None:
        if latency_ns < 0:
            raise ValueError(f"latency_ns must be >= 0, got {latency_ns}")
        if max_buffer < 1:
            raise ValueError(f"max_buffer must be >= 1, got {max_buffer}")
        if dedup_window < 0:
            raise ValueError(f"dedup_window must be >= 0, got {dedup_window}")
        self.latency_ns = int(latency_ns)
        self.max_buffer = int(max_buffer)
        self.dedup_window = int(dedup_window)
        self.drops = drops if drops is not None else DropCounter()
        self.counts: dict[str, int] = {}
        self.reordered = 0
        self.released = 0
        self._topics: dict[str, _Topic] = {}
        self._heap: list[tuple[int, str, int, _Topic, tuple[str, int], Observation]] = []
        self._seq = 0
        self._watermark_ns: int | None = None
        self._floor = _BEFORE_ALL  # the watermark as a late threshold (an int even before)

    @property
    def topics(self) -> tuple[str, ...]:
        """Registered topic names, sorted."""
        return tuple(sorted(self._topics))

    @property
    def watermark_ns(self) -> int | None:
        """The highest watermark released so far (``None`` before the first release)."""
        return self._watermark_ns

    def add_topic(self, topic: str) -> None:
        """Register ``topic``; registering an existing topic is a no-op."""
        if topic not in self._topics:
            self._topics[topic] = _Topic()

    def post(self, topic: str, obs: Observation) -> bool:
        """Buffer ``obs`` on ``topic``; ``False`` when it is dropped (and counted)."""
        stamp = obs.stamp_ns
        if stamp.__class__ is not int:
            stamp = operator.index(stamp)  # TypeError for a float stamp; numpy ints to int
        source = obs.source
        counts = self.counts
        counts[source] = counts.get(source, 0) + 1
        t = self._topics.get(topic)
        if t is None:
            reason = DropReason.UNKNOWN_TOPIC
        else:
            key = (source, stamp)
            keys = t.keys
            newest = t.newest_ns
            # a stamp newer than any this topic accepted cannot repeat a key: skip the lookup
            seen = None if stamp > newest else keys.get(key)
            if seen is not None and (seen < 0 or seen >= t.released - self.dedup_window):
                reason = DropReason.DUPLICATE
            elif stamp < self._floor:
                reason = DropReason.LATE
            elif t.accepted - t.released >= self.max_buffer:
                reason = DropReason.OVERFLOW
            else:
                if stamp < newest:
                    self.reordered += 1
                else:
                    t.newest_ns = stamp
                seq = self._seq
                self._seq = seq + 1
                _push(self._heap, (stamp, topic, seq, t, key, obs))
                keys[key] = -1
                t.accepted += 1
                if len(keys) > t.purge_at:
                    t.purge(self.dedup_window)
                return True
        self.drops.add(source, reason)
        return False

    def release(self, watermark_ns: int) -> list[tuple[str, Observation]]:
        """Everything with ``stamp_ns <= watermark_ns``, as ``(topic, obs)`` in stamp order.

        Ties are ordered by topic name, then post order. The watermark never moves back.
        """
        w = watermark_ns if watermark_ns.__class__ is int else operator.index(watermark_ns)
        if w < self._floor:
            w = self._floor
        self._watermark_ns = self._floor = w
        heap = self._heap
        if not heap or heap[0][0] > w:
            return []
        out: list[tuple[str, Observation]] = []
        append = out.append
        while heap and heap[0][0] <= w:
            _, name, _, t, key, obs = _pop(heap)  # (stamp, topic, seq) is unique: no obs compare
            n = t.released
            t.keys[key] = n
            t.released = n + 1
            append((name, obs))
        self.released += len(out)
        return out

    def release_until(self, now_ns: int) -> list[tuple[str, Observation]]:
        """``release(now_ns - latency_ns)``: data old enough that no straggler precedes it."""
        return self.release(operator.index(now_ns) - self.latency_ns)

    def flush(self) -> list[tuple[str, Observation]]:
        """Release everything still pending (end of run), in the same order as ``release``."""
        if not self._heap:
            return []
        return self.release(max(e[0] for e in self._heap))

    def pending(self, topic: str | None = None) -> int:
        """Observations buffered and not yet released (on ``topic``, or on all topics)."""
        if topic is not None:
            t = self._topics[topic]
            return t.accepted - t.released
        return len(self._heap)
