"""Turning a validated pipeline config into live components (world, vehicle, sensors,
fusion, decision rule). Validation is pure; this is the step that constructs things."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from framework.blackboard import DropCounter
from framework.config.errors import ConfigError
from framework.config.paths import PathNotAllowed, PathPolicy
from framework.config.pipeline import PipelineBase
from framework.decisions import DecisionRule
from framework.fusion.base import FusionStrategy
from framework.fusion.wheel_scale import WheelScaleFusion
from framework.grid import GridGeometry, OccupancyGrid
from framework.registry import Registry
from framework.sensor_models import RangeSensorModel
from framework.sensors import LogicalSensor, SensorContext
from framework.vehicles import Vehicle


class AssemblyError(ValueError):
    """A component could not be built; the message names the section and sensor."""


@dataclass
class Assembly:
    config: PipelineBase
    config_dir: Path
    world: Any
    vehicle: Vehicle
    sensors: list[LogicalSensor]
    models: dict[str, RangeSensorModel]
    fusion: FusionStrategy
    decision: DecisionRule
    drops: DropCounter
    geometry: GridGeometry


def grid_geometry(config: PipelineBase) -> GridGeometry:
    g = config.grid
    return GridGeometry(g.resolution_m, g.width_cells, g.height_cells, *g.origin_m)


def sensor_rng(seed: int, name: str) -> np.random.Generator:
    """A generator per sensor, fixed by the run seed and the sensor's name (not its order)."""
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


def assemble(
    config: PipelineBase,
    registry: Registry,
    config_path: Path,
    *,
    paths: PathPolicy | None = None,
) -> Assembly:
    """Build every component of ``config``; raises :class:`AssemblyError` naming the part.

    Paths in the config resolve against its folder and are confined by ``paths`` (default:
    :meth:`PathPolicy.for_config`, the config's folder and the working directory)."""
    policy = PathPolicy.for_config(Path(config_path)) if paths is None else paths
    config_dir = policy.config_dir
    world = None
    if config.world is not None:
        from framework.sim.world import load_world

        try:
            world_path = policy.resolve(config.world, "world")
        except PathNotAllowed as exc:
            raise AssemblyError(str(exc)) from exc
        try:
            world = load_world(world_path)
        except (ConfigError, OSError, ValueError) as exc:  # its own file:line:col, or the OS's
            raise AssemblyError(f"world: {exc}") from exc
    vehicle = registry.vehicles.get(config.vehicle.kind)(config.vehicle)  # type: ignore[attr-defined]
    if world is not None:
        vehicle.bind_world(world)
    geometry = grid_geometry(config)
    drops = DropCounter()
    sensors, models = _build_sensors(config, registry, world, vehicle, geometry, policy, drops)
    g = config.grid

    def make_grid() -> OccupancyGrid:
        return OccupancyGrid(geometry, g.prior, g.clamp[0], g.clamp[1])

    fusion_cls = registry.fusion.get(config.fusion.kind)  # type: ignore[attr-defined]
    try:
        if config.fusion.wheel_scale is None:
            fusion = fusion_cls(config.fusion, make_grid, models, drops)
        else:
            fusion = WheelScaleFusion(config.fusion, make_grid, models, drops)
    except Exception as exc:  # the sensors hold ports and threads: close them first
        what = "" if isinstance(exc, ValueError) else f"fusion: {type(exc).__name__}: "
        raise _abandon(sensors, f"{what}{exc}") from exc
    try:
        decision = registry.decisions.get(config.decision.kind).from_config(config.decision)  # type: ignore[attr-defined]
    except Exception as exc:
        raise _abandon(sensors, f"decision: {type(exc).__name__}: {exc}") from exc
    return Assembly(
        config, config_dir, world, vehicle, sensors, models, fusion, decision, drops, geometry
    )


def _build_sensors(
    config: PipelineBase,
    registry: Registry,
    world: Any,
    vehicle: Vehicle,
    geometry: GridGeometry,
    paths: PathPolicy,
    drops: DropCounter,
) -> tuple[list[LogicalSensor], dict[str, RangeSensorModel]]:
    sensors: list[LogicalSensor] = []
    models: dict[str, RangeSensorModel] = {}
    for i, scfg in enumerate(config.sensors):  # type: ignore[attr-defined]
        context = SensorContext(
            world=world,
            true_pose=vehicle.true_pose,
            rng=sensor_rng(config.run.seed, scfg.name),
            grid_resolution_m=geometry.resolution_m,
            config_dir=paths.config_dir,
            drops=drops,
            paths=paths,
            vehicle=vehicle,
            seed=zlib.crc32(f"{config.run.seed}/{scfg.name}".encode()),
        )
        sensor = None
        try:
            sensor = registry.sensors.get(scfg.kind)(scfg, context)
            model = sensor.sensor_model()
        except Exception as exc:  # a bad file it reads (ConfigError) or a plugin's own bug
            what = "" if isinstance(exc, ConfigError | OSError | ValueError) else (
                f"{type(exc).__name__} in its plugin: ")  # fmt: skip
            built = [*sensors, *([] if sensor is None else [sensor])]
            raise _abandon(
                built, f"sensors.{i} ({scfg.name!r}, kind {scfg.kind!r}): {what}{exc}"
            ) from exc
        sensors.append(sensor)
        if model is not None:
            models[sensor.name] = model
    return sensors, models


def _abandon(sensors: list[LogicalSensor], message: str) -> AssemblyError:
    """The error to raise for an assembly that failed with ``message``, once every sensor
    built so far is closed (they hold ports and threads). A ``close`` that raises too
    neither keeps the others open nor replaces the failure: it is added to the message."""
    failed = []
    for sensor in sensors:
        try:
            sensor.close()
        except Exception as exc:  # noqa: BLE001 - reported with the assembly's own error
            failed.append(f"{sensor.name}: {type(exc).__name__}: {exc}")
    if failed:
        message += f" (closing the sensors failed too: {'; '.join(failed)})"
    return AssemblyError(message)
