"""The ``vehicle`` plugin's hook implementations (entry point ``gridfuse.plugins``)."""

from __future__ import annotations

from typing import Any

from framework.hookspecs import hookimpl
from plugins.vehicle.sim_vehicle import CarLikeVehicle


@hookimpl
def gridfuse_register_vehicles(registry: Any) -> None:
    registry.add(CarLikeVehicle)
