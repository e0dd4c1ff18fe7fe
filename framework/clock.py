"""Run clocks. ``SimulatedClock`` jumps straight to the next event (a run goes as fast as
the machine allows); ``WallClock`` paces the same events to real time."""

from __future__ import annotations

import time


class SimulatedClock:
    """Simulated time in integer nanoseconds; ``advance_to`` never waits."""

    def __init__(self) -> None:
        self.now_ns = 0

    def advance_to(self, stamp_ns: int) -> None:
        if stamp_ns < self.now_ns:
            raise ValueError(f"clock cannot go back from {self.now_ns} ns to {stamp_ns} ns")
        self.now_ns = stamp_ns


class WallClock(SimulatedClock):
    """Sleeps so that stamp ``t`` is reached ``t`` nanoseconds after the first advance."""

    def __init__(self) -> None:
        super().__init__()
        self._start = time.perf_counter_ns()

    def advance_to(self, stamp_ns: int) -> None:
        super().advance_to(stamp_ns)
        wait_ns = self._start + stamp_ns - time.perf_counter_ns()
        if wait_ns > 0:
            time.sleep(wait_ns * 1e-9)
