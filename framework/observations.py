"""Time-stamped observations posted by logical sensors to the blackboard (thesis 2.1.2).

Stamps are integer nanoseconds of the run's clock (simulated or wall). Every observation
names its ``source`` (the logical sensor's name in the pipeline).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from framework.geometry import Pose2D

NS_PER_S = 1_000_000_000
MIN_PERIOD_S = 1e-6
"""Shortest sampling period a config may give, s. The scheduler steps in integer ns, so a
period that rounds to 0 ns would poll its sensor at one stamp for ever."""
MAX_TIME_S = 1e9
"""Longest time a config may give, s (about 32 years): every stamp, sum of stamps and
period stays a finite float and far inside int64 nanoseconds."""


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


# Hot-path constructors. A frozen dataclass's __init__ sets each field through
# object.__setattr__ (it must bypass its own __setattr__); setting the slots through their
# member descriptors makes the same object in half the time. Valid because neither class
# has a __post_init__ or a validating __init__ (tests/framework/test_observations.py checks).
_new = object.__new__
_set_stamp, _set_source = (vars(Observation)[f].__set__ for f in ("stamp_ns", "source"))
_set_pose, _set_cov = (vars(PoseObservation)[f].__set__ for f in ("pose", "covariance"))
_set_x, _set_y, _set_theta = (vars(Pose2D)[f].__set__ for f in ("x", "y", "theta"))


def make_pose(x: float, y: float, theta: float) -> Pose2D:
    """``Pose2D(x, y, theta)`` (metres, metres, radians), built for the per-observation hot
    paths (odometry, pose-track interpolation): equal to it, in half the time."""
    p = _new(Pose2D)
    _set_x(p, x)
    _set_y(p, y)
    _set_theta(p, theta)
    return p


def make_pose_observation(
    stamp_ns: int, source: str, x: float, y: float, theta: float, covariance: np.ndarray | None
) -> PoseObservation:
    """``PoseObservation(stamp_ns, source, Pose2D(x, y, theta), covariance)`` (stamp in
    integer ns, pose in metres and radians, 3x3 covariance or None), built like
    :func:`make_pose`: equal to it, in half the time."""
    p = _new(Pose2D)
    _set_x(p, x)
    _set_y(p, y)
    _set_theta(p, theta)
    o = _new(PoseObservation)
    _set_stamp(o, stamp_ns)
    _set_source(o, source)
    _set_pose(o, p)
    _set_cov(o, covariance)
    return o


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
