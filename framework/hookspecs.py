"""The gridfuse hook specifications (pluggy). Every hook is named ``gridfuse_*``.

Plugins contribute component types through registry objects passed into the hooks (tox's
pattern): ``registry.add(MySensor)``. Hooks return nothing. Each is called once, after all
plugins are loaded, in registration order (see ``framework.plugin_manager``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pluggy

PROJECT = "gridfuse"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

if TYPE_CHECKING:
    from framework.registry import CommandRegistry, KindRegistry


@hookspec
def gridfuse_register_sensors(registry: KindRegistry[Any]) -> None:
    """Add logical sensor classes (subclasses of ``framework.sensors.LogicalSensor``).

    ``registry``: the sensor registry; call ``registry.add(cls)`` once per sensor kind.
    Called once at start-up, before any pipeline is validated.
    """


@hookspec
def gridfuse_register_vehicles(registry: KindRegistry[Any]) -> None:
    """Add simulated vehicle classes (subclasses of ``framework.vehicles.Vehicle``).

    ``registry``: the vehicle registry; call ``registry.add(cls)``. Called once at start-up.
    """


@hookspec
def gridfuse_register_fusion_strategies(registry: KindRegistry[Any]) -> None:
    """Add fusion strategies (subclasses of ``framework.fusion.FusionStrategy``).

    ``registry``: the fusion registry; call ``registry.add(cls)``. Called once at start-up.
    """


@hookspec
def gridfuse_register_decision_rules(registry: KindRegistry[Any]) -> None:
    """Add decision rules (subclasses of ``framework.decisions.DecisionRule``).

    ``registry``: the decision-rule registry; call ``registry.add(cls)``. Called once.
    """


@hookspec
def gridfuse_register_commands(registry: CommandRegistry) -> None:
    """Add ``gridfuse`` subcommands (``framework.registry.Command``: name, help, configure,
    run), e.g. a device emulator or a calibration tool.

    ``registry``: the command registry; call ``registry.add(Command(...))``. Called once at
    start-up, before the command line is parsed.
    """


HOOKS_BY_CATEGORY = {
    "commands": "gridfuse_register_commands",
    "sensors": "gridfuse_register_sensors",
    "vehicles": "gridfuse_register_vehicles",
    "fusion": "gridfuse_register_fusion_strategies",
    "decisions": "gridfuse_register_decision_rules",
}
