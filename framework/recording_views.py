"""What the recorder draws, computed in bulk (numpy, no rerun): the operator's local map in
the vehicle frame (thesis fig. 3.27), the sensor-model window cells of a whole sensor view,
and the wire frames of the objects found in the decided map (fig. 3.43).

Nothing here loops over beams or cells in Python: a sensor view of a few hundred beams or a
window of a few thousand cells is one set of array operations.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from framework.beam_update import rasterize_beam
from framework.grid import GridGeometry
from framework.objects import MapObject


@dataclass(frozen=True, slots=True)
class VehicleWindow:
    """A window of the vehicle frame (x forward, y left, metres): ``depth_m`` ahead of the
    vehicle origin and ``half_width_m`` either side, sampled at ``resolution_m``. Pixel
    ``[j, i]`` covers ``x in [i res, (i + 1) res)``, ``y in [-half_width + j res, ...)``:
    columns grow ahead, rows grow to the left, as the world rasters' rows grow with world y."""

    depth_m: float
    half_width_m: float
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, columns)`` = ``(across, ahead)`` pixels (at least one each)."""
        res = self.resolution_m
        across = max(1, int(math.ceil(2.0 * self.half_width_m / res - 1e-9)))
        ahead = max(1, int(math.ceil(self.depth_m / res - 1e-9)))
        return across, ahead

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle-frame ``(x, y)`` of every pixel centre, each of shape :attr:`shape`."""
        return _pixel_centres(self)


@functools.lru_cache(maxsize=8)
def _pixel_centres(window: VehicleWindow) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = window.shape
    res = window.resolution_m
    x = (np.arange(cols) + 0.5) * res
    y = -window.half_width_m + (np.arange(rows) + 0.5) * res
    xv, yv = np.broadcast_to(x, (rows, cols)), np.broadcast_to(y[:, None], (rows, cols))
    xv.flags.writeable = yv.flags.writeable = False
    return xv, yv


def vehicle_window_cells(
    geometry: GridGeometry, pose_xy_theta: tuple[float, float, float], window: VehicleWindow
) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of ``window`` seen from the pose ``(x m, y m, heading rad)``: the flat
    index ``iy * width + ix`` of the grid cell holding its centre (nearest cell; 0 where off
    the grid) and whether it is on the grid, both of ``window.shape``."""
    px, py, th = (float(v) for v in pose_xy_theta)
    xv, yv = window.pixel_centres()
    c, s = math.cos(th), math.sin(th)
    res = geometry.resolution_m
    ix = np.floor((px + c * xv - s * yv - geometry.origin_x_m) / res).astype(np.int64)
    iy = np.floor((py + s * xv + c * yv - geometry.origin_y_m) / res).astype(np.int64)
    inside = (ix >= 0) & (iy >= 0) & (ix < geometry.width) & (iy < geometry.height)
    return np.where(inside, iy * geometry.width + ix, 0), inside


def vehicle_window_image(
    world_image: np.ndarray,
    geometry: GridGeometry,
    pose_xy_theta: tuple[float, float, float],
    window: VehicleWindow,
    outside: int | float | bool,
) -> np.ndarray:
    """Resample a world raster (``[iy, ix]``, shape ``geometry.shape``, any dtype) into the
    vehicle frame of the pose ``(x m, y m, heading rad)``: each pixel of ``window`` takes the
    value of the grid cell holding its centre (:func:`vehicle_window_cells`); pixels off the
    grid get ``outside``. Returns an array of ``window.shape`` and the raster's dtype."""
    img = np.asarray(world_image)
    if img.shape != geometry.shape:
        raise ValueError(f"world image has shape {img.shape}, the grid is {geometry.shape}")
    flat, inside = vehicle_window_cells(geometry, pose_xy_theta, window)
    out = img.reshape(-1)[flat]
    out[~inside] = outside
    return out


