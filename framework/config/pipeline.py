"""The pipeline YAML model. Sections whose type is pluggable (``vehicle``, ``sensors``,
``fusion``, ``decision``) are discriminated unions on ``kind`` built from the registry after
the plugins load, so an unknown kind is reported with the valid choices."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from framework.observations import MAX_TIME_S, seconds_to_ns
from framework.registry import Registry

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class GridConfig(BaseModel):
    model_config = STRICT
    resolution_m: float = Field(0.1, gt=0, description="Cell side D in metres (3.4.5: 0.1).")
    width_cells: int = Field(250, gt=0, le=20000, description="Cells along world x.")
    height_cells: int = Field(200, gt=0, le=20000, description="Cells along world y.")
    origin_m: tuple[float, float] = Field(
        (0.0, 0.0), description="World position of the lower-left corner of cell (0, 0), m."
    )
    prior: float = Field(0.5, gt=0, lt=1, description="Initial P(occ) of every cell (3.3.2).")
    clamp: tuple[float, float] = Field(
        (0.001, 0.999), description="P(occ) limits no cell may pass (no cell becomes certain)."
    )

    @model_validator(mode="after")
    def _clamp_around_prior(self) -> GridConfig:
        lo, hi = self.clamp
        if not 0 < lo < self.prior < hi < 1:
            raise ValueError(
                f"need 0 < clamp[0] < prior < clamp[1] < 1, got {lo}, {self.prior}, {hi}"
            )
        return self


class RunConfig(BaseModel):
    model_config = STRICT
    duration_s: float = Field(
        gt=0, le=MAX_TIME_S, description="Simulated time to run, seconds: [0, duration)."
    )
    clock: Literal["simulated", "wall"] = Field(
        "simulated", description="simulated: as fast as possible; wall: paced to real time."
    )
    seed: int = Field(0, ge=0, description="Seed of every random generator in the run.")
    latency_s: float = Field(
        0.0,
        ge=0,
        le=MAX_TIME_S,
        description="Reorder window of the blackboard: observations are held this "
        "long so late arrivals can be put back in stamp order.",
    )
    max_buffer: int = Field(10_000, gt=0, description="Bound of each blackboard topic buffer.")
    pose_hold_s: float = Field(
        0.0,
        ge=0,
        le=MAX_TIME_S,
        description="How far past the last pose sample a stamp may be registered.",
    )


class RecordingConfig(BaseModel):
    """What goes to rerun, and how often (docs/recording.md). A step is one clock tick."""

    model_config = STRICT
    maps_every_n_steps: int = Field(
        1, gt=0, description="Log every map and the global decision every N steps (+ last)."
    )
    beams: bool = Field(True, description="Log every beam and its pdf window.")
    raw: bool = Field(True, description="Log the raw readings.")
    vehicle_state: bool = Field(
        True, description="Log the vehicle's speed (m/s) and steering angle (deg) every step."
    )
    local_map_every_n_steps: int | None = Field(
        5, gt=0, description="Log the local map in the vehicle frame every N steps; null: never."
    )
    depth_of_view_m: float = Field(
        5.0, gt=0, le=50, description="How far ahead of the vehicle the local map reaches, m."
    )
    local_map_half_width_m: float = Field(
        2.5, gt=0, le=50, description="How far the local map reaches either side, m."
    )
    objects_every_n_maps: int | None = Field(
        1,
        gt=0,
        description="Log the objects of the decided global map with every Nth logging of "
        "the maps (+ last); null: never. Finding them takes ~25 ms on a 250 x 200 grid.",
    )
    object_height_m: float = Field(
        0.5, gt=0, le=10, description="Height of the objects' wire frames in the 3D view, m."
    )
    checkpoint_every_s: float | None = Field(
        10.0,
        gt=0,
        description="Close the file in parts every N s of wall time, so a killed run loses at "
        "most N s (framework/recording_checkpoints.py); null: one file, readable only once "
        "the run closes it.",
    )


class SnapshotConfig(BaseModel):
    model_config = STRICT
    label: str = Field(description="Name in the summary, e.g. '2 turns'.")
    at_s: float = Field(
        gt=0, le=MAX_TIME_S, description="Evaluated on everything stamped before this time, s."
    )


class RadialProfileConfig(BaseModel):
    model_config = STRICT
    center_m: tuple[float, float] = Field((0.0, 0.0), description="Ring centre, metres.")
    ring_width_m: float = Field(0.1, gt=0, description="Width of each ring, metres.")
    max_radius_m: float = Field(2.0, gt=0, description="Outer radius of the last ring, metres.")
    snapshots: list[SnapshotConfig] = Field(
        default_factory=list, description="Times at which to take the profile (end always)."
    )


class ReportConfig(BaseModel):
    model_config = STRICT
    radial_profile: RadialProfileConfig | None = Field(
        None, description="Mean P(occ) in rings around a point (fig. 3.34)."
    )


class PipelineBase(BaseModel):
    model_config = STRICT
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", description="Run name: runs/<name>.rrd.")
    description: str = Field("", description="What this pipeline shows.")
    world: str | None = Field(None, description="World YAML, relative to this file's folder.")
    grid: GridConfig = Field(default_factory=GridConfig, description="The global map's lattice.")
    run: RunConfig = Field(description="Clock, duration, seed.")
    recording: RecordingConfig = Field(default_factory=RecordingConfig, description="rerun.")
    report: ReportConfig = Field(default_factory=ReportConfig, description="Summary metrics.")

    @model_validator(mode="after")
    def _unique_sensor_names(self) -> PipelineBase:
        names = [s.name for s in getattr(self, "sensors", [])]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"sensor names must be unique; repeated: {', '.join(dupes)}")
        return self


def pipeline_model(registry: Registry) -> type[PipelineBase]:
    """The concrete pipeline model for the kinds this registry holds."""
    return create_model(  # type: ignore[no-any-return, call-overload]
        "PipelineConfig",
        __base__=PipelineBase,
        vehicle=(
            registry.vehicles.config_union(),
            Field(default_factory=_default_vehicle(registry), description="Simulated vehicle."),
        ),
        sensors=(
            list[registry.sensors.config_union()],  # type: ignore[misc]
            Field(min_length=1, description="Logical sensors, each with a unique name."),
        ),
        fusion=(registry.fusion.config_union(), Field(description="Fusion strategy.")),
        decision=(
            registry.decisions.config_union(),
            Field(default_factory=_default_decision(registry), description="Decision rule."),
        ),
    )


def _default_vehicle(registry: Registry) -> Any:
    return lambda: registry.vehicles.get("static").Config(kind="static")


def _default_decision(registry: Registry) -> Any:
    return lambda: registry.decisions.get("map").Config(kind="map")


def times_past_the_end(config: PipelineBase) -> list[tuple[tuple[str | int, ...], str]]:
    """``(loc, message)`` for every time that would never take effect: a snapshot after
    ``run.duration_s`` (one at the end is taken as the run closes), the first sample of a
    sampled sensor at or after it (the run covers ``[0, duration)``)."""
    end = config.run.duration_s
    end_ns = seconds_to_ns(end)  # compared in the runner's own integer ns
    out: list[tuple[tuple[str | int, ...], str]] = []
    profile = config.report.radial_profile
    for i, snap in enumerate(profile.snapshots if profile is not None else []):
        if seconds_to_ns(snap.at_s) > end_ns:
            out.append((("report", "radial_profile", "snapshots", i, "at_s"),
                        f"{snap.at_s:g} s is after the run's end ({end:g} s): the snapshot "
                        "would never be taken"))  # fmt: skip
    for i, sensor in enumerate(getattr(config, "sensors", [])):
        if sensor.period_s is not None and seconds_to_ns(sensor.phase_s) >= end_ns:
            out.append((("sensors", i, "phase_s"),
                        f"{sensor.phase_s:g} s is not before the run's end ({end:g} s): "
                        f"sensor {sensor.name!r} would never be polled"))  # fmt: skip
    return out


def load_pipeline(path: str | Path, registry: Registry) -> PipelineBase:
    """Read and validate a pipeline file; raises ``ConfigError`` with FILE:LINE:COL issues,
    among them every field that names a sensor the pipeline does not have
    (:mod:`framework.config.references`) and every time past the run's end
    (:func:`times_past_the_end`)."""
    from framework.config.errors import ConfigError, ConfigIssue
    from framework.config.loader import validate
    from framework.config.references import unknown_references
    from framework.config.yaml_source import read_yaml

    doc = read_yaml(path)
    config = validate(pipeline_model(registry), doc)
    names = [s.name for s in getattr(config, "sensors", [])]
    issues = []
    for loc, message in [*unknown_references(config, names), *times_past_the_end(config)]:
        where = doc.locate(loc)
        dotted = ".".join(str(part) for part in where.path)
        issues.append(ConfigIssue(str(doc.path), where.line, where.column, dotted, message))
    if issues:
        raise ConfigError(issues)
    return config
