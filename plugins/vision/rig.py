"""The structured-light rig in YAML: the camera (intrinsics, distortion, mounting) and the
projector (light planes, pose relative to the camera). Units in field names; angles in
degrees in YAML, radians inside.

Defaults (chosen; the thesis gives no figures for its vision system): a 640 x 480 camera
with a 65 degree horizontal field of view (fx = fy = 500 px) and mild barrel distortion, at
0.45 m above the floor just behind the vehicle's front edge, looking ahead, level; the
projector 0.10 m below it (a vertical baseline) with two light planes, level and 20 degrees
up, fanned +-40 degrees. With a 0.3 m near limit the two stripes' image bands are disjoint.
"""

from __future__ import annotations

import math
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from plugins.vision.camera import CameraModel, CameraMount, Intrinsics
from plugins.vision.projector import LightPlaneProjector

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class CameraConfig(BaseModel):
    """Pinhole intrinsics (pixels), distortion (OpenCV) and mounting of the camera."""

    model_config = STRICT
    width_px: int = Field(640, gt=0, description="Image width, pixels.")
    height_px: int = Field(480, gt=0, description="Image height, pixels.")
    fx_px: float = Field(500.0, gt=0, description="Focal length along x, pixels.")
    fy_px: float = Field(500.0, gt=0, description="Focal length along y, pixels.")
    cx_px: float | None = Field(None, description="Principal point x, pixels; null: centre.")
    cy_px: float | None = Field(None, description="Principal point y, pixels; null: centre.")
    distortion: tuple[float, float, float, float, float] = Field(
        (-0.05, 0.01, 0.0, 0.0, 0.0), description="OpenCV k1, k2, p1, p2, k3."
    )
    position_m: tuple[float, float, float] = Field(
        (-0.05, 0.0, 0.45), description="Optical centre on the vehicle: x fwd, y left, z up, m."
    )
    yaw_deg: float = Field(0.0, description="Heading of the optical axis, degrees CCW.")
    pitch_deg: float = Field(0.0, ge=-60, le=60, description="Tilt, degrees; positive down.")

    def build(self) -> CameraModel:
        cx = (self.width_px - 1) / 2.0 if self.cx_px is None else self.cx_px
        cy = (self.height_px - 1) / 2.0 if self.cy_px is None else self.cy_px
        k = Intrinsics(
            self.width_px, self.height_px, self.fx_px, self.fy_px, cx, cy, self.distortion
        )
        mount = CameraMount(
            self.position_m, math.radians(self.yaw_deg), math.radians(self.pitch_deg)
        )
        return CameraModel(k, mount)


class ProjectorConfig(BaseModel):
    """The light planes and their pose relative to the camera (the baseline)."""

    model_config = STRICT
    baseline_m: tuple[float, float, float] = Field(
        (0.0, 0.0, -0.10), description="Projector centre minus camera centre, vehicle axes, m."
    )
    yaw_deg: float | None = Field(None, description="Projector heading; null: the camera's.")
    pitch_deg: float = Field(0.0, ge=-60, le=60, description="Tilt, degrees; positive down.")
    elevations_deg: list[float] = Field(
        [0.0, 20.0], min_length=1, description="Elevation of each light plane, degrees."
    )
    half_fan_deg: float = Field(40.0, gt=0, le=89, description="Fan half-width, degrees.")
    thickness_deg: float = Field(0.12, gt=0, description="Plane thickness (sigma), degrees.")
    power: float = Field(180.0, gt=0, description="Irradiance at 1 m, grey levels.")
    falloff: float = Field(1.0, ge=0, description="Irradiance ~ (1 m / distance) ** falloff.")

    def build(self, camera: CameraModel) -> LightPlaneProjector:
        c = camera.mount.position_m
        pos = (c[0] + self.baseline_m[0], c[1] + self.baseline_m[1], c[2] + self.baseline_m[2])
        yaw = camera.mount.yaw_rad if self.yaw_deg is None else math.radians(self.yaw_deg)
        return LightPlaneProjector(
            pos,
            tuple(math.radians(a) for a in self.elevations_deg),
            yaw_rad=yaw,
            pitch_rad=math.radians(self.pitch_deg),
            half_fan_rad=math.radians(self.half_fan_deg),
            thickness_rad=math.radians(self.thickness_deg),
            power=self.power,
            falloff=self.falloff,
        )


class RigConfig(BaseModel):
    """A rig file (``rig:`` of the vision sensors, or what ``calibrate-camera`` writes)."""

    model_config = STRICT
    camera: CameraConfig = Field(default_factory=CameraConfig, description="The camera.")
    projector: ProjectorConfig = Field(
        default_factory=ProjectorConfig, description="The light-plane projector."
    )
    min_range_m: float = Field(
        0.3, gt=0, description="Near limit: nothing closer (makes plane identity unique)."
    )

    def build(self) -> tuple[CameraModel, LightPlaneProjector]:
        cam = self.camera.build()
        return cam, self.projector.build(cam)


def load_rig(path: str | Path | None, config_dir: Path | None = None) -> RigConfig:
    """The rig in ``path`` (relative to ``config_dir``), or the default rig for None.
    Errors name the file, line and column."""
    if path is None:
        return RigConfig()
    from framework.config.loader import load

    p = Path(path)
    if config_dir is not None and not p.is_absolute():
        p = config_dir / p
    return load(RigConfig, p)
