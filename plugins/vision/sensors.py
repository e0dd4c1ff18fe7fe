"""The vision plugin's logical sensor network (thesis 3.4.1; DESIGN "Logical sensors"):

- ``sl_camera``: the camera with its structured-light projector, a physical sensor. Backend
  ``sim`` renders the simulated world from the vehicle's true pose every ``period_s``
  (:mod:`plugins.vision.render`); it posts :class:`CameraFrame` on topic ``camera``.
- ``structured_light``: consumes one camera's frames, detects the stripes, triangulates
  them and posts the ranges on ``range`` (one beam per stripe pixel kept, from the camera's
  (x, y) on the vehicle at the pixel's bearing), declaring the triangulation model.
  Dropped stripe pixels are counted in the run's drops by reason (unit: stripe pixels):
  ``short_segment``, ``thick``, ``local_bump`` (spurious blobs), ``no_light_plane``,
  ``ambiguous_plane``, ``floor``, ``beyond_max_range``, ``duplicate_in_column``. It also
  consumes ``pose`` to find the vehicle pose at each image's stamp, and logs the images as
  snapshots; with ``composite`` set, the snapshots taken from one vantage point are also
  stitched into a cylindrical composite (fig. 3.38) and logged beside them.

Both read the same rig (``rig:``, a YAML file relative to the pipeline; null: the default).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.config.references import SENSOR_REFERENCE
from framework.observations import Observation, PoseObservation, RangeObservation
from framework.sensor_model_config import SensorModelConfig, build_sensor_model
from framework.sensor_models import RangeSensorModel
from framework.sensors import TOPIC_POSE, TOPIC_RANGE, LogicalSensor, Posting, SensorConfig
from plugins.vision.composite import VantageGroups, build_composite, log_composite
from plugins.vision.detector import StripeDetector
from plugins.vision.observations import TOPIC_CAMERA, CameraFrame
from plugins.vision.render import SceneLighting, StructuredLightRenderer
from plugins.vision.rig import load_rig
from plugins.vision.sensor_model import triangulation_model
from plugins.vision.snapshots import PoseBuffer, Snapshot, log_pinhole, log_snapshot
from plugins.vision.triangulation import DROP_REASONS, PointStatus, Triangulator

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class LightingConfig(BaseModel):
    """The simulated scene: obstacle height, albedos, ambient light, blur and noise."""

    model_config = STRICT
    obstacle_height_m: float = Field(1.0, gt=0, description="Height of every obstacle, m.")
    wall_albedo: float = Field(0.8, ge=0, le=1, description="Albedo of obstacle sides.")
    floor_albedo: float = Field(0.35, ge=0, le=1, description="Albedo of the floor.")
    ambient: float = Field(40.0, ge=0, description="Ambient light on white, grey levels.")
    blur_sigma_px: float = Field(0.8, ge=0, description="Optical blur (sigma), pixels.")
    noise_sigma: float = Field(2.0, ge=0, description="Read noise (sigma), grey levels.")

    def build(self) -> SceneLighting:
        return SceneLighting(**self.model_dump())


class StructuredLightCameraConfig(SensorConfig):
    kind: Literal["sl_camera"] = Field(description="Camera + light-plane projector (3.4.1).")
    backend: Literal["sim"] = Field("sim", description="Where frames come from.")
    period_s: float = Field(0.5, gt=0, description="Frame period, seconds.")
    rig: str | None = Field(None, description="Rig YAML (relative to the pipeline); null: default.")
    lighting: LightingConfig = Field(default_factory=LightingConfig, description="Sim scene.")


class StructuredLightCameraSensor(LogicalSensor):
    """Posts a :class:`CameraFrame` every ``period_s`` (sim: rendered at the true pose)."""

    kind = "sl_camera"
    Config = StructuredLightCameraConfig
    posts = (TOPIC_CAMERA,)

    def __init__(self, config: StructuredLightCameraConfig, context: Any) -> None:
        super().__init__(config, context)
        if context.world is None:
            raise ValueError(f"sensor {config.name!r}: backend 'sim' needs a 'world'")
        self.camera, self.projector = load_rig(_rig_path(config, context)).build()
        self.renderer = StructuredLightRenderer(
            context.world, self.camera, self.projector, config.lighting.build()
        )
        self.frames = 0

    def poll(self, stamp_ns: int) -> list[Posting]:
        image = self.renderer.render(self.context.true_pose(stamp_ns), self.context.rng)
        self.frames += 1
        return [(TOPIC_CAMERA, CameraFrame(stamp_ns, self.name, image=image))]

    def counters(self) -> dict[str, int]:
        return {"frames": self.frames}


class DetectorConfig(BaseModel):
    """Stripe detector parameters (:class:`plugins.vision.detector.StripeDetector`)."""

    model_config = STRICT
    tophat_px: int = Field(15, ge=3, description="Top-hat line height (ambient removal), px.")
    min_peak: float = Field(10.0, gt=0, description="Least stripe height, grey levels.")
    min_segment_px: int = Field(12, ge=1, description="Shortest stripe segment, columns.")
    max_fwhm_px: int = Field(4, ge=1, description="Widest stripe across (FWHM), pixels.")
    column_step_px: int = Field(4, ge=1, description="Keep one image column in this many.")
    support_run_px: int = Field(
        15, ge=1, description="Columns a stripe runs on continuously (blob rejection), px."
    )
    support_rows_px: int = Field(
        3, ge=0, description="Rows a stripe may drift up or down over that run, px."
    )
    min_support: float = Field(
        0.7, ge=0, le=1, description="Least share of a peak's height carried by the run."
    )

    def build(self) -> StripeDetector:
        return StripeDetector(**self.model_dump())


class CompositeConfig(BaseModel):
    """Composites of the snapshots taken from one vantage point, made during a run
    (:class:`plugins.vision.composite.VantageGroups`)."""

    model_config = STRICT
    vantage_radius_m: float = Field(
        0.5, gt=0, description="Snapshots whose camera centres lie this close to a group's "
        "first one, m, belong to its vantage point.",
    )  # fmt: skip
    min_snapshots: int = Field(2, ge=2, description="Smallest group made into a composite.")
    max_snapshots: int = Field(8, ge=2, description="A group is closed when this full.")
    surface_range_m: float = Field(
        3.0, gt=0, description="Radius of the cylinder the snapshots are warped onto, m."
    )

    @model_validator(mode="after")
    def _at_most_max(self) -> CompositeConfig:
        if self.min_snapshots > self.max_snapshots:
            raise ValueError(
                f"min_snapshots ({self.min_snapshots}) is more than max_snapshots "
                f"({self.max_snapshots}): no group could be made into a composite"
            )
        return self


class StructuredLightRangeConfig(SensorConfig):
    kind: Literal["structured_light"] = Field(description="Stripes -> ranges (3.4.1).")
    camera: str = Field(
        description="Name of the sl_camera sensor whose frames it reads.",
        json_schema_extra=SENSOR_REFERENCE,
    )
    rig: str | None = Field(None, description="Rig YAML (as the camera's); null: default.")
    detector: DetectorConfig = Field(default_factory=DetectorConfig, description="Detector.")
    max_range_m: float = Field(5.0, gt=0, description="Readings beyond are dropped, m.")
    floor_z_m: float = Field(0.02, description="Points this low or lower are floor, m.")
    subpixel_sigma_px: float = Field(
        0.25, gt=0, description="Stripe row error the model assumes, pixels (README)."
    )
    sigma0_m: float = Field(0.01, ge=0, description="Range sigma at zero range, m.")
    window_sigmas: float = Field(
        3.0, gt=0, description="Half-width of the model's pdf window, in sigmas."
    )
    model: SensorModelConfig | None = Field(
        None, description="p(r|d); null: from the triangulation geometry."
    )
    snapshot_every_n_frames: int | None = Field(
        1, ge=1, description="Log one image in this many to the recording; null: none."
    )
    composite: CompositeConfig | None = Field(
        None, description="Stitch the snapshots of each vantage point (fig. 3.38); null: no."
    )


class StructuredLightRangeSensor(LogicalSensor):
    """Camera frames in, range readings out (module doc)."""

    kind = "structured_light"
    Config = StructuredLightRangeConfig
    consumes = (TOPIC_CAMERA, TOPIC_POSE)
    posts = (TOPIC_RANGE,)

    def __init__(self, config: StructuredLightRangeConfig, context: Any) -> None:
        super().__init__(config, context)
        rig = load_rig(_rig_path(config, context))  # once, through the run's path policy
        self.camera, self.projector = rig.build()
        self.triangulator = Triangulator(
            self.camera, self.projector, rig.min_range_m, config.max_range_m, config.floor_z_m
        )
        self.triangulator.check_bands()
        self.detector = config.detector.build()
        q = context.grid_resolution_m
        self._model: RangeSensorModel = (
            triangulation_model(
                self.camera,
                self.projector,
                q,
                config.subpixel_sigma_px,
                config.sigma0_m,
                config.window_sigmas,
            )
            if config.model is None
            else build_sensor_model(config.model, q)
        )
        self.frames = 0
        self.points = 0
        self._poses = PoseBuffer()
        self._pending: list[CameraFrame] = []
        self._stream: Any = None
        self._map_pose: Any = None
        self.composites = 0
        c = config.composite
        self._groups = (
            None if c is None else VantageGroups(c.vantage_radius_m, c.min_snapshots,
                                                 c.max_snapshots)
        )  # fmt: skip

    def sensor_model(self) -> RangeSensorModel:
        return self._model

    def mounting(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.camera.mount
        return np.array([c.position_m[:2]]), np.array([c.yaw_rad])

    # -- recording ------------------------------------------------------------------------
    def bind_recorder(self, recorder: Any) -> None:
        """Called by the runner with its recorder before the first step: snapshots go to
        its rerun stream (``recorder.stream``; None when not recording)."""
        self._stream = getattr(recorder, "stream", None)
        # snapshots are drawn over the map: in its frame (the fusion may re-register views)
        self._map_pose = getattr(recorder, "map_pose", None)
        if self._stream is not None and self.config.snapshot_every_n_frames is not None:
            log_pinhole(self._stream, self.name, self.camera)

    def _log_ready_snapshots(self) -> None:
        last = self._poses.last_stamp
        while self._pending and last is not None and self._pending[0].stamp_ns <= last:
            frame = self._pending.pop(0)
            pose = self._poses.at(frame.stamp_ns)
            if pose is None:  # older than every pose kept
                self.context.drops.add(self.name, "snapshot_no_pose")
                continue
            if self._map_pose is not None:
                pose = self._map_pose(pose)
            snap = Snapshot(frame.stamp_ns, frame.image, self.camera, pose)
            log_snapshot(self._stream, self.name, snap)
            if self._groups is not None:
                self._log_composite(self._groups.add(snap))

    def _log_composite(self, group: list[Snapshot] | None) -> None:
        if group is None:
            return
        assert self.config.composite is not None
        comp = build_composite(group, surface_range_m=self.config.composite.surface_range_m)
        log_composite(self._stream, self.name, comp)
        self.composites += 1

    def close(self) -> None:
        """The last vantage point's composite, if its group is large enough."""
        if self._stream is not None and self._groups is not None:
            self._log_composite(self._groups.flush())

    # -- the logical sensor -----------------------------------------------------------------
    def consume(self, topic: str, obs: Observation) -> list[Posting]:
        if topic == TOPIC_POSE and isinstance(obs, PoseObservation):
            self._poses.add(obs.stamp_ns, obs.pose)
            self._log_ready_snapshots()
            return []
        if not isinstance(obs, CameraFrame) or obs.source != self.config.camera:
            return []
        self.frames += 1
        every = self.config.snapshot_every_n_frames
        if self._stream is not None and every is not None and (self.frames - 1) % every == 0:
            self._pending.append(obs)
            self._log_ready_snapshots()
        view = self.view(obs.stamp_ns, obs.image)
        return [] if view is None else [(TOPIC_RANGE, view)]

    def view(self, stamp_ns: int, image: np.ndarray) -> RangeObservation | None:
        """The sensor view of one frame (None if no stripe pixel survives); drops counted."""
        det = self.detector.detect(image)
        drops = self.context.drops
        for reason, n in det.rejected.items():
            if n:
                drops.add(self.name, reason, n)
        tri = self.triangulator.triangulate(det.pixels)
        for status, reason in DROP_REASONS.items():
            n = int((tri.status == status).sum())
            if n:
                drops.add(self.name, reason, n)
        ok = tri.status == PointStatus.OK
        ok &= ~_duplicates(det.pixels[:, 0], tri.plane, ok)
        n_dup = int(((tri.status == PointStatus.OK) & ~ok).sum())
        if n_dup:
            drops.add(self.name, "duplicate_in_column", n_dup)
        n = int(ok.sum())
        self.points += n
        if n == 0:
            return None
        origin = np.asarray(self.camera.mount.position_m[:2], np.float64)
        return RangeObservation(
            stamp_ns,
            self.name,
            origins_m=np.repeat(origin[None, :], n, axis=0),
            angles_rad=tri.bearing_rad[ok],
            ranges_m=tri.range_m[ok],
            valid=np.ones(n, dtype=bool),
        )

    def counters(self) -> dict[str, int]:
        counters = {"frames": self.frames, "points": self.points}
        if self._groups is not None:
            counters["composites"] = self.composites
        return counters


def _duplicates(columns: np.ndarray, plane: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Points sharing an image column and a light plane with another kept point: a plane
    lights one point per column, so none of them can be trusted."""
    key = np.where(ok, np.rint(columns).astype(np.int64) * 64 + plane, -1)
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    return ok & (counts[inverse] > 1)


def _rig_path(config: Any, context: Any) -> Path | None:
    """The rig file of ``config.rig``, resolved and confined by the run's path policy."""
    return None if config.rig is None else context.resolve_path(config.rig, "rig")
