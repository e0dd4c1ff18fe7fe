"""Triangulation of stripe pixels into 3D points and ranges (thesis 3.4.1, structured light).

A detected stripe pixel defines a camera ray; the light plane that lit it is found by its
image band, and the ray meets that plane in the surface point. For a range sensor of the
2D grid, each point becomes a range (horizontal distance from the camera's centre, metres)
at a bearing (radians CCW from the vehicle's forward axis), the beam starting at the
camera's (x, y) on the vehicle.

Plane identity: a ray meets every plane somewhere; it is assigned to the one plane it meets
in front of the camera at a depth (along the projector's axis) of at least ``min_range_m``
(the rig's near limit, closer than which nothing is expected). The rig is valid only if
this assignment is unique over the whole image (:meth:`Triangulator.check_bands`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from plugins.vision.camera import CameraModel
from plugins.vision.projector import LightPlaneProjector


class PointStatus(IntEnum):
    """What became of a stripe pixel; every status but OK is a drop reason."""

    OK = 0
    NO_PLANE = 1  # no light plane can have lit it: a spurious bright spot
    AMBIGUOUS = 2  # two planes could have (the rig's bands overlap there)
    FLOOR = 3  # it lies on the floor, not on an obstacle
    BEYOND_MAX_RANGE = 4  # further than the sensor's max_range_m


DROP_REASONS = {
    PointStatus.NO_PLANE: "no_light_plane",
    PointStatus.AMBIGUOUS: "ambiguous_plane",
    PointStatus.FLOOR: "floor",
    PointStatus.BEYOND_MAX_RANGE: "beyond_max_range",
}


@dataclass(frozen=True)
class TriangulatedPoints:
    """``points_m`` ``(n, 3)`` vehicle frame; ``plane`` ``(n,)`` index (-1: none);
    ``range_m`` and ``bearing_rad`` ``(n,)`` from the camera's (x, y); ``status`` ``(n,)``
    :class:`PointStatus` codes."""

    points_m: np.ndarray
    plane: np.ndarray
    range_m: np.ndarray
    bearing_rad: np.ndarray
    status: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        return self.status == PointStatus.OK


@dataclass(frozen=True)
class Triangulator:
    """Ray-plane triangulation for one rig. ``min_range_m``: the near limit that makes plane
    identity unique; ``max_range_m``: readings beyond are dropped; ``floor_z_m``: points
    at or below this height are the floor."""

    camera: CameraModel
    projector: LightPlaneProjector
    min_range_m: float = 0.3
    max_range_m: float = 6.0
    floor_z_m: float = 0.02

    def intersect(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every plane's intersection with each pixel's ray: points ``(n, k, 3)`` and the
        mask ``(n, k)`` of those in front of the camera, ``min_range_m`` deep or more."""
        c = np.asarray(self.camera.mount.position_m, np.float64)
        d = self.camera.rays_vehicle(pixels)  # (n, 3)
        normals = self.projector.plane_normals()  # (k, 3)
        p = np.asarray(self.projector.position_m, np.float64)
        denom = d @ normals.T  # (n, k)
        num = (p - c) @ normals.T  # (k,)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = num[None, :] / denom
            pts = c[None, None, :] + t[:, :, None] * d[:, None, :]
            axis = self.projector.rotation[:, 0]  # depth: along the projector's axis
            depth = (pts - p) @ axis
        cand = np.isfinite(t) & (t > 0) & (depth >= self.min_range_m)
        return pts, cand

    def triangulate(self, pixels: np.ndarray) -> TriangulatedPoints:
        """Points, ranges and bearings of distorted stripe pixels ``(n, 2)`` (``u, v``)."""
        px = np.asarray(pixels, np.float64).reshape(-1, 2)
        n = len(px)
        pts, cand = self.intersect(px)
        count = cand.sum(axis=1)
        plane = np.where(count == 1, np.argmax(cand, axis=1), -1)
        status = np.full(n, PointStatus.OK, np.int8)
        status[count == 0] = PointStatus.NO_PLANE
        status[count > 1] = PointStatus.AMBIGUOUS
        chosen = np.where(plane[:, None] >= 0, pts[np.arange(n), np.maximum(plane, 0)], np.nan)
        c = np.asarray(self.camera.mount.position_m, np.float64)
        dx, dy = chosen[:, 0] - c[0], chosen[:, 1] - c[1]
        rng = np.hypot(dx, dy)
        ok = status == PointStatus.OK
        status[ok & (chosen[:, 2] <= self.floor_z_m)] = PointStatus.FLOOR
        status[(status == PointStatus.OK) & (rng > self.max_range_m)] = PointStatus.BEYOND_MAX_RANGE
        return TriangulatedPoints(chosen, plane, rng, np.arctan2(dy, dx), status)

    def check_bands(self, step_px: int = 4) -> None:
        """Raise ``ValueError`` if some pixel could have been lit by two planes at ranges
        at depths of ``min_range_m`` or more (the stripes' bands overlap), naming the planes
        and the pixel."""
        h, w = self.camera.intrinsics.shape
        u, v = np.meshgrid(np.arange(0, w, step_px), np.arange(0, h, 0.5))
        px = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
        _, cand = self.intersect(px)
        bad = np.flatnonzero(cand.sum(axis=1) > 1)
        if len(bad):
            i = bad[0]
            planes = np.flatnonzero(cand[i]).tolist()
            raise ValueError(
                f"light planes {planes} can both light pixel (u={px[i, 0]:.0f}, "
                f"v={px[i, 1]:.1f}) at ranges >= {self.min_range_m} m: their image bands "
                "overlap; spread the elevations, shorten the baseline or raise min_range_m"
            )
