"""Tests of plugins/encoders, and the small fake vehicles they drive (no dependence on the
``car_like`` vehicle plugin): :class:`ArcVehicle` rolls at a constant speed and steering
angle along the exact bicycle-model arc about its rear axle, written in closed form here
(``R = L / tan(delta)``), independently of the odometry's own step."""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from statistics import NormalDist
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from framework.assembly import sensor_rng
from framework.blackboard import DropCounter
from framework.geometry import Pose2D
from framework.observations import NS_PER_S, PoseObservation
from framework.sensors import LogicalSensor, SensorContext
from framework.vehicles import Vehicle, VehicleState
from plugins.encoders.odometry import OdometryConfig, OdometrySensor
from plugins.encoders.steering import SteeringPotConfig, SteeringPotSensor
from plugins.encoders.wheel import WheelEncoderConfig, WheelEncoderSensor

WHEELBASE_M = 0.90


class ArcVehicleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["test_arc"] = Field(description="Constant speed and steering (a test fake).")
    speed_m_s: float = Field(1.0, description="Signed speed of the rear axle, m/s.")
    steering_deg: float = Field(0.0, description="Front-wheel angle, degrees, positive left.")
    wheelbase_m: float = Field(WHEELBASE_M, gt=0, description="Wheelbase, metres.")
    start: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="x, y, heading deg.")


def arc_pose(start: Pose2D, s_m: float, steering_rad: float, wheelbase_m: float) -> Pose2D:
    """Closed form: the rear axle after rolling ``s_m`` along the arc of radius L/tan(delta)."""
    if steering_rad == 0.0:
        c, s = math.cos(start.theta), math.sin(start.theta)
        return Pose2D(start.x + s_m * c, start.y + s_m * s, start.theta)
    r = wheelbase_m / math.tan(steering_rad)
    th = start.theta + s_m / r
    return Pose2D(
        start.x + r * (math.sin(th) - math.sin(start.theta)),
        start.y - r * (math.cos(th) - math.cos(start.theta)),
        th,
    )


class ArcVehicle(Vehicle):
    kind = "test_arc"
    Config = ArcVehicleConfig

    def __init__(self, config: ArcVehicleConfig) -> None:
        super().__init__(config)
        x, y, th = config.start
        self.start = Pose2D(x, y, math.radians(th))
        self.steering_rad = math.radians(config.steering_deg)

    def advance_to(self, stamp_ns: int) -> None:
        return None

    def travel_m(self, stamp_ns: int) -> float:
        return self.config.speed_m_s * stamp_ns / NS_PER_S

    def true_pose(self, stamp_ns: int) -> Pose2D:
        s = self.travel_m(stamp_ns)
        return arc_pose(self.start, s, self.steering_rad, self.config.wheelbase_m)

    def state(self, stamp_ns: int) -> VehicleState:
        s = self.travel_m(stamp_ns)
        return VehicleState(
            stamp_ns, self.true_pose(stamp_ns), self.config.speed_m_s, self.steering_rad, s
        )


def context(vehicle: Vehicle | None, name: str, seed: int = 0) -> SensorContext:
    """A sensor's context as the assembly would build it (rng from the seed and the name)."""
    true_pose = vehicle.true_pose if vehicle is not None else (lambda t: Pose2D(0.0, 0.0, 0.0))
    return SensorContext(
        world=None,
        true_pose=true_pose,
        rng=sensor_rng(seed, name),
        grid_resolution_m=0.1,
        config_dir=Path("."),
        drops=DropCounter(),
        vehicle=vehicle,
    )


def make_sensors(
    vehicle: Vehicle,
    seed: int = 0,
    wheel: dict[str, Any] | None = None,
    steering: dict[str, Any] | None = None,
    odometry: dict[str, Any] | None = None,
) -> tuple[WheelEncoderSensor, SteeringPotSensor, OdometrySensor]:
    """The three sensors with the given config overrides (odometry starts at the true pose)."""
    w = WheelEncoderSensor(
        WheelEncoderConfig(name="wheel", kind="wheel_encoder", **(wheel or {})),
        context(vehicle, "wheel", seed),
    )
    s = SteeringPotSensor(
        SteeringPotConfig(name="steer", kind="steering_pot", **(steering or {})),
        context(vehicle, "steer", seed),
    )
    o = OdometrySensor(
        OdometryConfig(name="odo", kind="odometry", **{"start": "true_pose", **(odometry or {})}),
        context(vehicle, "odo", seed),
    )
    return w, s, o


def drive(
    physical: Iterable[LogicalSensor], consumers: Iterable[LogicalSensor], n_ticks: int
) -> list[PoseObservation]:
    """Poll the physical sensors on their periods for ``n_ticks`` of the fastest one and hand
    every posting to each consumer in stamp order, topics alphabetical on equal stamps (the
    runner's delivery order, without a blackboard). Returns the poses posted."""
    phys = list(physical)
    cons = list(consumers)
    tick = min(p.period_ns for p in phys)  # type: ignore[type-var]
    poses: list[PoseObservation] = []
    for k in range(n_ticks):
        stamp = k * tick
        posted = []
        for p in phys:
            if (stamp - p.phase_ns) % p.period_ns == 0:  # type: ignore[operator]
                posted += p.poll(stamp)
        posted.sort(key=lambda e: e[0])
        for topic, obs in posted:
            for c in cons:
                for _, out in c.consume(topic, obs):
                    if isinstance(out, PoseObservation) and out.source == c.name:
                        poses.append(out)
    return poses


def chi2_quantile(p: float, dof: int) -> float:
    """The ``p`` quantile of chi-square with ``dof`` degrees of freedom (Wilson-Hilferty:
    ``dof * (1 - a + z_p sqrt(a))^3``, ``a = 2 / (9 dof)``; for dof >= 100 within 0.05 % of
    the exact quantile between the 0.05 % and 99.95 % levels)."""
    a = 2.0 / (9.0 * dof)
    return dof * (1.0 - a + NormalDist().inv_cdf(p) * math.sqrt(a)) ** 3
