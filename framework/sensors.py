"""Logical sensors (thesis 2.1.1 item 3, fig. 2.2-2.3).

A logical sensor separates what a sensor is used for from the physical device. Each is a
plugin-provided class with a ``kind``, a pydantic ``Config`` (subclass of
:class:`SensorConfig`), an optional declared sensor model p(r|d), the blackboard topics it
consumes (none for a physical sensor) and the observations it posts.

Topics used by the core: ``range`` (:class:`RangeObservation`, fused into the grids),
``pose`` (:class:`PoseObservation`, the vehicle pose track) and ``raw`` (:class:`RawReading`,
recorded for replay).
"""

from __future__ import annotations

from abc import ABC
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from framework.blackboard import DropCounter
from framework.config.paths import PathPolicy
from framework.geometry import Pose2D
from framework.observations import MAX_TIME_S, MIN_PERIOD_S, Observation, seconds_to_ns
from framework.sensor_models import RangeSensorModel

if TYPE_CHECKING:
    from framework.sim.world import World
    from framework.vehicles import Vehicle

TOPIC_RANGE, TOPIC_POSE, TOPIC_RAW = "range", "pose", "raw"
Posting = tuple[str, Observation]


class SensorHealthConfig(BaseModel):
    """How the runner watches one sensor (issue 8 items 2 and 4; framework/health.py)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    expected_period_s: float | None = Field(
        None,
        ge=MIN_PERIOD_S,
        le=MAX_TIME_S,
        description="Expected time between its observations, s; null: period_s "
        "(a consumer without one is not watched for staleness).",
    )
    stale_after_periods: float = Field(
        3.0,
        ge=1,
        le=1e6,
        description="Stale when its newest stamp is this many expected periods old.",
    )
    restore_after: int = Field(
        1,
        ge=1,
        description="Fresh observations needed to restore a stale sensor (the "
        "ones before are left out of the fusion).",
    )
    poll_budget_s: float | None = Field(
        None,
        ge=MIN_PERIOD_S,
        le=MAX_TIME_S,
        description="Time one poll may take, s; null: period_s.",
    )
    max_failures: int = Field(
        3, ge=1, description="Disabled after this many raised polls/consumes in a row."
    )
    max_over_budget: int = Field(
        3, ge=1, description="Disabled after this many polls over budget in a row."
    )
    stuck_scans: int | None = Field(
        50, ge=2, description="Flag a raw channel unchanged for this many scans while the "
        "vehicle moves; null: never.",
    )  # fmt: skip


class SensorConfig(BaseModel):
    """Fields every sensor section has; plugins subclass it and add ``kind: Literal[...]``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    name: str = Field(
        pattern=r"^[A-Za-z][A-Za-z0-9_]*$", description="Unique sensor name (entity paths)."
    )
    period_s: float | None = Field(
        None,
        gt=0,
        description="Sampling period in seconds, 1 us to 1e9 s (None: only consumes topics).",
    )
    phase_s: float = Field(
        0.0, ge=0, le=MAX_TIME_S, description="Time of the first sample, seconds."
    )
    health: SensorHealthConfig = Field(
        default_factory=SensorHealthConfig, description="Expected rate, budget, fault limits."
    )

    @field_validator("period_s")
    @classmethod
    def _period_in_range(cls, v: float | None) -> float | None:
        """``period_s`` in ``[MIN_PERIOD_S, MAX_TIME_S]``: a validator, not field bounds, so
        that it also holds where a plugin's config redeclares the field with its default."""
        if v is not None and not MIN_PERIOD_S <= v <= MAX_TIME_S:
            raise ValueError(f"must lie in [{MIN_PERIOD_S:g}, {MAX_TIME_S:g}] s, got {v:g}")
        return v


@dataclass
class SensorContext:
    """What a sensor may use: the simulated world (None on hardware), the vehicle's true pose
    (simulation only), a seeded random generator of its own (and the seed it came from), the
    grid size, the config folder (and :meth:`resolve_path` for paths in the sensor's config),
    the run's drop counter (readings a sensor refuses to post
    are counted there with their reason) and, in simulation, the vehicle itself (its true
    ``state``, for encoders)."""

    world: World | None
    true_pose: Callable[[int], Pose2D]
    rng: np.random.Generator
    grid_resolution_m: float
    config_dir: Path
    drops: DropCounter = field(default_factory=DropCounter)
    seed: int = 0
    vehicle: Vehicle | None = None
    paths: PathPolicy | None = None

    def resolve_path(self, value: str | Path, key: str) -> Path:
        """A path written in this sensor's config at ``key``, resolved against the config's
        folder and confined by the run's :class:`PathPolicy` (raises ``PathNotAllowed``, a
        ``ValueError``, when it leads outside)."""
        if self.paths is None:
            return (self.config_dir / Path(value)).resolve()
        return self.paths.resolve(value, key)


class LogicalSensor(ABC):
    """Base of every logical sensor; concrete classes are named qualifier + ``Sensor``."""

    kind: ClassVar[str]
    Config: ClassVar[type[SensorConfig]]
    consumes: ClassVar[tuple[str, ...]] = ()
    posts: ClassVar[tuple[str, ...]] = ()
    raw_readings: ClassVar[slice] = slice(None)
    """Which values of this sensor's :class:`RawReading` are measurements (the stuck-sensor
    check watches only these; status words and frame counters are not readings)."""

    def __init__(self, config: Any, context: SensorContext) -> None:
        self.config = config
        self.context = context
        self.name: str = config.name

    @property
    def period_ns(self) -> int | None:
        p = self.config.period_s
        return None if p is None else seconds_to_ns(p)

    @property
    def phase_ns(self) -> int:
        return seconds_to_ns(self.config.phase_s)

    def sensor_model(self) -> RangeSensorModel | None:
        """The declared model p(r|d) of the range readings this sensor posts, if any."""
        return None

    def mounting(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Beam origins ``(n, 2)`` m and directions ``(n,)`` rad in the vehicle frame."""
        return None

    def poll(self, stamp_ns: int) -> list[Posting]:
        """Take a reading at ``stamp_ns`` (called every period); returns (topic, observation)."""
        return []

    def consume(self, topic: str, obs: Observation) -> list[Posting]:
        """Handle an observation of a consumed topic, delivered in stamp order."""
        return []

    def poll_cost_ns(self) -> int | None:
        """What the last ``poll`` cost, ns, if the sensor measures it itself (a driver that
        waits on a device); None: the runner times the call (framework/health.py)."""
        return None

    def counters(self) -> dict[str, int]:
        """Sensor-specific counters for the summary (e.g. dropped bytes by reason)."""
        return {}

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release devices, threads and files."""
