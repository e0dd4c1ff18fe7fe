"""Blackboard: stamp-order delivery, the late/duplicate/overflow policy and its accounting."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from framework.blackboard import Blackboard, DropCounter, DropReason
from framework.observations import Observation, RawReading


def obs(stamp: int, source: str = "ir") -> Observation:
    return Observation(stamp, source)


def stamps(released: list[tuple[str, Observation]]) -> list[int]:
    return [o.stamp_ns for _, o in released]


def board(*topics: str, **kw: Any) -> Blackboard:
    bb = Blackboard(**kw)
    for t in topics:
        bb.add_topic(t)
    return bb


def test_stamp_order_across_topics_with_shuffled_posts() -> None:
    rng = np.random.default_rng(42)
    bb = board("ir", "odom", "camera")
    items = [(t, Observation(int(s), t)) for t in bb.topics for s in rng.choice(10_000, 300, False)]
    order = rng.permutation(len(items))
    for i in order:
        assert bb.post(*items[i])
    out = bb.release(5_000) + bb.release(20_000)
    got = [(o.stamp_ns, topic) for topic, o in out]
    assert got == sorted((o.stamp_ns, t) for t, o in items)
    assert all(topic == o.source for topic, o in out)
    assert bb.pending() == 0 and bb.released == len(items)
    assert bb.reordered > 0


def test_release_only_up_to_the_watermark() -> None:
    bb = board("a", "b")
    for s in (30, 10, 20):
        bb.post("a", obs(s, "a"))
    bb.post("b", obs(15, "b"))
    assert stamps(bb.release(20)) == [10, 15, 20]
    assert bb.pending() == 1 and bb.pending("a") == 1 and bb.pending("b") == 0
    assert bb.watermark_ns == 20
    assert bb.release(5) == [] and bb.watermark_ns == 20  # never moves back


def test_release_until_subtracts_latency() -> None:
    bb = board("a", latency_ns=100)
    for s in (50, 150, 250):
        bb.post("a", obs(s))
    assert stamps(bb.release_until(250)) == [50, 150]
    assert bb.watermark_ns == 150


def test_late_drop_counted_with_reason_and_source() -> None:
    drops = DropCounter()
    bb = board("ir", "odom", drops=drops)
    bb.post("ir", obs(100, "ir_left"))
    bb.release(100)
    assert not bb.post("ir", obs(99, "ir_left"))
    assert not bb.post("odom", obs(50, "wheel"))
    assert bb.post("ir", obs(100, "ir_right"))  # == watermark: still deliverable in order
    assert drops.by_source() == {"ir_left": {"late": 1}, "wheel": {"late": 1}}
    assert drops.count(reason=DropReason.LATE) == 2
    bb.add_topic("late_comer")  # starts at the board's watermark
    assert not bb.post("late_comer", obs(10, "cam"))
    assert drops.count(source="cam", reason="late") == 1


def test_duplicate_drop_pending_and_released() -> None:
    bb = board("ir")
    assert bb.post("ir", obs(10))
    assert not bb.post("ir", obs(10))  # pending duplicate
    assert bb.post("ir", obs(10, "other"))  # same stamp, other source: not a duplicate
    bb.release(10)
    assert not bb.post("ir", obs(10))  # released duplicate, remembered
    assert not bb.post("ir", RawReading(10, "ir", np.ones(2)))  # key is (source, stamp)
    assert bb.drops.by_source() == {"ir": {"duplicate": 3}}
    assert bb.post("ir", obs(11))


def test_duplicate_window_is_bounded() -> None:
    bb = board("ir", dedup_window=2)
    for s in (1, 2, 3):
        bb.post("ir", obs(s))
    bb.release(3)
    assert not bb.post("ir", obs(3))  # within the window
    assert not bb.post("ir", obs(1))  # forgotten: reported as late instead
    assert bb.drops.by_reason() == {"duplicate": 1, "late": 1}


def test_reordered_counted_not_dropped() -> None:
    bb = board("a", "b")
    for s in (10, 30, 20, 25, 40):
        assert bb.post("a", obs(s, "a"))
    assert bb.post("b", obs(5, "b"))  # older than topic a's newest, but another topic
    assert bb.reordered == 2
    assert bb.drops.total == 0
    assert stamps(bb.flush()) == [5, 10, 20, 25, 30, 40]


def test_overflow_rejected_and_counted_without_losing_accepted() -> None:
    bb = board("ir", "odom", max_buffer=3)
    for s in (1, 2, 3):
        assert bb.post("ir", obs(s))
    assert not bb.post("ir", obs(0))  # even an older one does not evict
    assert not bb.post("ir", obs(4))
    assert bb.post("odom", obs(0, "odom"))  # per-topic bound
    assert bb.drops.by_source() == {"ir": {"overflow": 2}}
    assert stamps(bb.release(3)) == [0, 1, 2, 3]
    assert bb.post("ir", obs(4))  # room again


def test_unknown_topic_dropped() -> None:
    bb = board("ir")
    assert not bb.post("nope", obs(1, "sonar"))
    assert bb.drops.by_source() == {"sonar": {"unknown_topic": 1}}
    assert bb.counts == {"sonar": 1} and bb.pending() == 0


def test_tie_order_is_topic_name_then_post_order() -> None:
    def run(topic_order: list[str]) -> list[tuple[str, str]]:
        bb = board(*topic_order)
        bb.post("zeta", obs(5, "z1"))
        bb.post("alpha", obs(5, "a1"))
        bb.post("zeta", obs(5, "z2"))
        bb.post("alpha", obs(5, "a2"))
        bb.post("alpha", obs(4, "a0"))
        return [(t, o.source) for t, o in bb.flush()]

    want = [("alpha", "a0"), ("alpha", "a1"), ("alpha", "a2"), ("zeta", "z1"), ("zeta", "z2")]
    assert run(["zeta", "alpha"]) == want
    assert run(["alpha", "zeta"]) == want


def test_flush_delivers_everything_and_moves_the_watermark() -> None:
    bb = board("a", "b")
    assert bb.flush() == [] and bb.watermark_ns is None
    for s in (7, 3, 9):
        bb.post("a", obs(s, "a"))
    bb.post("b", obs(1_000, "b"))
    assert stamps(bb.flush()) == [3, 7, 9, 1_000]
    assert bb.pending() == 0 and bb.watermark_ns == 1_000
    assert not bb.post("a", obs(999, "a"))  # after flush, older data is late


def test_nothing_lost_posted_equals_released_plus_dropped() -> None:
    rng = np.random.default_rng(3)
    bb = board("ir", "odom", "cam", max_buffer=12)
    sources = {"ir": ["ir0", "ir1"], "odom": ["odom"], "cam": ["cam"]}
    released = 0
    now = 0
    for step in range(3_000):
        topic = str(rng.choice(["ir", "odom", "cam", "unregistered"]))
        source = str(rng.choice(sources.get(topic, ["ghost"])))
        stamp = now + int(rng.integers(-300, 100))  # late, out of order, duplicates, in order
        bb.post(topic, Observation(stamp, source))
        now += int(rng.integers(0, 5))
        if step % 25 == 0:
            out = bb.release(now - 150)
            assert stamps(out) == sorted(stamps(out))
            released += len(out)
    released += len(bb.flush())
    posted = sum(bb.counts.values())
    assert posted == 3_000
    assert posted == released + bb.drops.total
    assert released == bb.released
    assert set(bb.drops.by_reason()) == {"late", "duplicate", "overflow", "unknown_topic"}
    assert bb.reordered > 0


def test_delivered_sequence_is_globally_non_decreasing() -> None:
    rng = np.random.default_rng(11)
    bb = board("a", "b", latency_ns=50)
    delivered: list[int] = []
    for now in range(0, 2_000, 10):
        for topic in ("a", "b"):
            bb.post(topic, Observation(now - int(rng.integers(0, 80)), topic))
        delivered += stamps(bb.release_until(now))
    delivered += stamps(bb.flush())
    assert delivered == sorted(delivered)


def test_drop_counter() -> None:
    d = DropCounter()
    d.add("ir", DropReason.LATE)
    d.add("ir", "late", 2)
    d.add("odom", "no_pose")
    d.add("odom", "outside_grid", 0)  # zero adds no key
    assert d.total == 4
    assert d.by_reason() == {"late": 3, "no_pose": 1}
    assert d.by_source() == {"ir": {"late": 3}, "odom": {"no_pose": 1}}
    assert d.as_dict() == {"total": 4, "by_reason": d.by_reason(), "by_source": d.by_source()}
    assert d.count(source="ir") == 3 and d.count(reason="no_pose") == 1 and d.count() == 4
    with pytest.raises(ValueError):
        d.add("ir", "late", -1)


def test_constructor_validation() -> None:
    with pytest.raises(ValueError):
        Blackboard(latency_ns=-1)
    with pytest.raises(ValueError):
        Blackboard(max_buffer=0)
    with pytest.raises(TypeError):
        board("a").post("a", Observation(1.5, "a"))  # type: ignore[arg-type]


class ReferenceBlackboard:
    """The policy of the module docstring written the slow, obvious way: a list of pending
    entries per topic, the released keys of each topic in release order, a sort per release."""

    def __init__(self, *, max_buffer: int, dedup_window: int) -> None:
        self.max_buffer, self.dedup_window = max_buffer, dedup_window
        self.pending_by_topic: dict[str, list[tuple[int, int, Observation]]] = {}
        self.released_keys: dict[str, list[tuple[str, int]]] = {}
        self.newest: dict[str, int] = {}
        self.watermark: int | None = None
        self.seq = self.reordered = 0
        self.drops = DropCounter()

    def add_topic(self, topic: str) -> None:
        self.pending_by_topic.setdefault(topic, [])
        self.released_keys.setdefault(topic, [])

    def post(self, topic: str, o: Observation) -> bool:
        key = (o.source, o.stamp_ns)
        pending = self.pending_by_topic.get(topic)
        if pending is None:
            reason = "unknown_topic"
        elif key in [(p.source, p.stamp_ns) for _, _, p in pending] or (
            self.dedup_window and key in self.released_keys[topic][-self.dedup_window :]
        ):
            reason = "duplicate"
        elif self.watermark is not None and o.stamp_ns < self.watermark:
            reason = "late"
        elif len(pending) >= self.max_buffer:
            reason = "overflow"
        else:
            if topic in self.newest and o.stamp_ns < self.newest[topic]:
                self.reordered += 1
            else:
                self.newest[topic] = o.stamp_ns
            pending.append((o.stamp_ns, self.seq, o))
            self.seq += 1
            return True
        self.drops.add(o.source, reason)
        return False

    def release(self, w: int) -> list[tuple[str, Observation]]:
        self.watermark = w if self.watermark is None else max(w, self.watermark)
        out = []
        for topic, pending in self.pending_by_topic.items():
            for e in [e for e in pending if e[0] <= self.watermark]:
                pending.remove(e)
                out.append((e[0], topic, e[1], e[2]))
        out.sort(key=lambda e: e[:3])
        for _, topic, _, o in out:
            self.released_keys[topic].append((o.source, o.stamp_ns))
        return [(topic, o) for _, topic, _, o in out]


@pytest.mark.parametrize(("dedup_window", "max_buffer"), [(0, 40), (3, 8), (50, 500), (4096, 60)])
def test_matches_the_reference_policy_on_a_seeded_stream(
    dedup_window: int, max_buffer: int
) -> None:
    """Long enough for every topic to forget keys in bulk several times (more than
    ``_PURGE_MIN`` keys each); re-sends of recent and of old observations, late and
    out-of-order posts, watermarks that move back, unregistered topics."""
    rng = np.random.default_rng(dedup_window + max_buffer)
    bb = board("a", "b", "c", max_buffer=max_buffer, dedup_window=dedup_window)
    ref = ReferenceBlackboard(max_buffer=max_buffer, dedup_window=dedup_window)
    for t in ("a", "b", "c"):
        ref.add_topic(t)
    history: list[tuple[str, Observation]] = []
    now = 0
    for step in range(8_000):
        if history and rng.random() < 0.15:  # a re-send, of a recent or an old observation
            back = int(rng.integers(1, min(len(history), 3 * dedup_window + 10) + 1))
            topic, o = history[-back]
        else:
            topic = str(rng.choice(["a", "b", "c", "nope"], p=[0.4, 0.3, 0.29, 0.01]))
            o = Observation(now + int(rng.integers(-30, 20)), str(rng.choice(["s0", "s1"])))
            history.append((topic, o))
        assert bb.post(topic, o) == ref.post(topic, o), step
        now += int(rng.integers(0, 3))
        if rng.random() < 0.2:
            w = now - int(rng.integers(-5, 40))  # sometimes below the previous watermark
            assert bb.release(w) == ref.release(w), step
            assert bb.watermark_ns == ref.watermark
    for t in ("a", "b", "c"):
        assert bb.pending(t) == len(ref.pending_by_topic[t])
        # what a topic remembers stays bounded: forgotten keys are purged
        assert len(bb._topics[t].keys) <= bb.pending(t) + 2 * dedup_window + 2 * 1024
    left = [e[0] for p in ref.pending_by_topic.values() for e in p]
    assert bb.flush() == (ref.release(max(left)) if left else [])
    assert bb.drops.by_source() == ref.drops.by_source()
    assert bb.reordered == ref.reordered
    assert sum(bb.counts.values()) == bb.released + bb.drops.total
    assert set(bb.drops.by_reason()) >= {"late", "duplicate", "unknown_topic"}
