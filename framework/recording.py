"""Everything gridfuse logs to rerun, under stable entity paths (table: docs/recording.md).

One method per data source; paths mirror the frame tree (``world/vehicle/<sensor>/mount`` is in
the vehicle frame, as ``world/vehicle`` carries the pose). Calibration and the world are static.
Every call logs whole arrays, never one ``log`` per cell or beam.

All 2D content shares one metric space, ``world`` (metres, +y up). A static y flip on ``world``
makes the 2D view (rooted at ``/``) show +y up; views rooted at ``/world`` see true coordinates.
Grid images carry a translation + scale transform so one pixel is one cell (rows need no flip);
``rr.GridMap`` reads its top row first, so its rows are flipped. Time: ``sim_time`` (duration,
exact ns) and ``step`` (sequence); rerun keeps the current time per thread, and the recorder
keeps its own copy for the rows it buffers (vehicle pose and state, sent in columns).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa
import rerun as rr

from framework.decisions import EMPTY, LABEL_NAMES, OCCUPIED, UNKNOWN
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid, probability_from_log_odds
from framework.objects import MapObject
from framework.recording_blueprint import LOCAL_MAP, OPERATOR, SPEED, STEERING, blueprint
from framework.recording_checkpoints import CheckpointedFile
from framework.recording_readback import footer_error, read_entity_rows
from framework.recording_views import (
    VehicleWindow,
    object_outlines,
    object_wireframes,
    vehicle_window_cells,
)

__all__ = [
    "LABEL_EMPTY",
    "LABEL_OCCUPIED",
    "LABEL_UNKNOWN",
    "Recorder",
    "footer_error",
    "read_entity_rows",
]

LABEL_EMPTY, LABEL_OCCUPIED, LABEL_UNKNOWN = int(EMPTY), int(OCCUPIED), int(UNKNOWN)

SIM_TIME = "sim_time"
STEP = "step"
WORLD = "world"
MAPS = "world/maps"
OBJECTS = "world/objects"
GROUND_TRUTH = "world/ground_truth"
VEHICLE = "world/vehicle"
FOOTPRINT = "world/vehicle/footprint"
EVENTS = "log/events"
LOCAL_SENSOR_MAPS = "sensor"  # world/maps/sensor/<sensor>: the local sensor maps
FUSION_LOCAL_PREFIX = "sensor."  # how the opinion pool names them (local_map_name)
FLUSH_ROWS = 50  # buffered rows per entity before they are sent (1 s of 50 Hz poses)
# The operator view's eye: its x is the vehicle's -y and its y the vehicle's -x, so a 2D
# view rooted there (which draws +y down) shows the vehicle's forward up and its left left.
OPERATOR_FROM_VEHICLE = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
_OBJECT_COLORS = np.array(
    [[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180],
     [70, 240, 240], [240, 50, 230], [170, 110, 40]], np.uint8,
)  # fmt: skip

UNKNOWN_GREY = 128  # probability image value of never-observed cells
RVIZ_UNKNOWN = 255  # GridMap value of never-observed cells (-1 as int8, as ROS / RViz)
MOUNT_ARROW_M = 0.1
_NAME = re.compile(r"[A-Za-z0-9_.\-]+")
_LEVELS = {"warning": "WARN", "fatal": "CRITICAL"}
_VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], np.float64
)
_LABEL_COLORS = {
    LABEL_EMPTY: (255, 255, 255),
    LABEL_OCCUPIED: (0, 0, 0),
    LABEL_UNKNOWN: (128, 128, 128),
}
_ANNOTATIONS = [rr.AnnotationInfo(i, LABEL_NAMES[i], c) for i, c in _LABEL_COLORS.items()]


def sensor_path(sensor: str, leaf: str) -> str:
    """``world/sensors/<sensor>/<leaf>`` (world-frame sensor view data)."""
    return f"world/sensors/{_name(sensor)}/{leaf}"


def map_entity(name: str) -> str:
    """The entity path part(s) of the map the fusion calls ``name``: the name itself
    (``global``, ``robot_view``), except the local sensor maps, which the opinion pool names
    ``sensor.<sensor>`` and which are recorded under ``sensor/<sensor>``. ``sensor`` alone is
    refused (it is their parent)."""
    if name.startswith(FUSION_LOCAL_PREFIX):
        return f"{LOCAL_SENSOR_MAPS}/{_name(name[len(FUSION_LOCAL_PREFIX) :])}"
    if name == LOCAL_SENSOR_MAPS:
        raise ValueError(f"map name {name!r} is reserved for the local sensor maps' parent")
    return _name(name)


def map_path(name: str, leaf: str | None = None) -> str:
    """``world/maps/<entity>`` (the GridMap) or ``world/maps/<entity>/<leaf>``, with
    ``<entity>`` = :func:`map_entity` of the fusion's map name ``name``."""
    base = f"{MAPS}/{map_entity(name)}"
    return base if leaf is None else f"{base}/{leaf}"


