"""Exact footprint-versus-world contact test for the simulated vehicle.

The footprint is a rectangle in the vehicle frame (``x_min, x_max, y_min, y_max``). It
touches a polygon when a polygon edge meets the rectangle (Liang-Barsky clipping) or the
rectangle lies wholly inside the polygon (one corner inside); it touches an annulus (a disc
when ``r_in = 0``) when the rectangle's distances from the centre, which span
``[d_min, d_max]``, meet ``[r_in, r_out]``. Contact on a boundary counts as touching.

A broad phase in plain floats runs first: a polygon whose bounding box misses the
footprint's (world-axis) bounding box, or a circle whose disc misses that box or whose hole
holds the whole footprint (every corner within ``reach`` of the pose), is skipped without the
exact test. The
answer is the same; most steps of a drive through a room touch no candidate at all.
"""

from __future__ import annotations

import math

import numpy as np

from framework.geometry import Pose2D
from framework.sim.world import World

Rect = tuple[float, float, float, float]


def _to_vehicle(pose: Pose2D, xy: np.ndarray) -> np.ndarray:
    c, s = np.cos(pose.theta), np.sin(pose.theta)
    d = xy - np.array([pose.x, pose.y])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


def _segment_meets_rect(u0: float, v0: float, u1: float, v1: float, rect: Rect) -> bool:
    """Liang-Barsky: whether the segment ``(u0, v0) -> (u1, v1)`` (vehicle frame, metres)
    meets the rectangle (boundary included)."""
    t0, t1 = 0.0, 1.0
    for q, dq, lo, hi in ((u0, u1 - u0, rect[0], rect[1]), (v0, v1 - v0, rect[2], rect[3])):
        if dq == 0.0:
            if not lo <= q <= hi:
                return False
            continue
        ta, tb = (lo - q) / dq, (hi - q) / dq
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    return t0 <= t1


class FootprintContact:
    """Tests a footprint ``rect`` (vehicle frame, metres) against the obstacles of ``world``;
    the world's polygon edges are gathered once."""

    def __init__(self, world: World, rect: Rect) -> None:
        self.world, self.rect = world, rect
        self._corners = np.array([(rect[a], rect[b]) for a in (0, 1) for b in (2, 3)])
        polys = world.polygons
        self._n_polygons = len(polys)
        self.reach_m = float(np.max(np.hypot(self._corners[:, 0], self._corners[:, 1])))
        self._corner_list = [(float(u), float(v)) for u, v in self._corners]
        self._bboxes = [tuple(float(v) for v in p.bbox) for p in polys]
        # each polygon's edges (x0, y0, x1, y1), world metres, as plain floats: the exact
        # test runs on the broad phase's few candidates, where numpy on 2-vectors costs more
        self._poly_edges = [[tuple(float(v) for v in e) for e in p.edges] for p in polys]
        self._rings = [
            (float(c.center[0]), float(c.center[1]), c.r_in, c.r_out) for c in world.circles
        ]

    def __call__(self, pose: Pose2D) -> str | None:
        """The first obstacle the footprint at ``pose`` touches, described for the log
        (``circle 0 at (x, y) r=...``, ``polygon 2 with bbox [...]``), or None."""
        x, y, reach = float(pose.x), float(pose.y), self.reach_m
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        xs = [x + c * u - s * v for u, v in self._corner_list]
        ys = [y + s * u + c * v for u, v in self._corner_list]
        bx0, bx1, by0, by1 = min(xs), max(xs), min(ys), max(ys)  # the footprint's bbox
        circles = [
            i
            for i, (cx, cy, r_in, r_out) in enumerate(self._rings)
            if r_in - reach <= math.hypot(x - cx, y - cy)
            and math.hypot(max(bx0 - cx, 0.0, cx - bx1), max(by0 - cy, 0.0, cy - by1)) <= r_out
        ]
        polygons = [
            j
            for j, (x0, y0, x1, y1) in enumerate(self._bboxes)
            if x0 <= bx1 and bx0 <= x1 and y0 <= by1 and by0 <= y1
        ]
        if not circles and not polygons:
            return None
        return self._circle(pose, circles) or self._polygon(pose, polygons)

    def _circle(self, pose: Pose2D, candidates: list[int]) -> str | None:
        rect = self.rect
        for i in candidates:
            c = self.world.circles[i]
            centre = _to_vehicle(pose, np.array([c.center], dtype=np.float64))[0]
            near = np.clip(centre, [rect[0], rect[2]], [rect[1], rect[3]])
            d_min = float(np.hypot(*(centre - near)))
            d_max = float(np.max(np.hypot(*(self._corners - centre).T)))
            if d_min <= c.r_out and d_max >= c.r_in:
                return f"circle {i} at ({c.center[0]:.3f}, {c.center[1]:.3f}) r={c.r_out:.3f}"
        return None

    def _polygon(self, pose: Pose2D, candidates: list[int]) -> str | None:
        """The first candidate polygon (lowest index) with an edge that meets the footprint,
        or that holds the footprint's first corner (crossing-number test): the exact test,
        edge by edge in the vehicle frame, on the broad phase's candidates only."""
        if self._n_polygons == 0 or not candidates:
            return None
        c, s = float(np.cos(pose.theta)), float(np.sin(pose.theta))  # as _to_vehicle
        px, py = pose.x, pose.y
        rect = self.rect
        cu, cv = self._corner_list[0]
        for j in candidates:
            inside = False
            for x0, y0, x1, y1 in self._poly_edges[j]:
                dx0, dy0, dx1, dy1 = x0 - px, y0 - py, x1 - px, y1 - py
                u0, v0 = c * dx0 + s * dy0, -s * dx0 + c * dy0  # the edge, vehicle frame
                u1, v1 = c * dx1 + s * dy1, -s * dx1 + c * dy1
                if _segment_meets_rect(u0, v0, u1, v1, rect):
                    break
                if (v0 > cv) != (v1 > cv) and cu < u0 + (cv - v0) * (u1 - u0) / (v1 - v0):
                    inside = not inside
            else:
                if not inside:
                    continue
            x0, y0, x1, y1 = self.world.polygons[j].bbox
            return f"polygon {j} with bbox [{x0:.3f}, {y0:.3f}, {x1:.3f}, {y1:.3f}]"
        return None
