"""Pose-indexed snapshots (thesis 3.4.6: "the range information which accompanies each image
and the robot's position sensors provide a certain degree of POSE indexing for these
images"): each camera image is logged to rerun with its ``rr.Pinhole`` and the vehicle pose
at its own stamp, so the viewer shows it in 3D over the map.

Entity paths (``<s>`` the structured-light sensor's name), all on ``sim_time``:

- ``world/cameras/<s>``: Transform3D, the camera centre and orientation in the world at
  the image's stamp (the vehicle pose there composed with the mounting); AnyValues
  ``vehicle_x_m``, ``vehicle_y_m``, ``vehicle_theta_rad``, that vehicle pose;
- ``world/cameras/<s>/image``: Pinhole (static: K, resolution, RDF axes) and Image, the
  image undistorted to that pinhole.

Rows go out with ``send_columns`` and explicit time columns: the recorder's own current
time (set per observation by the runner) is left alone.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import rerun as rr

from framework.geometry import Pose2D, interpolate_pose
from plugins.vision.camera import CameraModel, rot_z

SIM_TIME = "sim_time"  # the recorder's timeline (framework.recording.SIM_TIME)


def camera_path(sensor: str, leaf: str | None = None) -> str:
    base = f"world/cameras/{sensor}"
    return base if leaf is None else f"{base}/{leaf}"


@dataclass(frozen=True)
class Snapshot:
    """A camera image (distorted, as taken) with the camera and the vehicle pose at its
    stamp (nanoseconds)."""

    stamp_ns: int
    image: np.ndarray
    camera: CameraModel
    vehicle_pose: Pose2D

    def camera_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera centre ``(3,)`` in the world (metres) and world-from-camera rotation."""
        p = self.vehicle_pose
        c = np.asarray(self.camera.mount.position_m, np.float64)
        xy = p.transform_points(c[None, :2])[0]
        return np.array([xy[0], xy[1], c[2]]), rot_z(p.theta) @ self.camera.mount.rotation


class PoseBuffer:
    """Recent vehicle poses, in stamp order, to find the pose at an image's stamp."""

    def __init__(self, maxlen: int = 4096) -> None:
        self.maxlen = maxlen
        self._stamps: list[int] = []
        self._poses: list[Pose2D] = []

    def add(self, stamp_ns: int, pose: Pose2D) -> None:
        """Keep ``pose`` (later stamps only); the oldest half goes when the buffer is full."""
        if self._stamps and stamp_ns <= self._stamps[-1]:
            return
        self._stamps.append(stamp_ns)
        self._poses.append(pose)
        if len(self._stamps) > self.maxlen:
            del self._stamps[: self.maxlen // 2], self._poses[: self.maxlen // 2]

    @property
    def last_stamp(self) -> int | None:
        return self._stamps[-1] if self._stamps else None

    def at(self, stamp_ns: int) -> Pose2D | None:
        """The pose interpolated at ``stamp_ns``; None outside the buffered interval."""
        i = bisect.bisect_left(self._stamps, stamp_ns)
        if i == len(self._stamps) or (i == 0 and self._stamps[0] != stamp_ns):
            return None
        if self._stamps[i] == stamp_ns:
            return self._poses[i]
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        return interpolate_pose(self._poses[i - 1], self._poses[i], (stamp_ns - t0) / (t1 - t0))


def time_column(stamp_ns: int) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(SIM_TIME, duration=np.array([stamp_ns], "timedelta64[ns]"))]


def log_pinhole(stream: rr.RecordingStream, sensor: str, camera: CameraModel) -> None:
    """Static: the pinhole of ``sensor``'s images (K, resolution, RDF camera axes)."""
    k = camera.intrinsics
    pinhole = rr.Pinhole(
        image_from_camera=k.matrix,
        resolution=[k.width_px, k.height_px],
        camera_xyz=rr.ViewCoordinates.RDF,
        image_plane_distance=0.5,
    )
    stream.log(camera_path(sensor, "image"), pinhole, static=True)


def log_snapshot(stream: rr.RecordingStream, sensor: str, snap: Snapshot) -> None:
    """One snapshot at its stamp: the camera's world pose, the vehicle pose, the image."""
    centre, rot = snap.camera_world()
    t = time_column(snap.stamp_ns)
    path = camera_path(sensor)
    stream.send_columns(
        path, indexes=t, columns=rr.Transform3D.columns(translation=[centre], mat3x3=[rot])
    )
    p = snap.vehicle_pose
    values = rr.AnyValues.columns(
        vehicle_x_m=[p.x],
        vehicle_y_m=[p.y],
        vehicle_theta_rad=[math.remainder(p.theta, 2 * math.pi)],
    )
    stream.send_columns(path, indexes=t, columns=values)
    image = np.ascontiguousarray(snap.camera.undistort_image(snap.image))
    h, w = image.shape
    fmt = rr.components.ImageFormat(width=w, height=h, color_model="L", channel_datatype="U8")
    stream.send_columns(
        camera_path(sensor, "image"),
        indexes=t,
        columns=rr.Image.columns(buffer=[image.tobytes()], format=[fmt]),
    )
