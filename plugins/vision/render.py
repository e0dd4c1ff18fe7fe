"""The simulated camera: greyscale images of the simulated world lit by the light planes.

The world of ``framework/sim`` is 2D; here its obstacles are vertical extrusions of
``obstacle_height_m`` standing on a floor plane (z = 0). A pixel's ray (through the lens
distortion) meets the first of: an obstacle's side (found by the world's exact 2D ray
caster along the ray's bearing), the floor, or nothing (background, dark). A ray passing
over an obstacle's top sees the background (not what lies behind it). Radiance is the
surface albedo times (ambient light + the projector's irradiance); the image is then
blurred (optics), given Gaussian read noise and quantised to 8 bits. Seeded.

Bearings: rays are cast once per frame along ``bearing_oversample`` times as many bearings
as the image has columns, spanning the image's bearings, and each pixel takes the nearest
one (at 640 px and 4x, about 0.03 degrees, 2.5 mm at 5 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from framework.geometry import Pose2D
from plugins.vision._render_kernel import shade
from plugins.vision.camera import CameraModel
from plugins.vision.projector import LightPlaneProjector


@dataclass(frozen=True)
class SceneLighting:
    """``obstacle_height_m`` (metres), albedos in [0, 1], ``ambient`` grey levels on a white
    surface, optical blur ``blur_sigma_px`` and read noise ``noise_sigma`` (grey levels)."""

    obstacle_height_m: float = 1.0
    wall_albedo: float = 0.8
    floor_albedo: float = 0.35
    ambient: float = 40.0
    blur_sigma_px: float = 0.8
    noise_sigma: float = 2.0
    bearing_oversample: int = 4


class StructuredLightRenderer:
    """Renders what ``camera`` sees of ``world`` from a vehicle pose with ``projector`` on."""

    def __init__(
        self,
        world: object,
        camera: CameraModel,
        projector: LightPlaneProjector,
        lighting: SceneLighting = SceneLighting(),
    ) -> None:
        self.world = world
        self.camera = camera
        self.projector = projector
        self.lighting = lighting
        rays = camera.pixel_rays()
        horiz = np.hypot(rays[..., 0], rays[..., 1])
        self._slope = rays[..., 2] / np.maximum(horiz, 1e-12)  # dz per metre of horizontal
        self._cos_sin = np.ascontiguousarray(rays[..., :2] / np.maximum(horiz, 1e-12)[..., None])
        yaw = camera.mount.yaw_rad  # bearings relative to the camera's, so none wraps at pi
        rel = np.angle(np.exp(1j * (np.arctan2(rays[..., 1], rays[..., 0]) - yaw)))
        lo, hi = float(rel.min()), float(rel.max())
        n = max(2, lighting.bearing_oversample * camera.intrinsics.width_px)
        self._bearings = yaw + np.linspace(lo, hi, n)
        step = (hi - lo) / (n - 1)
        self._index = np.clip(np.rint((rel - lo) / step), 0, n - 1).astype(np.intp)

    def surface(self, pose: Pose2D, max_range_m: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
        """True surface points ``(rows, cols, 3)`` (vehicle frame, NaN: background) and the
        obstacle-side mask, seen from vehicle ``pose``."""
        c = np.asarray(self.camera.mount.position_m, np.float64)
        origin = pose.transform_points(c[None, :2])[0]
        dist = self.world.raycast(origin, self._bearings + pose.theta, max_range_m)  # type: ignore[attr-defined]
        t_side = dist[self._index]  # horizontal distance to an obstacle side, inf: none
        z_side = c[2] + self._slope * t_side
        with np.errstate(divide="ignore"):
            t_floor = np.where(self._slope < 0, c[2] / -self._slope, np.inf)
        h = self.lighting.obstacle_height_m
        side = np.isfinite(t_side) & (z_side >= 0.0) & (z_side <= h) & (t_side <= t_floor)
        floor = ~side & np.isfinite(t_floor) & (t_floor <= max_range_m)
        t = np.where(side, t_side, np.where(floor, t_floor, np.nan))
        pts = np.empty(t.shape + (3,))
        pts[..., :2] = c[:2] + t[..., None] * self._cos_sin
        pts[..., 2] = np.where(floor, 0.0, c[2] + self._slope * t)
        return pts, side

    def radiance_reference(self, pose: Pose2D) -> np.ndarray:
        """Radiance (grey levels, before blur and noise) by the plain numpy path: the
        reference the numba kernel of :meth:`radiance` is tested against."""
        light = self.lighting
        pts, side = self.surface(pose)
        seen = np.isfinite(pts[..., 0])
        albedo = np.where(side, light.wall_albedo, np.where(seen, light.floor_albedo, 0.0))
        irr = self.projector.irradiance(np.where(seen[..., None], pts, 0.0))
        return (albedo * (light.ambient + irr)).astype(np.float32)

    def radiance(self, pose: Pose2D, max_range_m: float = 30.0) -> np.ndarray:
        """Radiance (grey levels ``(rows, cols)`` float32, before blur and noise)."""
        light, proj = self.lighting, self.projector
        c = np.asarray(self.camera.mount.position_m, np.float64)
        origin = pose.transform_points(c[None, :2])[0]
        t_side = self.world.raycast(origin, self._bearings + pose.theta, max_range_m)  # type: ignore[attr-defined]
        params = np.array(
            [light.obstacle_height_m, max_range_m, light.wall_albedo, light.floor_albedo,
             light.ambient, proj.power, proj.falloff, 1.0 / (2.0 * proj.thickness_rad**2),
             proj.half_fan_rad],
        )  # fmt: skip
        return shade(
            t_side, self._index, self._slope, self._cos_sin, c,
            np.asarray(proj.position_m, np.float64), np.ascontiguousarray(proj.rotation),
            np.asarray(proj.elevations_rad, np.float64), params,
        )  # fmt: skip

    def render(self, pose: Pose2D, rng: np.random.Generator) -> np.ndarray:
        """One 8-bit frame ``(rows, cols)`` from ``pose``: lighting, blur, noise."""
        light = self.lighting
        radiance = self.radiance(pose)
        if light.blur_sigma_px > 0:
            radiance = cv2.GaussianBlur(radiance, (0, 0), light.blur_sigma_px)
        if light.noise_sigma > 0:
            radiance += light.noise_sigma * rng.standard_normal(radiance.shape, dtype=np.float32)
        return np.clip(np.rint(radiance), 0, 255).astype(np.uint8)


def add_blobs(
    image: np.ndarray,
    rng: np.random.Generator,
    n: int,
    radius_px: tuple[float, float] = (1.0, 6.0),
    peak: float = 200.0,
) -> tuple[np.ndarray, np.ndarray]:
    """``image`` with ``n`` spurious bright blobs (Gaussian spots: reflections, lamps), and
    their centres ``(n, 2)`` (u, v). For the detector's rejection tests."""
    h, w = image.shape
    out = image.astype(np.float32)
    centres = np.column_stack([rng.uniform(10, w - 10, n), rng.uniform(10, h - 10, n)])
    yy, xx = np.mgrid[0:h, 0:w]
    for (u, v), s in zip(centres, rng.uniform(*radius_px, n), strict=True):
        r0, r1 = max(0, int(v - 4 * s) - 1), min(h, int(v + 4 * s) + 2)
        c0, c1 = max(0, int(u - 4 * s) - 1), min(w, int(u + 4 * s) + 2)
        d2 = (xx[r0:r1, c0:c1] - u) ** 2 + (yy[r0:r1, c0:c1] - v) ** 2
        out[r0:r1, c0:c1] += peak * np.exp(-d2 / (2 * s * s))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8), centres


def horizontal_fov_rad(camera: CameraModel) -> float:
    """Full horizontal field of view of the undistorted pinhole, radians."""
    k = camera.intrinsics
    return 2.0 * math.atan(0.5 * k.width_px / k.fx_px)
