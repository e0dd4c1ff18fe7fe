"""Run clocks. ``SimulatedClock`` jumps straight to the next event (a run goes as fast as
the machine allows); ``WallClock`` paces the same events to real time."""

from __future__ import annotations

import time
from collections.abc import Callable


class SimulatedClock:
    """Simulated time in integer nanoseconds; ``advance_to`` never waits."""

    def __init__(self) -> None:
        self.now_ns = 0

    def advance_to(self, stamp_ns: int) -> None:
        if stamp_ns < self.now_ns:
            raise ValueError(f"clock cannot go back from {self.now_ns} ns to {stamp_ns} ns")
        self.now_ns = stamp_ns


class WallClock(SimulatedClock):
    """Sleeps so that stamp ``t`` is reached ``t`` nanoseconds after the first advance.

    Host clock jumps (issue 8 item 3). Stamps always come from the run's schedule, never from
    the host clock, so a jump cannot reorder anything; it can only make the pacing sleep far
    too long (the host clock went back) or run a burst without pause to catch up (it leapt
    forward, or the host was suspended). Rule: when the host time goes backwards, or is more
    than ``jump_threshold_ns`` behind the schedule, that is a jump: it is counted in
    :attr:`jumps`, described in :attr:`events` (the runner logs them), and the clock
    re-anchors (stamp ``t`` is now reached ``t - stamp`` after this moment), with no sleep
    and no catch-up burst. ``time_ns`` and ``sleep`` are injectable for tests; the default
    ``perf_counter_ns`` is monotonic, so backward jumps need another time source.
    """

    def __init__(
        self,
        *,
        time_ns: Callable[[], int] | None = None,
        sleep: Callable[[float], None] | None = None,
        jump_threshold_ns: int = 1_000_000_000,
    ) -> None:
        super().__init__()
        # looked up at call time by default, so that a patched ``time`` module is seen
        self._time_ns = time_ns or (lambda: time.perf_counter_ns())
        self._sleep = sleep or (lambda s: time.sleep(s))
        self.jump_threshold_ns = int(jump_threshold_ns)
        self._start = self._time_ns()
        self._last_host = self._start
        self.jumps = 0
        self.events: list[str] = []

    def advance_to(self, stamp_ns: int) -> None:
        super().advance_to(stamp_ns)
        host = self._time_ns()
        behind = host - (self._start + stamp_ns)
        if host < self._last_host or behind > self.jump_threshold_ns:
            self.jumps += 1
            how = "back" if host < self._last_host else "forward"
            d = host - self._last_host if how == "back" else behind
            self.events.append(
                f"host clock jumped {how} ({d * 1e-9:+.3f} s) at stamp {stamp_ns * 1e-9:.3f} s: "
                "pacing re-anchored"
            )
            self._start = host - stamp_ns
            self._last_host = host
            return
        if behind < 0:
            self._sleep(-behind * 1e-9)
        self._last_host = max(host, self._time_ns())
