"""The structured-light projector: a grid of light planes with a known pose relative to the
camera (thesis 3.4.1: "a monocular vision system with grid encoded structured light").

Projector frame: x along its axis, y left, z up. Light plane ``k`` contains the projector's
y axis and is tilted by ``elevations_rad[k]`` above its x axis (a "horizontal" stripe
plane); it lights a fan of ``half_fan_rad`` either side of the axis. On the vertical
surfaces of the simulated world each plane draws a horizontal stripe, whose image row
depends on the range through the camera-projector baseline: that is the triangulation.

The grid's other family, vertical planes through the projector's z axis, is not modelled:
with the baseline vertical (projector under the camera, the default) a vertical plane
through both centres projects to a fixed image column whatever the range, so it carries no
depth. Plane identity (the "encoding") comes from image bands: for ranges beyond the rig's
near limit each plane's stripe stays in rows no other plane can reach
(:mod:`plugins.vision.triangulation` checks that the bands are disjoint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plugins.vision.camera import CameraMount, rot_y, rot_z


@dataclass(frozen=True)
class LightPlaneProjector:
    """The projector on the vehicle: centre ``position_m`` (vehicle frame, metres),
    ``yaw_rad``, ``pitch_rad`` (positive down), the planes' ``elevations_rad`` (radians above
    the projector axis, one per plane), the fan half-width ``half_fan_rad``, the planes'
    angular thickness ``thickness_rad`` (a Gaussian sigma) and the irradiance ``power`` in
    grey levels at 1 m, falling as ``(1 m / d) ** falloff`` with distance d."""

    position_m: tuple[float, float, float]
    elevations_rad: tuple[float, ...]
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0
    half_fan_rad: float = math.radians(40.0)
    thickness_rad: float = math.radians(0.12)
    power: float = 180.0
    falloff: float = 1.0

    @property
    def rotation(self) -> np.ndarray:
        """Vehicle-from-projector rotation (columns: the projector's axes, vehicle frame)."""
        return rot_z(self.yaw_rad) @ rot_y(self.pitch_rad)

    @property
    def n_planes(self) -> int:
        return len(self.elevations_rad)

    def plane_normals(self) -> np.ndarray:
        """Unit normals ``(k, 3)`` of the light planes in the vehicle frame; every plane
        passes through ``position_m``."""
        a = np.asarray(self.elevations_rad, np.float64)
        local = np.column_stack([-np.sin(a), np.zeros_like(a), np.cos(a)])
        return local @ self.rotation.T

    def baseline_m(self, camera: CameraMount) -> np.ndarray:
        """Projector centre minus camera centre, vehicle frame, metres."""
        return np.asarray(self.position_m) - np.asarray(camera.position_m)

    def irradiance(self, points_vehicle: np.ndarray) -> np.ndarray:
        """Grey levels of projector light reaching points ``(..., 3)`` (vehicle frame):
        the sum over planes of a Gaussian in elevation, inside the fan, with the fall-off.
        Occlusion between the projector and the point is not modelled."""
        q = (np.asarray(points_vehicle, np.float64) - np.asarray(self.position_m)) @ self.rotation
        fwd = q[..., 0]
        horiz = np.hypot(fwd, q[..., 1])
        elev = np.arctan2(q[..., 2], fwd)
        out = np.zeros(elev.shape, np.float64)
        inv = 1.0 / (2.0 * self.thickness_rad**2)
        for a in self.elevations_rad:
            out += np.exp(-((elev - a) ** 2) * inv)
        dist = np.maximum(np.sqrt(horiz**2 + q[..., 2] ** 2), 0.05)
        lit = (fwd > 0) & (np.abs(np.arctan2(q[..., 1], fwd)) <= self.half_fan_rad)
        return np.where(lit, self.power * out * dist ** (-self.falloff), 0.0)
