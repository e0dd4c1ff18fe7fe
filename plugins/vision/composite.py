"""A composite of snapshots taken from one vantage point, built from their known poses
(thesis 3.4.6, fig. 3.38: "partially overlapping snapshots taken from the vantage point A
and the composite image obtained by their fusion"; there the teleoperator did it by hand).

Form: a cylindrical panorama about the vantage point. The vantage is a point in the world
(by default the mean of the snapshots' camera centres), and the composite a cylinder of
``surface_range_m`` radius about it, unrolled:

- column ``j`` looks along the world bearing ``bearing_left_rad - j / px_per_rad``
  (radians CCW from the world's +x; columns run clockwise, left to right as in an image);
- row ``i`` looks along the slope ``(cy_px - i) / px_per_rad`` (rise per metre of horizontal
  distance), so a level camera at the vantage sees its own optical-axis column's rows.

Each snapshot is warped into it by its known camera pose (the vehicle pose at its stamp
composed with the mounting): the cylinder point of a composite pixel is projected into the
snapshot with the camera model (distortion included, ``cv2.projectPoints``) and sampled
with ``cv2.remap`` (bilinear). Where snapshots overlap the composite is their mean; where
none sees, 0, and ``coverage`` counts the snapshots behind each pixel.

Exact for a camera that turns about its own centre at the vantage (any scene depth). A
camera centre ``b`` metres off the vantage sees a point at horizontal range ``D`` off by
about ``b * |1 / surface_range_m - 1 / D|`` radians (parallax): a vehicle turning in place
moves this rig's camera on a 5 cm circle, 0.5 px at ``D`` = 2 m and 500 px per radian.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import rerun as rr

from plugins.vision.snapshots import Snapshot, camera_path, time_column


@dataclass(frozen=True)
class CylindricalComposite:
    """The composite image ``(rows, cols)`` uint8 and its ``coverage`` (snapshots behind
    each pixel); the vantage point ``vantage_m`` (world, metres); the columns' bearings
    (module doc); ``surface_range_m``; the snapshots' ``stamps_ns``."""

    image: np.ndarray
    coverage: np.ndarray
    vantage_m: np.ndarray
    bearing_left_rad: float
    px_per_rad: float
    cy_px: float
    surface_range_m: float
    stamps_ns: tuple[int, ...]

    @property
    def bearing_right_rad(self) -> float:
        return self.bearing_left_rad - (self.image.shape[1] - 1) / self.px_per_rad

    def column_of(self, bearing_rad: float | np.ndarray) -> np.ndarray:
        """Composite column (fractional) of world bearings; a bearing outside the composite
        falls on the side of it that is nearer round the circle (negative or past the end)."""
        gap = 0.5 * (2 * np.pi - (self.bearing_left_rad - self.bearing_right_rad))
        off = self.bearing_left_rad - np.asarray(bearing_rad, np.float64) + gap
        return (np.mod(off, 2 * np.pi) - gap) * self.px_per_rad

    def cylinder_points(self, cols: np.ndarray) -> np.ndarray:
        """World points ``(rows, len(cols), 3)`` on the cylinder for composite columns."""
        phi = self.bearing_left_rad - np.asarray(cols, np.float64) / self.px_per_rad
        slope = (self.cy_px - np.arange(self.image.shape[0], dtype=np.float64)) / self.px_per_rad
        r = self.surface_range_m
        pts = np.empty((len(slope), len(phi), 3))
        pts[..., 0] = self.vantage_m[0] + r * np.cos(phi)[None, :]
        pts[..., 1] = self.vantage_m[1] + r * np.sin(phi)[None, :]
        pts[..., 2] = self.vantage_m[2] + r * slope[:, None]
        return pts


