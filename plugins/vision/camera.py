"""The camera model: pinhole intrinsics, lens distortion (OpenCV conventions) and the mounting
on the vehicle (thesis 3.4.1: the robot's monocular vision system).

Frames. Camera: OpenCV's, x right, y down, z along the optical axis, metres. Vehicle: x
forward, y left, z up from the floor, metres (the 2D vehicle frame of the fusion, lifted
to 3D: the vehicle stays level). A pixel ``(u, v)`` is a column and a row, origin at the
centre of the top-left pixel. Distortion is OpenCV's ``(k1, k2, p1, p2, k3)`` model:
``cv2.projectPoints`` distorts, ``cv2.undistortPoints`` inverts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

# camera axes in the vehicle frame for a camera looking straight ahead, level:
# columns are camera x (right = vehicle -y), camera y (down = -z), camera z (ahead = +x)
_VEHICLE_FROM_LEVEL_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation about +z (counter-clockwise seen from above), 3x3."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle_rad: float) -> np.ndarray:
    """Rotation about +y; a positive angle turns +x down (toward -z)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels and OpenCV distortion ``(k1, k2, p1, p2, k3)``."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(rows, columns)``."""
        return (self.height_px, self.width_px)


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the vehicle: optical centre ``position_m`` (x forward, y left,
    z up from the floor, metres), ``yaw_rad`` (CCW from the vehicle's forward axis) and
    ``pitch_rad`` (positive looks down)."""

    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        """Vehicle-from-camera rotation (columns: the camera's axes in the vehicle frame)."""
        return rot_z(self.yaw_rad) @ rot_y(self.pitch_rad) @ _VEHICLE_FROM_LEVEL_CAMERA


@dataclass(frozen=True)
class CameraModel:
    """A mounted camera: :class:`Intrinsics` and :class:`CameraMount`."""

    intrinsics: Intrinsics
    mount: CameraMount
    _rays: dict[str, np.ndarray] = field(default_factory=dict, compare=False, repr=False)

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Normalised image coordinates ``(n, 2)`` (x/z, y/z in the camera frame) of
        distorted pixels ``(n, 2)`` ``(u, v)``."""
        pts = np.ascontiguousarray(np.asarray(pixels, np.float64).reshape(-1, 1, 2))
        if len(pts) == 0:
            return np.zeros((0, 2))
        k = self.intrinsics
        return cv2.undistortPoints(pts, k.matrix, k.dist_coeffs).reshape(-1, 2)

    def rays_vehicle(self, pixels: np.ndarray) -> np.ndarray:
        """Directions ``(n, 3)`` in the vehicle frame (not normalised, camera z = 1) of the
        rays through distorted pixels ``(n, 2)``."""
        xy = self.undistort(pixels)
        cam = np.column_stack([xy, np.ones(len(xy))])
        return cam @ self.mount.rotation.T

    def pixel_rays(self) -> np.ndarray:
        """Unit ray directions ``(rows, cols, 3)`` in the vehicle frame of every pixel
        (computed once and kept)."""
        rays = self._rays.get("all")
        if rays is None:
            h, w = self.intrinsics.shape
            u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            d = self.rays_vehicle(np.column_stack([u.ravel(), v.ravel()]))
            rays = (d / np.linalg.norm(d, axis=1, keepdims=True)).reshape(h, w, 3)
            rays.flags.writeable = False
            self._rays["all"] = rays
        return rays

    def project(self, points_vehicle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distorted pixels ``(n, 2)`` of points ``(n, 3)`` in the vehicle frame, and a mask of
        the points in front of the camera (z > 0 in the camera frame).

        OpenCV's model (``cv2.projectPoints`` with ``(k1, k2, p1, p2, k3)``), evaluated in
        numpy: the same pixels to 1e-9 px, about 6 times faster on large point sets (a
        composite warps a few hundred thousand per snapshot)."""
        pts = np.asarray(points_vehicle, np.float64).reshape(-1, 3)
        r = self.mount.rotation
        cam = (pts - np.asarray(self.mount.position_m)) @ r  # R^T applied to each row
        front = cam[:, 2] > 1e-6
        k = self.intrinsics
        k1, k2, p1, p2, k3 = (float(c) for c in k.dist_coeffs[:5])
        m = k.matrix
        z = cam[:, 2]
        inv_z = 1.0 / np.where(z == 0.0, 1.0, z)  # as OpenCV: a point in the camera plane, 1
        x = cam[:, 0] * inv_z
        y = cam[:, 1] * inv_z
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy2 = 2.0 * x * y
        xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2
        px = np.column_stack([m[0, 0] * xd + m[0, 1] * yd + m[0, 2], m[1, 1] * yd + m[1, 2]])
        return px, front

    def undistort_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """``cv2.remap`` maps that turn a distorted image into the ideal pinhole image of
        the same K (what ``rr.Pinhole`` describes)."""
        maps = self._rays.get("map_x"), self._rays.get("map_y")
        if maps[0] is None or maps[1] is None:
            k = self.intrinsics
            mx, my = cv2.initUndistortRectifyMap(
                k.matrix, k.dist_coeffs, None, k.matrix, (k.width_px, k.height_px), cv2.CV_32FC1
            )
            self._rays["map_x"], self._rays["map_y"] = mx, my
            return mx, my
        return maps[0], maps[1]

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The distorted ``image`` resampled to the ideal pinhole camera (bilinear)."""
        mx, my = self.undistort_maps()
        return cv2.remap(image, mx, my, cv2.INTER_LINEAR)


def fov_deg(intrinsics: Intrinsics) -> tuple[float, float]:
    """Horizontal and vertical field of view of the undistorted pinhole, degrees."""
    k = intrinsics
    return (
        math.degrees(2.0 * math.atan(0.5 * k.width_px / k.fx_px)),
        math.degrees(2.0 * math.atan(0.5 * k.height_px / k.fy_px)),
    )
