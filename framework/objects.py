"""Objects of the thresholded map (thesis 3.4.6, fig. 3.37, 3.43-3.44).

The room map thresholded at 60% (fig. 3.37) is a binary image; its connected occupied
regions are the objects whose positions the operator inquires about (fig. 3.44) and whose
wire-frame models stand on the map in the pseudo-3-D display (fig. 3.43). This module finds
those regions, measures them and extrudes their outlines into 3-D wire frames.

Orientation: ``labels[iy, ix]`` with ``iy`` growing with world y. OpenCV treats a row index
as image y, so a point ``(x, y)`` returned by OpenCV on the label array is ``(ix, iy)``, and
the map from OpenCV coordinates to world metres is a scale and a translation (no flip):
angles measured by OpenCV are world angles, CCW from +x.

* A *cell-centre* coordinate ``c`` (a pixel of the label image) is at
  ``origin + (c + 0.5) * res`` (:meth:`GridGeometry.cell_to_world`).
* A *cell-corner* coordinate ``j`` (a lattice point between cells) is at ``origin + j * res``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from framework.decisions import OCCUPIED
from framework.grid import GridGeometry

APPROX_EPSILON_CELLS = 0.5  # cv2.approxPolyDP tolerance: half a cell


@dataclass(frozen=True, slots=True, eq=False)
class MapObject:
    """One 8-connected region of occupied cells, in world metres.

    ``centre_m``, ``size_m`` and ``angle_deg`` describe the minimum-area rotated rectangle
    (``cv2.minAreaRect``) of the region's cell centres, grown by one cell (half a cell on
    each side) so that an axis-aligned block of ``w x h`` cells measures exactly
    ``w*res x h*res``: ``size_m = (length, width)`` with ``length >= width``, ``angle_deg``
    in ``[0, 180)`` the direction of the length side, CCW from world +x. ``area_m2`` is the
    region's cell count times ``res**2``. ``outline_m`` ``(k, 2)`` is the region's outer
    boundary along cell edges (cell corners, not centres: a single cell's outline is its
    square), counter-clockwise, implicitly closed (the first vertex is not repeated),
    simplified by ``cv2.approxPolyDP`` at half a cell; ``holes_m`` the boundaries of the empty
    regions it encloses (a room's walls enclose the room), clockwise.

    Sizes are exact for axis-aligned blocks. For a rotated object they depend on how its
    cells were marked: marked by "cell centre inside" they come out within one cell of the
    true size; marked by "any part covered" (the ground-truth convention) up to about two
    cells larger, as the marked cells then reach out up to ``0.7 res`` beyond each side.
    """

    centre_m: tuple[float, float]
    size_m: tuple[float, float]
    angle_deg: float
    area_m2: float
    cells: int
    outline_m: np.ndarray
    holes_m: tuple[np.ndarray, ...] = field(default=())

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: metres and degrees rounded to 1e-6."""

        def r(v: float) -> float:
            return round(float(v), 6)

        return {
            "centre_m": [r(v) for v in self.centre_m],
            "size_m": [r(v) for v in self.size_m],
            "angle_deg": r(self.angle_deg),
            "area_m2": r(self.area_m2),
            "cells": self.cells,
            "outline_m": [[r(x), r(y)] for x, y in self.outline_m],
            "holes_m": [[[r(x), r(y)] for x, y in h] for h in self.holes_m],
        }


def _rectangle(
    centres_px: np.ndarray, geometry: GridGeometry
) -> tuple[tuple[float, float], tuple[float, float], float]:
    """Centre (world m), (length, width) m and angle (deg) of the grown min-area rectangle."""
    (cx, cy), _, _ = rect = cv2.minAreaRect(centres_px.astype(np.float32).reshape(-1, 1, 2))
    corners = cv2.boxPoints(rect).astype(np.float64)
    e1, e2 = corners[1] - corners[0], corners[2] - corners[1]
    n1, n2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    if n2 > n1 + 1e-4 or (abs(n2 - n1) <= 1e-4 and _angle(e2) < _angle(e1)):  # px, float32
        e1, n1, n2 = e2, n2, n1  # the length side first; a square takes its smaller angle
    if abs(n1 - n2) <= 1e-4:  # float32 noise of a square: its sides are equal
        n1 = n2 = 0.5 * (n1 + n2)
    res = geometry.resolution_m
    centre = geometry.cell_to_world(np.array([[cx, cy]]))[0]
    size = ((n1 + 1.0) * res, (n2 + 1.0) * res)
    angle = _angle(e1) if n1 > 1e-4 else 0.0
    return (float(centre[0]), float(centre[1])), size, angle


def _angle(v: np.ndarray) -> float:
    """Direction of ``v`` in degrees, folded into ``[0, 180)``, rounded off at 1e-6 deg."""
    a = math.degrees(math.atan2(float(v[1]), float(v[0]))) % 180.0
    a = round(a, 6)
    return 0.0 if a >= 180.0 else a


def _corner_mask(cells: np.ndarray) -> np.ndarray:
    """Lattice points (``(h+1, w+1)`` uint8, indexed ``[jy, jx]``) that are a corner of any
    cell of the mask ``cells``: their boundary runs along the region's cell edges."""
    h, w = cells.shape
    corners = np.zeros((h + 1, w + 1), dtype=np.uint8)
    for dy in (0, 1):
        for dx in (0, 1):
            corners[dy : dy + h, dx : dx + w] |= cells
    return corners


def _trace(cells: np.ndarray) -> np.ndarray:
    """Outer boundary of a connected region of cells (uint8 mask) as lattice points ``(k, 2)``
    ``(jx, jy)``, CCW with +y up, along cell edges.

    ``cv2.findContours`` follows the boundary of the corner mask 8-connectedly, so at a
    concave corner it steps diagonally past the corner point; that point (the one of the two
    candidates in the mask) is put back. Notches one cell wide are filled by the corner mask.
    """
    mask = np.pad(_corner_mask(cells), 1)  # keeps boundary lattice points off the image edge
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    chain = max(contours, key=len).reshape(-1, 2).astype(np.int64)
    nxt = np.roll(chain, -1, axis=0)
    out: list[np.ndarray] = []
    for p, q in zip(chain, nxt, strict=True):
        out.append(p)
        if p[0] != q[0] and p[1] != q[1]:
            for c in ((p[0], q[1]), (q[0], p[1])):
                if mask[c[1], c[0]]:
                    out.append(np.array(c))
                    break
    poly = np.array(out) - 1  # undo the padding
    x, y = poly[:, 0], poly[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        poly = poly[::-1]
    return poly


def _to_world(lattice: np.ndarray, offset: tuple[int, int], geometry: GridGeometry) -> np.ndarray:
    """Simplify a lattice polygon (``cv2.approxPolyDP``, half a cell) and place it: lattice
    point ``j`` of a crop starting at cell ``offset`` lies at ``origin + (offset + j) * res``."""
    pts = lattice.astype(np.int32).reshape(-1, 1, 2)
    poly = cv2.approxPolyDP(pts, APPROX_EPSILON_CELLS, True).reshape(-1, 2).astype(np.float64)
    origin = np.array([geometry.origin_x_m, geometry.origin_y_m])
    return origin + (poly + np.array(offset, dtype=np.float64)) * geometry.resolution_m


def _outlines(
    cells: np.ndarray, offset: tuple[int, int], geometry: GridGeometry
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Outer boundary (CCW) and hole boundaries (CW) of one 8-connected region, uint8
    ``cells`` cropped at cell ``offset = (ix0, iy0)``, in world metres. Holes are the
    4-connected empty regions the region encloses."""
    outer = _to_world(_trace(cells), offset, geometry)
    free = np.pad(1 - cells, 1)  # padded so that the outside is one region, label of (0, 0)
    n, comp = cv2.connectedComponents(free, connectivity=4)
    holes = []
    for k in range(1, n):
        if k == comp[0, 0]:
            continue
        hole = (comp == k).astype(np.uint8)
        ys, xs = np.nonzero(hole)
        y0, x0 = int(ys.min()), int(xs.min())
        crop = hole[y0 : ys.max() + 1, x0 : xs.max() + 1]
        ring = _to_world(_trace(crop)[::-1], (offset[0] + x0 - 1, offset[1] + y0 - 1), geometry)
        holes.append(ring)
    return outer, tuple(holes)


def find_objects(
    labels: np.ndarray, geometry: GridGeometry, min_area_m2: float = 0.02
) -> list[MapObject]:
    """The 8-connected regions of :data:`OCCUPIED` cells of ``labels`` (``[iy, ix]``, shape
    ``geometry.shape``) with an area of at least ``min_area_m2``, as :class:`MapObject`,
    ordered by their first cell in row-major order (lowest ``iy``, then lowest ``ix``)."""
    lab = np.asarray(labels)
    if lab.shape != geometry.shape:
        raise ValueError(f"labels have shape {lab.shape}, the grid is {geometry.shape}")
    if min_area_m2 < 0:
        raise ValueError(f"min_area_m2 must be >= 0, got {min_area_m2}")
    mask = (lab == OCCUPIED).astype(np.uint8)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    cell_area = geometry.resolution_m**2
    found: list[tuple[int, MapObject]] = []
    for k in range(1, n):  # component 0 is the background
        count = int(stats[k, cv2.CC_STAT_AREA])
        area = count * cell_area
        if area < min_area_m2 * (1.0 - 1e-9):
            continue
        x0, y0 = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        w, h = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        cells = comp[y0 : y0 + h, x0 : x0 + w] == k
        iy, ix = np.nonzero(cells)
        centres = np.column_stack([ix + x0, iy + y0])
        centre, size, angle = _rectangle(centres, geometry)
        outline, holes = _outlines(cells.astype(np.uint8), (x0, y0), geometry)
        first = int((y0 + iy[0]) * geometry.width + x0 + ix[0])  # nonzero is row-major
        found.append((first, MapObject(centre, size, angle, area, count, outline, holes)))
    return [obj for _, obj in sorted(found, key=lambda f: f[0])]


def extrude_wireframe(
    outline_m: np.ndarray, height_m: float, base_z_m: float = 0.0
) -> list[np.ndarray]:
    """A 3-D wire frame of a prism standing on the map (fig. 3.43): line strips, each
    ``(m, 3)`` metres. The bottom ring at ``base_z_m`` and the top ring at
    ``base_z_m + height_m`` (each closed: ``k + 1`` points), then one vertical edge (2 points)
    per outline vertex: ``k + 2`` strips for an outline of ``k`` distinct vertices (a closing
    vertex equal to the first is dropped)."""
    pts = np.asarray(outline_m, dtype=np.float64).reshape(-1, 2)
    if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    if len(pts) == 0:
        return []
    if not (height_m > 0 and math.isfinite(height_m)):
        raise ValueError(f"height_m must be positive and finite, got {height_m}")
    ring = np.vstack([pts, pts[:1]])
    z0, z1 = base_z_m, base_z_m + height_m
    bottom = np.column_stack([ring, np.full(len(ring), z0)])
    top = np.column_stack([ring, np.full(len(ring), z1)])
    edges = [np.array([[x, y, z0], [x, y, z1]]) for x, y in pts]
    return [bottom, top, *edges]


def format_objects(objects: list[MapObject]) -> str:
    """The object list (fig. 3.44) as a table: position, size, heading and area."""
    if not objects:
        return "objects          none"
    lines = [
        f"objects          {len(objects)}",
        "    #    x (m)    y (m)  length (m)  width (m)  angle (deg)  area (m2)",
    ]
    for i, o in enumerate(objects):
        lines.append(
            f"  {i:>3} {o.centre_m[0]:8.2f} {o.centre_m[1]:8.2f} {o.size_m[0]:11.2f} "
            f"{o.size_m[1]:10.2f} {o.angle_deg:12.1f} {o.area_m2:10.2f}"
        )
    return "\n".join(lines)
