"""Simulated vehicles: the ground truth a simulated run moves through.

A vehicle plugin advances its true pose with the simulated clock; simulated sensors read the
world from that pose, while the fusion only ever sees the pose the pose sensors post.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field

from framework.geometry import Pose2D

if TYPE_CHECKING:
    import numpy as np

    from framework.grid import OccupancyGrid
    from framework.observations import RangeObservation
    from framework.recording import Recorder


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The true state of a simulated vehicle at ``stamp_ns``: ``pose`` (world), ``speed_m_s``
    (signed, along the heading), ``steering_rad`` (front-wheel angle, 0 = straight, positive
    left) and ``wheel_travel_m`` (signed distance the driven wheels have rolled since the
    start: what a wheel encoder integrates)."""

    stamp_ns: int
    pose: Pose2D
    speed_m_s: float = 0.0
    steering_rad: float = 0.0
    wheel_travel_m: float = 0.0


@dataclass(frozen=True, slots=True)
class NavigationInputs:
    """What a vehicle may navigate by (issue 9), handed over once by the runner after
    assembly (:meth:`Vehicle.bind_navigation`); every callable answers from the run's state
    as it is when called, never from the simulated world:

    - ``decided_map()``: the fusion's global map and its decided labels (``EMPTY``,
      ``OCCUPIED``, ``UNKNOWN`` of :mod:`framework.decisions`), both ``(height, width)``;
    - ``latest_ranges(source)``: the newest range observation (sensor view, vehicle frame)
      the blackboard has delivered from sensor ``source``, or None;
    - ``map_pose()``: ``(stamp_ns, pose)`` of the newest pose the views are registered at
      (the frame the global map is in: odometry, or the true pose without a pose sensor),
      or None before the first;
    - ``recorder``: the run's recorder, for the navigation's own rows (plan, frontier).
    """

    decided_map: Callable[[], tuple[OccupancyGrid, np.ndarray]]
    latest_ranges: Callable[[str], RangeObservation | None]
    map_pose: Callable[[], tuple[int, Pose2D] | None]
    recorder: Recorder | None = None


class Vehicle(ABC):
    """Base of every simulated vehicle."""

    kind: ClassVar[str]
    Config: ClassVar[type[BaseModel]]
    footprint_m: tuple[float, float] | None = None
    """(length, width) in metres, for drawing; None: not drawn."""
    footprint_center_m: tuple[float, float] = (0.0, 0.0)
    """Centre of the footprint box in the vehicle frame (x forward, y left), metres."""

    def bind_world(self, world: Any) -> None:  # noqa: B027 - optional hook
        """Called once with the simulated world (collisions); the default ignores it."""

    def bind_navigation(self, inputs: NavigationInputs) -> None:  # noqa: B027 - optional hook
        """Called once by the runner before the first ``advance_to`` with what the vehicle
        may navigate by (obstacle avoidance, exploration); the default ignores it."""

    def __init__(self, config: Any) -> None:
        self.config = config

    @abstractmethod
    def advance_to(self, stamp_ns: int) -> None:
        """Move the simulation forward to ``stamp_ns`` (monotone)."""

    @abstractmethod
    def true_pose(self, stamp_ns: int) -> Pose2D:
        """The true pose at ``stamp_ns`` (at or before the time advanced to)."""

    def state(self, stamp_ns: int) -> VehicleState:
        """The true state at ``stamp_ns``; vehicles that move override it."""
        return VehicleState(stamp_ns, self.true_pose(stamp_ns))

    def events(self) -> list[str]:
        """Events since the last call (collisions, ...), for the log."""
        return []


class StaticVehicleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    kind: Literal["static"] = Field(description="A vehicle that never moves.")
    pose: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="x (m), y (m), heading (degrees)."
    )


class StaticVehicle(Vehicle):
    """A vehicle standing still at ``pose`` (x m, y m, heading degrees): the thesis's rotary
    sensor inside the cylinder (fig. 3.34)."""

    kind = "static"
    Config = StaticVehicleConfig

    def __init__(self, config: StaticVehicleConfig) -> None:
        super().__init__(config)
        import math

        x, y, th = config.pose
        self._pose = Pose2D(x, y, math.radians(th))

    def advance_to(self, stamp_ns: int) -> None:
        return None

    def true_pose(self, stamp_ns: int) -> Pose2D:
        return self._pose