def _camera_bearings(snap: Snapshot) -> tuple[float, float]:
    """World bearings (left, right) of the snapshot's image's left and right sides (the
    extremes over their rows: with barrel distortion the corners look widest)."""
    cam = snap.camera
    h, w = cam.intrinsics.shape
    v = np.linspace(0.0, h - 1.0, 9)
    sides = np.column_stack([np.r_[np.zeros(9), np.full(9, w - 1.0)], np.r_[v, v]])
    rays = cam.rays_vehicle(sides)
    b = np.arctan2(rays[:, 1], rays[:, 0]) - cam.mount.yaw_rad  # no wrap about the axis
    yaw = cam.mount.yaw_rad + snap.vehicle_pose.theta
    return float(b[:9].max() + yaw), float(b[9:].min() + yaw)


def composite_grid(
    snapshots: Sequence[Snapshot],
    px_per_rad: float | None = None,
    surface_range_m: float = 3.0,
    vantage_m: np.ndarray | None = None,
) -> CylindricalComposite:
    """An empty composite spanning every snapshot's bearings; ``px_per_rad`` defaults to
    the first camera's ``fx_px``, ``vantage_m`` to the mean camera centre."""
    if not snapshots:
        raise ValueError("a composite needs at least one snapshot")
    if surface_range_m <= 0:
        raise ValueError(f"need surface_range_m > 0, got {surface_range_m}")
    k = snapshots[0].camera.intrinsics
    scale = k.fx_px if px_per_rad is None else float(px_per_rad)
    centres = np.array([s.camera_world()[0] for s in snapshots])
    vantage = centres.mean(axis=0) if vantage_m is None else np.asarray(vantage_m, np.float64)
    # unwrap every edge against the first snapshot's left edge, then take the union
    ref = _camera_bearings(snapshots[0])[0]
    edges = np.array([_camera_bearings(s) for s in snapshots])
    edges = ref + np.remainder(edges - ref + np.pi, 2 * np.pi) - np.pi
    left, right = float(edges[:, 0].max()), float(edges[:, 1].min())
    span = min(left - right, 2 * np.pi - 1.0 / scale)
    cols = int(math.floor(span * scale)) + 1
    image = np.zeros((k.height_px, cols), np.uint8)
    return CylindricalComposite(
        image, np.zeros_like(image), vantage, left, scale, k.cy_px, surface_range_m,
        tuple(s.stamp_ns for s in snapshots),
    )  # fmt: skip


