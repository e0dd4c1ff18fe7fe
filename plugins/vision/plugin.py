"""The ``vision`` plugin's hook implementations (entry point ``gridfuse.plugins``)."""

from __future__ import annotations

from typing import Any

from framework.hookspecs import hookimpl
from plugins.vision.calibrate_cli import COMMAND as CALIBRATE_CAMERA
from plugins.vision.sensors import StructuredLightCameraSensor, StructuredLightRangeSensor


@hookimpl
def gridfuse_register_sensors(registry: Any) -> None:
    registry.add(StructuredLightCameraSensor)
    registry.add(StructuredLightRangeSensor)


@hookimpl
def gridfuse_register_commands(registry: Any) -> None:
    registry.add(CALIBRATE_CAMERA)
