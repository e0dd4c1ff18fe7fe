"""The ``ir_pentax`` plugin's hook implementations (entry point ``gridfuse.plugins``)."""

from __future__ import annotations

from typing import Any

from framework.hookspecs import hookimpl
from plugins.ir_pentax.array import PentaxArraySensor
from plugins.ir_pentax.calibrate_cli import COMMAND as CALIBRATE
from plugins.ir_pentax.emulate_cli import COMMAND as EMULATE
from plugins.ir_pentax.rotary import RotaryIRSensor


@hookimpl
def gridfuse_register_sensors(registry: Any) -> None:
    registry.add(RotaryIRSensor)
    registry.add(PentaxArraySensor)


@hookimpl
def gridfuse_register_commands(registry: Any) -> None:
    registry.add(CALIBRATE)
    registry.add(EMULATE)