def warp_snapshot(grid: CylindricalComposite, snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
    """The snapshot warped into ``grid``: values ``(rows, cols)`` float32 and the mask of
    pixels it sees (inside its image, in front of its camera)."""
    h, w = snap.camera.intrinsics.shape
    rows, cols = grid.image.shape
    values = np.zeros((rows, cols), np.float32)
    seen = np.zeros((rows, cols), bool)
    lo, hi = (grid.column_of(b) for b in _camera_bearings(snap))
    j0, j1 = max(0, int(math.floor(lo)) - 1), min(cols, int(math.ceil(hi)) + 2)
    if j1 <= j0:
        return values, seen
    pts = grid.cylinder_points(np.arange(j0, j1)).reshape(-1, 3)
    p = snap.vehicle_pose
    c, s = math.cos(p.theta), math.sin(p.theta)
    local = pts.copy()  # world -> vehicle frame at the snapshot's stamp (level vehicle)
    dx, dy = pts[:, 0] - p.x, pts[:, 1] - p.y
    local[:, 0], local[:, 1] = c * dx + s * dy, -s * dx + c * dy
    px, front = snap.camera.project(local)
    mx = px[:, 0].reshape(rows, j1 - j0).astype(np.float32)
    my = px[:, 1].reshape(rows, j1 - j0).astype(np.float32)
    inside = front.reshape(rows, j1 - j0) & (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
    img = snap.image.astype(np.float32)
    warped = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    values[:, j0:j1] = np.where(inside, warped, 0.0)
    seen[:, j0:j1] = inside
    return values, seen


def build_composite(
    snapshots: Sequence[Snapshot],
    px_per_rad: float | None = None,
    surface_range_m: float = 3.0,
    vantage_m: np.ndarray | None = None,
) -> CylindricalComposite:
    """The cylindrical composite of ``snapshots`` (module doc): the mean of the warped
    snapshots where they overlap, 0 where none sees."""
    grid = composite_grid(snapshots, px_per_rad, surface_range_m, vantage_m)
    total = np.zeros(grid.image.shape, np.float32)
    count = np.zeros(grid.image.shape, np.uint16)
    for snap in snapshots:
        values, seen = warp_snapshot(grid, snap)
        total += values
        count += seen
    image = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return CylindricalComposite(
        np.clip(np.rint(image), 0, 255).astype(np.uint8), np.minimum(count, 255).astype(np.uint8),
        grid.vantage_m, grid.bearing_left_rad, grid.px_per_rad, grid.cy_px,
        grid.surface_range_m, grid.stamps_ns,
    )  # fmt: skip


def log_composite(stream: rr.RecordingStream, sensor: str, comp: CylindricalComposite) -> None:
    """The composite at ``world/cameras/<sensor>/composite``, at the stamp of its last
    snapshot: Image (L, 8 bit) and AnyValues saying what it covers: ``vantage_{x,y,z}_m``
    (world), ``bearing_left_rad`` / ``bearing_right_rad`` (world bearings of its first and
    last columns), ``px_per_rad``, ``cy_px``, ``surface_range_m``, ``snapshots`` (how many)
    and ``first_stamp_ns``. It is a 2D view (no Pinhole): where it looks is in those
    values, not in a transform."""
    t = time_column(comp.stamps_ns[-1])
    path = camera_path(sensor, "composite")
    h, w = comp.image.shape
    fmt = rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8")
    image = np.ascontiguousarray(comp.image)
    stream.send_columns(
        path, indexes=t, columns=rr.Image.columns(buffer=[image.tobytes()], format=[fmt])
    )
    v = comp.vantage_m
    values = rr.AnyValues.columns(
        vantage_x_m=[float(v[0])], vantage_y_m=[float(v[1])], vantage_z_m=[float(v[2])],
        bearing_left_rad=[comp.bearing_left_rad], bearing_right_rad=[comp.bearing_right_rad],
        px_per_rad=[comp.px_per_rad], cy_px=[comp.cy_px],
        surface_range_m=[comp.surface_range_m], snapshots=[len(comp.stamps_ns)],
        first_stamp_ns=[comp.stamps_ns[0]],
    )  # fmt: skip
    stream.send_columns(path, indexes=t, columns=values)


class VantageGroups:
    """A run's snapshots grouped by vantage point, for the composites made during a run.

    A group is consecutive snapshots whose camera centres lie within ``radius_m`` of its
    first one (metres, in the plane). :meth:`add` returns the group a snapshot ends (it lies
    outside the radius, or the group is full at ``max_snapshots``) when that group holds at
    least ``min_snapshots``; :meth:`flush` the last one at the end of the run. Only the
    current group's snapshots are kept."""

    def __init__(self, radius_m: float, min_snapshots: int, max_snapshots: int) -> None:
        if radius_m <= 0 or not 2 <= min_snapshots <= max_snapshots:
            raise ValueError("need radius_m > 0 and 2 <= min_snapshots <= max_snapshots")
        self.radius_m = radius_m
        self.min_snapshots = min_snapshots
        self.max_snapshots = max_snapshots
        self._group: list[Snapshot] = []
        self._first_xy: np.ndarray | None = None

    def add(self, snap: Snapshot) -> list[Snapshot] | None:
        xy = snap.camera_world()[0][:2]
        done = None
        if self._first_xy is not None and (
            float(np.hypot(*(xy - self._first_xy))) > self.radius_m
            or len(self._group) >= self.max_snapshots
        ):
            done = self.flush()
        if not self._group:
            self._first_xy = xy
        self._group.append(snap)
        return done

    def flush(self) -> list[Snapshot] | None:
        group, self._group, self._first_xy = self._group, [], None
        return group if len(group) >= self.min_snapshots else None