def _same_pose(pose: Pose2D) -> Pose2D:
    return pose


def _name(name: str) -> str:
    if not _NAME.fullmatch(name):
        raise ValueError(f"name {name!r} must match [A-Za-z0-9_.-]+ to be an entity path part")
    return name


def _metric_path(key: str) -> str:
    for part in key.split("/"):
        _name(part)
    return f"metrics/{key}"


def _pixel_transform(geometry: GridGeometry) -> rr.Transform3D:
    """Places an image of the grid so that one pixel covers one cell, in metres."""
    res = geometry.resolution_m
    return rr.Transform3D(
        translation=[geometry.origin_x_m, geometry.origin_y_m, 0.0], scale=[res, res, 1.0]
    )


def _check_shape(array: np.ndarray, geometry: GridGeometry, what: str) -> np.ndarray:
    a = np.asarray(array)
    if a.shape != geometry.shape:
        raise ValueError(f"{what} has shape {a.shape}, the grid is {geometry.shape}")
    return a


def _colormap(values: np.ndarray) -> np.ndarray:
    """Viridis RGB (uint8, ``(n, 3)``) of values already scaled to [0, 1]."""
    t = np.clip(np.nan_to_num(values, nan=0.0), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    stops = np.arange(len(_VIRIDIS))
    rgb = [np.interp(t, stops, _VIRIDIS[:, c]) for c in range(3)]
    return np.rint(np.stack(rgb, axis=-1)).astype(np.uint8)


def _packed(rgb: np.ndarray) -> np.ndarray:
    """Opaque uint8 RGB ``(n, 3)`` as rerun's packed ``0xRRGGBBAA`` uint32: rerun converts an
    ``(n, 3)`` array in ~0.2 ms per call, a packed one in ~0.03 ms."""
    c = np.asarray(rgb, np.uint32).reshape(-1, 3)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | np.uint32(0xFF)


def occupancy_percent(grid: OccupancyGrid) -> np.ndarray:
    """P(occ) as uint8 0..100, 255 where never observed, rows as stored (``[iy, ix]``)."""
    occ = np.rint(grid.probabilities() * 100.0).astype(np.uint8)
    occ[~grid.observed] = RVIZ_UNKNOWN
    return occ


def probability_grey(grid: OccupancyGrid) -> np.ndarray:
    """``255 * (1 - P(occ))`` as uint8: empty white, occupied black, unobserved mid grey."""
    grey = np.rint(255.0 * (1.0 - grid.probabilities())).astype(np.uint8)
    grey[~grid.observed] = UNKNOWN_GREY
    return grey


def _open_sinks(
    rec: rr.RecordingStream, path: Path | None, spawn: bool, parts: CheckpointedFile | None
) -> None:
    """Attach a file sink (or the first of its checkpoint parts) and/or a freshly spawned
    viewer; file errors name the path."""
    if spawn:  # the viewer process only; sinks are attached below, all at once
        rr.spawn(connect=False, recording=rec)
    if path is None:
        rec.set_sinks(rr.GrpcSink())
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OSError(f"cannot create the directory for recording {path}: {e}") from e
    try:
        if spawn:
            rec.set_sinks(rr.FileSink(str(path)), rr.GrpcSink())
        elif parts is not None:
            parts.start(rec)
        else:
            rec.save(path)
    except RuntimeError as e:
        raise OSError(f"cannot open recording file {path} for writing: {e}") from e


class Recorder:
    """Writes one gridfuse run to rerun (an .rrd file, a spawned viewer, or nothing).

    ``path`` saves to that file (parent directories are created); ``spawn`` also starts a
    viewer (only when asked: never in tests). With neither the recorder is disabled and every
    method is a cheap no-op (``--no-record``). Uses its own ``rr.RecordingStream``, never the
    global one, so recorders can run side by side. ``checkpoint_s`` writes the file in parts
    closed every that many seconds of wall time (``framework.recording_checkpoints``: a killed
    run loses at most one interval); not with ``spawn``.
    """

    def __init__(
        self,
        app_id: str,
        *,
        path: str | Path | None,
        spawn: bool = False,
        recording_id: str | None = None,
        checkpoint_s: float | None = None,
    ) -> None:
        self.path: Path | None = Path(path) if path is not None else None
        self._parts = (
            CheckpointedFile(self.path, checkpoint_s)
            if self.path is not None and checkpoint_s is not None and not spawn
            else None
        )
        self.enabled: bool = self.path is not None or spawn
        self.write_error: str | None = None
        self.map_pose: Callable[[Pose2D], Pose2D] = _same_pose
        """The frame things are drawn in over the map: a dead-reckoning pose into the global
        map's frame (the runner sets the fusion's ``map_pose``; sensors that log their own
        data, as the camera's snapshots, place them with it)."""
        self._rec: rr.RecordingStream | None = None
        self._map_names: list[str] = []
        self._series_named: set[str] = set()
        self._footprint: tuple[float, ...] | None = None
        self._local_window: VehicleWindow | None = None
        self._now_ns: int | None = None
        self._step: int | None = None
        self._time_sent = self._step_sent = True
        self._buffers: dict[str, _Rows] = {}
        if not self.enabled:
            return
        rec = rr.RecordingStream(app_id, recording_id=recording_id)
        _open_sinks(rec, self.path, spawn, self._parts)
        self._rec = rec
        rec.log(WORLD, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(MAPS, rr.AnnotationContext(_ANNOTATIONS), static=True)
        rec.log(OPERATOR, rr.Transform3D(mat3x3=OPERATOR_FROM_VEHICLE), static=True)
        for path, name in ((SPEED, "speed (m/s)"), (STEERING, "steering angle (deg)")):
            rec.log(path, rr.SeriesLines(names=[name]), static=True)

    # -- time ---------------------------------------------------------------------------

    def set_time(self, stamp_ns: int) -> None:
        """Set ``sim_time`` (duration timeline) to ``stamp_ns`` nanoseconds, exactly."""
        if self._rec is not None:
            self._now_ns = int(stamp_ns)
            self._time_sent = False

    def set_step(self, step: int) -> None:
        """Set the ``step`` sequence timeline (fusion cycle number); starts a new checkpoint
        part when its interval has passed."""
        if self._rec is not None:
            self._step = int(step)
            self._step_sent = False
            if self._parts is not None:
                self._parts.maybe_rotate(self._rec)

    def _log(self, path: str, *archetypes: rr.AsComponents, static: bool = False) -> None:
        """``log`` at the current time. The time is handed to rerun only when a row needs it:
        the runner sets it for every observation, most of which log nothing (~30 us saved
        each)."""
        assert self._rec is not None
        if not static:
            if not self._time_sent and self._now_ns is not None:
                self._rec.set_time(SIM_TIME, duration=np.timedelta64(self._now_ns, "ns"))
                self._time_sent = True
            if not self._step_sent and self._step is not None:
                self._rec.set_time(STEP, sequence=self._step)
                self._step_sent = True
        self._rec.log(path, *archetypes, static=static)

    # -- static world and calibration -----------------------------------------------------

    def log_world(
        self,
        outlines: list[np.ndarray],
        truth: np.ndarray | None,
        geometry: GridGeometry | None,
    ) -> None:
        """Static: obstacle outlines (``(n, 2)`` metres each, drawn as given: repeat the first
        vertex to close a polygon) and, if given, the ground-truth grid (bool or P(occ) in
        [0, 1], shape ``geometry.shape``) as a grey image, occupied dark."""
        if self._rec is None:
            return
        if truth is not None and geometry is None:
            raise ValueError("log_world: a ground-truth grid needs its geometry to be placed")
        strips = [np.asarray(o, np.float64).reshape(-1, 2) for o in outlines]
        self._log(OBJECTS, rr.LineStrips2D(strips, colors=(200, 60, 60)), static=True)
        if truth is None or geometry is None:
            return
        occ = _check_shape(truth, geometry, "ground truth").astype(np.float64)
        grey = np.rint(255.0 * (1.0 - np.clip(occ, 0.0, 1.0))).astype(np.uint8)
        image = rr.Image(grey, color_model="L", draw_order=-20.0)
        self._log(GROUND_TRUTH, _pixel_transform(geometry), image, static=True)

    def log_sensor_mounting(
        self, sensor: str, origins_m: np.ndarray, angles_rad: np.ndarray
    ) -> None:
        """Static, vehicle frame: element positions ``(n, 2)`` metres and boresight angles
        ``(n,)`` radians of ``sensor``, as points labelled by element index plus arrows."""
        if self._rec is None:
            return
        origins = np.asarray(origins_m, np.float64).reshape(-1, 2)
        angles = np.asarray(angles_rad, np.float64).reshape(-1)
        vectors = MOUNT_ARROW_M * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        labels = [str(i) for i in range(len(origins))]
        points = rr.Points2D(origins, labels=labels, show_labels=False, colors=(30, 120, 220))
        arrows = rr.Arrows2D(origins=origins, vectors=vectors, colors=(30, 120, 220))
        self._log(f"{VEHICLE}/{_name(sensor)}/mount", points, arrows, static=True)

    # -- per tick -------------------------------------------------------------------------

    def log_vehicle_pose(
        self,
        pose: Pose2D,
        footprint_m: tuple[float, float] | None = None,
        footprint_center_m: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """``world/vehicle`` pose (metres, radians CCW, as a translation and a quaternion about
        z); children follow it. Buffered: sent in columns every :data:`FLUSH_ROWS` poses and
        on :meth:`flush`. ``footprint_m`` (length along heading, width) is drawn as a box
        centred on ``footprint_center_m`` in the vehicle frame (e.g. ahead of a rear axle)."""
        if self._rec is None:
            return
        half = 0.5 * float(pose.theta)
        self._buffer(VEHICLE, (pose.x, pose.y, 0.0, 0.0, 0.0, math.sin(half), math.cos(half)))
        key = None if footprint_m is None else (*map(float, footprint_m), *footprint_center_m)
        if key is not None and key != self._footprint:
            self._footprint = key
            box = rr.Boxes2D(
                centers=[list(footprint_center_m)], sizes=[key[:2]], colors=(90, 90, 90)
            )
            self._log(FOOTPRINT, box, static=True)

    def log_raw(self, sensor: str, values: np.ndarray) -> None:
        """``raw/<sensor>``: one scalar series per channel, all channels in one call."""
        if self._rec is None:
            return
        path = f"raw/{_name(sensor)}"
        vals = np.asarray(values, np.float64).reshape(-1)
        if path not in self._series_named:
            self._series_named.add(path)
            names = [f"{sensor}[{i}]" for i in range(len(vals))]
            self._log(path, rr.SeriesLines(names=names), static=True)
        self._log(path, rr.Scalars(vals))

    def log_vehicle_state(self, speed_m_s: float, steering_rad: float) -> None:
        """``vehicle/speed_m_s`` (signed, m/s) and ``vehicle/steering_deg`` (front-wheel
        angle, degrees, positive left): one scalar each, buffered like the pose."""
        if self._rec is None:
            return
        self._buffer(SPEED, (float(speed_m_s),))
        self._buffer(STEERING, (math.degrees(float(steering_rad)),))

    def log_local_map(self, grid: OccupancyGrid, pose: Pose2D, window: VehicleWindow) -> None:
        """``world/vehicle/local_map``: the map ``grid`` seen from ``pose`` (the vehicle's),
        ``window.depth_m`` ahead and ``window.half_width_m`` either side, resampled into the
        vehicle frame (nearest cell) as ``255 * (1 - P)`` (unobserved and off-grid 128), with
        a static transform placing pixel ``[j, i]`` at vehicle ``x = i res``,
        ``y = -half_width + j res`` (fig. 3.27). The blueprint shows it forward up."""
        if self._rec is None:
            return
        flat, inside = vehicle_window_cells(grid.geometry, (pose.x, pose.y, pose.theta), window)
        lo = grid.log_odds.reshape(-1)[flat]
        grey = np.rint(255.0 * (1.0 - probability_from_log_odds(lo))).astype(np.uint8)
        grey[~(inside & grid.observed.reshape(-1)[flat])] = UNKNOWN_GREY
        if window != self._local_window:
            self._local_window = window
            res = window.resolution_m
            place = rr.Transform3D(
                translation=[0.0, -window.half_width_m, 0.0], scale=[res, res, 1]
            )
            self._log(LOCAL_MAP, place, static=True)
        self._log(LOCAL_MAP, rr.Image(grey, color_model="L", draw_order=-10.0))

    def log_map_objects(self, name: str, objects: list[MapObject], height_m: float) -> None:
        """The objects found in map ``name``'s decision (fig. 3.43-3.44), coloured by index:
        ``world/maps/<name>/objects``, their outlines and holes as 2D segments (metres),
        their centres as points labelled ``#i length x width m``, and the columns
        ``centre_x_m``, ``centre_y_m``, ``length_m``, ``width_m``, ``angle_deg`` (one value
        per object, empty without objects); ``.../wireframes``, the outlines extruded from
        z = 0 to ``height_m`` as 3D segments (the 3D view's pseudo-3-D display)."""
        if self._rec is None:
            return
        outlines, owner2 = object_outlines(objects)
        frames, owner3 = object_wireframes(objects, height_m)
        palette = _packed(_OBJECT_COLORS)
        centres = np.array([o.centre_m for o in objects], np.float64).reshape(-1, 2)
        labels = [f"#{i} {o.size_m[0]:.2f} x {o.size_m[1]:.2f} m" for i, o in enumerate(objects)]
        columns = {
            "centre_x_m": centres[:, 0],
            "centre_y_m": centres[:, 1],
            "length_m": np.array([o.size_m[0] for o in objects], np.float64),
            "width_m": np.array([o.size_m[1] for o in objects], np.float64),
            "angle_deg": np.array([o.angle_deg for o in objects], np.float64),
        }
        index = np.arange(len(objects))
        path = map_path(name, "objects")
        outline = rr.LineStrips2D(outlines, colors=palette[owner2 % len(palette)], draw_order=2.0)
        centre = rr.Points2D(
            centres, colors=palette[index % len(palette)], labels=labels, radii=-3.0,
            draw_order=3.0,
        )  # fmt: skip
        # arrow arrays: rerun drops an empty numpy column, which would leave the last ones
        values = rr.AnyValues(**{k: pa.array(v, pa.float64()) for k, v in columns.items()})
        self._log(path, outline, centre, values)
        strips3 = rr.LineStrips3D(frames, colors=palette[owner3 % len(palette)])
        self._log(map_path(name, "wireframes"), strips3)

    def log_sensor_view(
        self,
        sensor: str,
        origins_world: np.ndarray,
        angles_world: np.ndarray,
        ranges_m: np.ndarray,
        valid: np.ndarray,
    ) -> None:
        """World frame: beams origin -> origin + range (invalid ones dim, non-finite ranges
        not drawn) under ``.../beams`` and the valid hits under ``.../hits``."""
        if self._rec is None:
            return
        origins = np.asarray(origins_world, np.float64).reshape(-1, 2)
        angles = np.asarray(angles_world, np.float64).reshape(-1)
        ranges = np.asarray(ranges_m, np.float64).reshape(-1)
        ok = np.asarray(valid, bool).reshape(-1)
        drawn = np.isfinite(ranges) & np.isfinite(origins).all(axis=1) & np.isfinite(angles)
        # the beams not drawn at the origin, so that no inf or NaN enters the arithmetic
        origins = np.where(drawn[:, None], origins, 0.0)
        angles, ranges = np.where(drawn, angles, 0.0), np.where(drawn, ranges, 0.0)
        ends = origins + ranges[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        colors = np.where(ok, np.uint32(0xFF9600FF), np.uint32(0x9696965A))  # 0xRRGGBBAA
        strips = np.stack([origins, ends], axis=1)[drawn]
        beams = rr.LineStrips2D(strips, colors=colors[drawn])
        self._log(sensor_path(sensor, "beams"), beams)
        hits = rr.Points2D(ends[drawn & ok], colors=(255, 60, 0), radii=-2.0)
        self._log(sensor_path(sensor, "hits"), hits)

    def log_beam_windows(
        self,
        sensor: str,
        cell_centers_world: np.ndarray,
        masses: np.ndarray,
        resolution_m: float,
    ) -> None:
        """``.../pdf``: sensor-model mass per window cell (centres ``(m, 2)`` metres) as
        points of radius 0.45 cell, viridis colour of mass / max mass, plus a ``mass`` column."""
        if self._rec is None:
            return
        centers = np.asarray(cell_centers_world, np.float64).reshape(-1, 2)
        mass = np.asarray(masses, np.float64).reshape(-1)
        top = float(np.nanmax(mass)) if mass.size else 0.0
        colors = _packed(_colormap(mass / top if top > 0 else mass))
        points = rr.Points2D(centers, radii=0.45 * resolution_m, colors=colors, draw_order=5.0)
        self._log(sensor_path(sensor, "pdf"), points, rr.AnyValues(mass=mass))

    def log_map(self, name: str, grid: OccupancyGrid) -> None:
        """``world/maps/<name>``: GridMap of P(occ) 0..100 (255 unknown, RViz colours), and
        ``.../probability``: image ``255 * (1 - P)`` (unobserved 128), one row each per call."""
        if self._rec is None:
            return
        geo = grid.geometry
        if name not in self._map_names:
            map_entity(name)  # refuses a bad name before anything is logged
            self._map_names.append(name)
        occ = np.ascontiguousarray(np.flipud(occupancy_percent(grid)))  # GridMap: top row first
        fmt = rr.components.ImageFormat(
            width=geo.width, height=geo.height, color_model="L", channel_datatype="U8"
        )
        gridmap = rr.GridMap(
            data=occ.tobytes(),
            format=fmt,
            cell_size=geo.resolution_m,
            translation=[geo.origin_x_m, geo.origin_y_m, 0.0],
            colormap=rr.components.Colormap.RvizMap,
        )
        self._log(map_path(name), gridmap)
        image = rr.Image(probability_grey(grid), color_model="L", draw_order=-10.0)
        self._log(map_path(name, "probability"), _pixel_transform(geo), image)

    def log_decision(self, name: str, labels: np.ndarray, geometry: GridGeometry) -> None:
        """``world/maps/<name>/decision``: LABEL_* per cell as a segmentation image (empty
        white, occupied black, unknown grey via the static AnnotationContext on world/maps)."""
        if self._rec is None:
            return
        lab = _check_shape(labels, geometry, "decision labels").astype(np.uint8)
        image = rr.SegmentationImage(lab, draw_order=-5.0)
        self._log(map_path(name, "decision"), _pixel_transform(geometry), image)

    def log_scalars(self, values: dict[str, float]) -> None:
        """``metrics/<key>`` scalars (keys may contain ``/``); one log call per key."""
        if self._rec is None:
            return
        for key, value in values.items():
            self._log(_metric_path(key), rr.Scalars(float(value)))

    def log_text(self, level: str, text: str) -> None:
        """``log/events``: a text line; level like ``info``, ``warning``, ``error``."""
        if self._rec is None:
            return
        lvl = _LEVELS.get(level.lower(), level.upper())
        self._log(EVENTS, rr.TextLog(text, level=lvl))

    # -- navigation (issue 9: the exploration's plan, frontier and path) --------------------

    def log_navigation(
        self,
        stamp_ns: int,
        *,
        plan_m: np.ndarray | None = None,
        goal_m: np.ndarray | None = None,
        frontier_m: np.ndarray | None = None,
        cell_m: float = 0.1,
        path_m: np.ndarray | None = None,
    ) -> None:
        """Map frame, metres, at ``sim_time`` ``stamp_ns`` (the recorder's own time is put
        back afterwards): ``world/navigation/plan`` the planned waypoints ``(n, 2)`` as a
        line strip, ``.../goal`` the goal point, ``.../frontier`` the frontier cells' centres
        ``(m, 2)`` as squares of side ``cell_m``, ``.../path`` the vehicle's path so far as a
        line strip. Only the parts given are logged."""
        if self._rec is None:
            return
        before = self._now_ns
        self.set_time(stamp_ns)
        nav = "world/navigation"
        if plan_m is not None:
            plan = np.asarray(plan_m, np.float64).reshape(-1, 2)
            self._log(f"{nav}/plan", rr.LineStrips2D([plan], colors=(0, 160, 255), draw_order=6.0))
        if goal_m is not None:
            goal = np.asarray(goal_m, np.float64).reshape(-1, 2)
            self._log(f"{nav}/goal", rr.Points2D(goal, colors=(0, 200, 80), radii=0.08))
        if frontier_m is not None:
            cells = np.asarray(frontier_m, np.float64).reshape(-1, 2)
            square = rr.Boxes2D(
                centers=cells, sizes=np.full((len(cells), 2), cell_m), colors=(255, 0, 200),
                draw_order=4.0,
            )  # fmt: skip
            self._log(f"{nav}/frontier", square)
        if path_m is not None:
            path = np.asarray(path_m, np.float64).reshape(-1, 2)
            self._log(f"{nav}/path", rr.LineStrips2D([path], colors=(255, 200, 0), draw_order=5.0))
        if before is not None:
            self.set_time(before)

    # -- for plugins that log their own entities (issue 6: vision snapshots) ---------------

    @property
    def stream(self) -> rr.RecordingStream | None:
        """The rerun stream (None when disabled), for plugins that log entities of their own.
        Log with ``send_columns`` and explicit time columns: a ``set_time`` on the stream
        would move the time this recorder's next rows go out at."""
        return self._rec

    # -- viewer layout and lifetime ----------------------------------------------------------

    def send_blueprint(self, map_names: Sequence[str] = ()) -> None:
        """Open on a 2D view of the world (+y up) with a 3D GridMap tab, beside time series of
        ``metrics/`` and ``raw/`` and the event log. Maps already logged, plus ``map_names``,
        are kept out of the views they would clutter."""
        if self._rec is None:
            return
        names = list(dict.fromkeys([*self._map_names, *map_names]))
        self._rec.send_blueprint(blueprint(names, map_path))

    # -- buffered rows -------------------------------------------------------------------------

    def _buffer(self, path: str, values: tuple[float, ...]) -> None:
        """Keep one row of ``path`` at the current time; rows go out in columns (one
        ``send_columns`` instead of one ``log`` each: a Transform3D ``log`` costs ~0.3 ms)."""
        rows = self._buffers.get(path)
        if rows is not None and (rows.stepped != (self._step is not None)):
            self._send(path)
            rows = None
        if rows is None:
            rows = self._buffers[path] = _Rows(self._step is not None)
        rows.add(self._now_ns or 0, self._step, values)
        if len(rows.values) >= FLUSH_ROWS:
            self._send(path)

    def _send(self, path: str) -> None:
        rows = self._buffers.pop(path, None)
        if rows is None or not rows.values or self._rec is None:
            return
        vals = np.asarray(rows.values, np.float64)
        indexes = [rr.TimeColumn(SIM_TIME, duration=np.asarray(rows.stamps, "timedelta64[ns]"))]
        if rows.stepped:
            indexes.append(rr.TimeColumn(STEP, sequence=np.asarray(rows.steps, np.int64)))
        if path == VEHICLE:
            columns = rr.Transform3D.columns(translation=vals[:, :3], quaternion=vals[:, 3:])
        else:
            columns = rr.Scalars.columns(scalars=vals[:, 0])
        self._rec.send_columns(path, indexes=indexes, columns=columns)

    def flush(self) -> None:
        """Send every buffered row now (the runner calls it when it logs the maps)."""
        for path in list(self._buffers):
            self._send(path)

    def close(self) -> None:
        """Flush and disconnect; afterwards the file is complete. Idempotent. Sets
        ``write_error`` if the file lacks its footer (e.g. the disk filled up), or without a
        file if the viewer stream failed."""
        rec, self._rec = self._rec, None
        if rec is None:
            return
        self._rec = rec
        self.flush()
        self._rec = None
        viewer_error = None
        try:
            rec.flush()
        except RuntimeError as e:  # a spawned viewer that went away; the file sink is unaffected
            viewer_error = f"viewer stream failed: {e}"
        rec.disconnect()
        if self._parts is not None:
            parts_error = self._parts.finish()
            if parts_error is not None:
                self.write_error = parts_error
                return
        self.write_error = footer_error(self.path) if self.path is not None else viewer_error

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _Rows:
    """Buffered rows of one entity: sim_time stamps (ns), steps (if set) and values."""

    __slots__ = ("stamps", "stepped", "steps", "values")

    def __init__(self, stepped: bool) -> None:
        self.stepped = stepped
        self.stamps: list[int] = []
        self.steps: list[int] = []
        self.values: list[tuple[float, ...]] = []

    def add(self, stamp_ns: int, step: int | None, values: tuple[float, ...]) -> None:
        self.stamps.append(stamp_ns)
        if step is not None:
            self.steps.append(step)
        self.values.append(values)
