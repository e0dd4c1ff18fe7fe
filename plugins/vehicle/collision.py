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


def _segments_meet_rect(p0: np.ndarray, p1: np.ndarray, rect: Rect) -> np.ndarray:
    """Liang-Barsky: whether each segment ``p0 -> p1`` ``(n, 2)`` meets the rectangle."""
    d = p1 - p0
    t0, t1 = np.zeros(len(p0)), np.ones(len(p0))
    ok = np.ones(len(p0), dtype=bool)
    for axis, lo, hi in ((0, rect[0], rect[1]), (1, rect[2], rect[3])):
        q, dq = p0[:, axis], d[:, axis]
        flat = dq == 0.0
        ok &= ~flat | ((q >= lo) & (q <= hi))
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - q) / dq, (hi - q) / dq
        t0 = np.where(flat, t0, np.maximum(t0, np.minimum(ta, tb)))
        t1 = np.where(flat, t1, np.minimum(t1, np.maximum(ta, tb)))
    return ok & (t0 <= t1)


def _point_in_polygons(pt: np.ndarray, edges: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Crossing-number test of one point against each polygon (edges grouped by ``starts``)."""
    x0, y0, x1, y1 = edges.T
    straddle = (y0 > pt[1]) != (y1 > pt[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (pt[1] - y0) * (x1 - x0) / (y1 - y0)
    crossings = (straddle & (pt[0] < x_cross)).astype(np.int64)
    odd: np.ndarray = np.add.reduceat(crossings, starts) % 2 == 1
    return odd


class FootprintContact:
    """Tests a footprint ``rect`` (vehicle frame, metres) against the obstacles of ``world``;
    the world's polygon edges are gathered once."""

    def __init__(self, world: World, rect: Rect) -> None:
        self.world, self.rect = world, rect
        self._corners = np.array([(rect[a], rect[b]) for a in (0, 1) for b in (2, 3)])
        polys = world.polygons
        self._edges = np.vstack([p.edges for p in polys]) if polys else np.empty((0, 4))
        sizes = np.array([len(p.vertices) for p in polys], dtype=np.int64)
        self._starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self._owner = np.repeat(np.arange(len(sizes)), sizes)
        self._n_polygons = len(sizes)
        self.reach_m = float(np.max(np.hypot(self._corners[:, 0], self._corners[:, 1])))
        self._corner_list = [(float(u), float(v)) for u, v in self._corners]
        self._bboxes = [tuple(float(v) for v in p.bbox) for p in polys]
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
        if self._n_polygons == 0 or not candidates:
            return None
        e = self._edges
        local = np.hstack([_to_vehicle(pose, e[:, :2]), _to_vehicle(pose, e[:, 2:])])
        meets = _segments_meet_rect(local[:, :2], local[:, 2:], self.rect)
        hit = np.bincount(self._owner[meets], minlength=self._n_polygons) > 0
        hit |= _point_in_polygons(self._corners[0], local, self._starts)
        keep = np.zeros(self._n_polygons, dtype=bool)
        keep[candidates] = True
        hit &= keep  # the others are provably clear (broad phase)
        if not hit.any():
            return None
        j = int(np.argmax(hit))
        x0, y0, x1, y1 = self.world.polygons[j].bbox
        return f"polygon {j} with bbox [{x0:.3f}, {y0:.3f}, {x1:.3f}, {y1:.3f}]"