def window_cells(
    geometry: GridGeometry,
    origins_m: np.ndarray,
    angles_rad: np.ndarray,
    window_start_m: np.ndarray,
    masses: np.ndarray,
    n_bins: np.ndarray,
    bin_width_m: float,
    rasterizer: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Window cells and surface masses of a batch of beams, concatenated in beam order:
    ``(cells (k, 2) int64 (ix, iy), mass (k,) float64)``, the same as calling
    :func:`framework.beam_update.rasterize_beam` on each beam (tested to be equal).

    ``center_point`` (the thesis's method) is computed in bulk here: bin ``j``'s mass goes to
    the cell holding its centre, consecutive bins in one cell merge, cells off the grid are
    skipped, with the kernel's arithmetic (``floor(cx + u dx)`` in cell units). ``exhaustive``
    falls back to one kernel call per beam (slower: about 0.2 ms a beam)."""
    origins = np.asarray(origins_m, np.float64).reshape(-1, 2)
    angles = np.asarray(angles_rad, np.float64).reshape(-1)
    starts = np.asarray(window_start_m, np.float64).reshape(-1)
    m = np.asarray(masses, np.float64).reshape(len(angles), -1)
    nb = np.asarray(n_bins, np.int64).reshape(-1)
    if rasterizer != "center_point":
        return _per_beam(geometry, origins, angles, starts, m, nb, bin_width_m, rasterizer)
    res = geometry.resolution_m
    cx = (origins[:, 0] - geometry.origin_x_m) / res
    cy = (origins[:, 1] - geometry.origin_y_m) / res
    qc, uw = bin_width_m / res, starts / res
    u = uw[:, None] + (np.arange(m.shape[1], dtype=np.float64) + 0.5) * qc
    ix = np.floor(cx[:, None] + u * np.cos(angles)[:, None]).astype(np.int64)
    iy = np.floor(cy[:, None] + u * np.sin(angles)[:, None]).astype(np.int64)
    used = np.arange(m.shape[1]) < nb[:, None]
    used &= (ix >= 0) & (iy >= 0) & (ix < geometry.width) & (iy < geometry.height)
    beam = np.broadcast_to(np.arange(len(angles))[:, None], used.shape)[used]
    ix, iy, mass = ix[used], iy[used], m[used]
    if mass.size == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.float64)
    key = (beam * geometry.height + iy) * geometry.width + ix
    starts_run = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    cells = np.stack([ix[starts_run], iy[starts_run]], axis=1)
    return cells, np.add.reduceat(mass, starts_run)


def _per_beam(
    geometry: GridGeometry,
    origins: np.ndarray,
    angles: np.ndarray,
    starts: np.ndarray,
    masses: np.ndarray,
    n_bins: np.ndarray,
    bin_width_m: float,
    rasterizer: str,
) -> tuple[np.ndarray, np.ndarray]:
    cells, mass = [np.zeros((0, 2), np.int64)], [np.zeros(0, np.float64)]
    for k in range(len(angles)):
        c, w = rasterize_beam(
            geometry, origins[k], angles[k], starts[k], masses[k, : n_bins[k]], bin_width_m,
            rasterizer,
        )  # fmt: skip
        cells.append(c)
        mass.append(w)
    return np.concatenate(cells), np.concatenate(mass)


def _ring_segments(ring: np.ndarray) -> np.ndarray:
    """The closed polygon ``ring`` ``(k, d)`` (first vertex not repeated) as its ``k`` edges,
    ``(k, 2, d)``."""
    pts = np.asarray(ring, np.float64)
    return np.stack([pts, np.roll(pts, -1, axis=0)], axis=1)


def object_wireframes(objects: list[MapObject], height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Every object's outline and holes extruded from z = 0 to ``height_m`` metres (fig.
    3.43: the prisms of :func:`framework.objects.extrude_wireframe`, built here in bulk) as
    line segments ``(n, 2, 3)`` metres: per ring of ``k`` vertices its ``k`` bottom edges,
    ``k`` top edges and ``k`` vertical edges, in that order. Also, for each segment, its
    object's index. Segments, not strips: rerun takes an ``(n, 2, 3)`` array in one piece
    (~0.2 ms for a few hundred) but converts a list of strips one by one (~35 us each)."""
    if not (height_m > 0 and math.isfinite(height_m)):
        raise ValueError(f"height_m must be positive and finite, got {height_m}")
    segments: list[np.ndarray] = [np.zeros((0, 2, 3))]
    owner: list[np.ndarray] = [np.zeros(0, np.int64)]
    for i, obj in enumerate(objects):
        for ring in (obj.outline_m, *obj.holes_m):
            pts = _open_ring(ring)
            if not len(pts):
                continue
            bottom = np.column_stack([pts, np.zeros(len(pts))])
            top = np.column_stack([pts, np.full(len(pts), float(height_m))])
            verticals = np.stack([bottom, top], axis=1)
            segments.extend([_ring_segments(bottom), _ring_segments(top), verticals])
            owner.append(np.full(3 * len(pts), i, np.int64))
    return np.concatenate(segments), np.concatenate(owner)


def _open_ring(ring: np.ndarray) -> np.ndarray:
    """A polygon's vertices ``(k, 2)`` without a closing vertex equal to the first."""
    pts = np.asarray(ring, np.float64).reshape(-1, 2)
    if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    return pts


def object_outlines(objects: list[MapObject]) -> tuple[np.ndarray, np.ndarray]:
    """Every object's outline and holes as 2-D line segments ``(n, 2, 2)`` metres (each ring
    closed: its last vertex joins its first), and for each segment its object's index."""
    segments: list[np.ndarray] = [np.zeros((0, 2, 2))]
    owner: list[np.ndarray] = [np.zeros(0, np.int64)]
    for i, obj in enumerate(objects):
        for ring in (obj.outline_m, *obj.holes_m):
            pts = _open_ring(ring)
            if len(pts):
                segments.append(_ring_segments(pts))
                owner.append(np.full(len(pts), i, np.int64))
    return np.concatenate(segments), np.concatenate(owner)
