"""The ``ir_pentax`` plugin's hook implementations (entry point ``gridfuse.plugins``)."""

from __future__ import annotations

from typing import Any

from framework.hookspecs import hookimpl
from plugins.ir_pentax.rotary import RotaryIRSensor


@hookimpl
def gridfuse_register_sensors(registry: Any) -> None:
    registry.add(RotaryIRSensor)
