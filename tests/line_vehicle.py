"""A test vehicle shared by the end-to-end tests: drives along +x at a constant speed."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from framework.geometry import Pose2D
from framework.vehicles import Vehicle, VehicleState


class LineVehicleConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["test_line"] = Field(description="Drives along +x at constant speed.")
    speed_m_s: float = Field(0.5, description="m/s")


class LineVehicle(Vehicle):
    """At ``x = -0.5 + speed * t`` (metres, t in seconds), ``y = 0``, heading 0."""

    kind = "test_line"
    Config = LineVehicleConfig

    def advance_to(self, stamp_ns: int) -> None:
        return None

    def true_pose(self, stamp_ns: int) -> Pose2D:
        return Pose2D(-0.5 + self.config.speed_m_s * stamp_ns * 1e-9, 0.0, 0.0)

    def state(self, stamp_ns: int) -> VehicleState:
        return VehicleState(stamp_ns, self.true_pose(stamp_ns), speed_m_s=self.config.speed_m_s)
