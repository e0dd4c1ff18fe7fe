"""The blackboard: bounded, time-ordered per-topic buffers (thesis 2.1.2 item 2).

Logical sensors ``post`` time-stamped observations (stamps in integer nanoseconds) to named
topics; consumers take them back through ``release(watermark_ns)`` in global stamp order.
It is a reorder buffer in the style of Stone Soup's time-buffered feeders: each topic holds a
heap ordered by ``(stamp_ns, seq)``, where ``seq`` is a blackboard-wide post counter.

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
from collections import Counter, deque
from dataclasses import dataclass, field
from enum import StrEnum

from framework.observations import Observation

DEFAULT_DEDUP_WINDOW = 4096


class DropReason(StrEnum):
    """Why the blackboard rejected an observation. Other stages add their own reason strings."""

    LATE = "late"
    DUPLICATE = "duplicate"
    OVERFLOW = "overflow"
    NO_POSE = "no_pose"
    UNKNOWN_TOPIC = "unknown_topic"


class DropCounter:
    """Counts of dropped data keyed by ``(source, reason)``; reasons are plain strings.

    Shared across the pipeline (blackboard, pose track, fusion) so that every drop of a run
    is reported in one place.
    """

    def __init__(self) -> None:
        self._counts: Counter[tuple[str, str]] = Counter()

    def add(self, source: str, reason: str, n: int = 1) -> None:
        """Count ``n`` (>= 0) items from ``source`` dropped for ``reason``."""
        if n < 0:
            raise ValueError(f"drop count must be >= 0, got {n}")
        if n:
            self._counts[(str(source), str(reason))] += n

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


@dataclass(slots=True)
class _Topic:
    """One topic's reorder heap and the bookkeeping its policy needs."""

    watermark_ns: int | None
    dedup_window: int
    heap: list[tuple[int, int, Observation]] = field(default_factory=list)
    pending_keys: set[tuple[str, int]] = field(default_factory=set)
    released_keys: set[tuple[str, int]] = field(default_factory=set)
    released_order: deque[tuple[str, int]] = field(default_factory=deque)
    newest_ns: int | None = None

    def is_duplicate(self, key: tuple[str, int]) -> bool:
        return key in self.pending_keys or key in self.released_keys

    def remember_released(self, key: tuple[str, int]) -> None:
        self.pending_keys.discard(key)
        self.released_keys.add(key)
        self.released_order.append(key)
        if len(self.released_order) > self.dedup_window:
            self.released_keys.discard(self.released_order.popleft())


class Blackboard:
    """Time-ordered, bounded per-topic buffers with an explicit drop policy (module docstring).

    ``latency_ns``: how long the runner waits for stragglers (``release_until`` releases up to
    ``now_ns - latency_ns``). ``max_buffer``: observations a topic may hold pending.
    ``drops``: the run's shared :class:`DropCounter` (a new one if omitted).
    ``dedup_window``: released keys remembered per topic for duplicate detection.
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
        self._seq = 0
        self._watermark_ns: int | None = None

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
            self._topics[topic] = _Topic(self._watermark_ns, self.dedup_window)

    def post(self, topic: str, obs: Observation) -> bool:
        """Buffer ``obs`` on ``topic``; ``False`` when it is dropped (and counted)."""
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
        """Everything with ``stamp_ns <= watermark_ns``, as ``(topic, obs)`` in stamp order.

        Ties are ordered by topic name, then post order. The watermark never moves back.
        """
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
            out.sort()  # (stamp, topic, seq): seq is unique, so obs is never compared
        self.released += len(out)
        return [(name, obs) for _, name, _, obs in out]

    def release_until(self, now_ns: int) -> list[tuple[str, Observation]]:
        """``release(now_ns - latency_ns)``: data old enough that no straggler precedes it."""
        return self.release(operator.index(now_ns) - self.latency_ns)

    def flush(self) -> list[tuple[str, Observation]]:
        """Release everything still pending (end of run), in the same order as ``release``."""
        heaps = [t.heap for t in self._topics.values() if t.heap]
        newest = max((e[0] for h in heaps for e in h), default=None)
        if newest is None:
            return []
        return self.release(newest)

    def pending(self, topic: str | None = None) -> int:
        """Observations buffered and not yet released (on ``topic``, or on all topics)."""
        if topic is not None:
            return len(self._topics[topic].heap)
        return sum(len(t.heap) for t in self._topics.values())
