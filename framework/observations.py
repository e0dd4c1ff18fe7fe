"""Time-stamped observations posted by logical sensors to the blackboard (thesis 2.1.2).

Stamps are integer nanoseconds of the run's clock (simulated or wall). Every observation
names its ``source`` (the logical sensor's name in the pipeline).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from framework.geometry import Pose2D

NS_PER_S = 1_000_000_000


def seconds_to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds, rounded to the nearest nanosecond."""
    return int(round(t_s * NS_PER_S))


@dataclass(frozen=True, slots=True)
class Observation:
    """Base of every observation: ``stamp_ns`` (int, ns) and ``source`` (sensor name)."""

    stamp_ns: int
    source: str


@dataclass(frozen=True, slots=True)
class RawReading(Observation):
    """What the physical device reported, before calibration (kept so runs can be replayed)."""

    values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    units: str = ""


@dataclass(frozen=True, slots=True)
class PoseObservation(Observation):
    """The vehicle pose in the world frame at ``stamp_ns``; ``covariance`` 3x3 (x, y, theta)."""

    pose: Pose2D = Pose2D(0.0, 0.0, 0.0)
    covariance: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class RangeObservation(Observation):
    """A sensor view: ``n`` range readings taken together at one stamp.

    Beam geometry is in the vehicle frame: ``origins_m`` (n, 2) metres, ``angles_rad`` (n,)
    radians CCW from the vehicle's +x axis. ``ranges_m`` (n,) metres; ``valid`` (n,) marks the
    readings that saw a surface (invalid ones are dropped and counted by the fusion).
    """

    origins_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    angles_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ranges_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    valid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def n_beams(self) -> int:
        return int(self.ranges_m.shape[0])
