"""The ``encoders`` plugin's hook implementations (entry point ``gridfuse.plugins``)."""

from __future__ import annotations

from typing import Any

from framework.hookspecs import hookimpl
from plugins.encoders.odometry import OdometrySensor
from plugins.encoders.steering import SteeringPotSensor
from plugins.encoders.wheel import WheelEncoderSensor


@hookimpl
def gridfuse_register_sensors(registry: Any) -> None:
    registry.add(WheelEncoderSensor)
    registry.add(SteeringPotSensor)
    registry.add(OdometrySensor)
