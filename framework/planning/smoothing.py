"""From a cell path to waypoints a car-like vehicle can follow (its turning radius, 3.4.1).

Two stages, both on the cost map the path was planned on:

1. **Shortcutting** by line of sight: from each kept vertex, the farthest vertex of the
   polyline reachable by a straight segment that touches no forbidden cell and costs no more
   than the part of the polyline it replaces (:func:`~framework.planning._kernels.
   shortcut_kernel`). So the shortcut path costs at most the optimal cell path.
2. **Rounding the corners** (:mod:`framework.planning.corner_circles`): each corner becomes
   a turning circle of the preferred radius or ``R_min`` (a fillet cutting it inwards, a
   circle through it swinging outwards, or between), joined to its neighbours by common
   tangents; up to five consecutive corners may be left out, and a corner may stay sharp,
   whichever first gives pieces that touch no forbidden cell (depth first, bounded). Arcs
   are sampled with chords of at most ``arc_step_m``; corners left sharp are reported.

What is guaranteed: no segment of the waypoint polyline touches a forbidden cell (checked
segment by segment on return). When no corner is reported sharp, the waypoints lie on a
tangent-continuous curve of straight lines and arcs of radius >= ``R_min`` (the points
sampled on an arc lie on it), and the curvature of the circle through any three consecutive
waypoints is at most ``1 / R_min``. Not guaranteed: the cost of the arcs (they may cross
dearer cells than the corner they cut), the heading at the start (the vehicle's current
heading is not an input), and that a corner can be filleted at all: a sharp corner is
where the vehicle would have to reverse or the map leaves no room for its circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from framework.planning._kernels import shortcut_kernel
from framework.planning.corner_circles import chain_circles
from framework.planning.cost_map import CostMap
from framework.planning.segments import polyline_blocked, polyline_cost_m, to_cell_coords

SHORTCUT_REL_TOL = 1e-9
"""A shortcut may exceed the cost it replaces by this fraction (rounding of equal costs)."""
COLLINEAR_RAD = 1e-9


@dataclass(frozen=True, slots=True)
class SmoothedPath:
    """``shortcut_m`` the line-of-sight polyline ``(k, 2)`` m, ``waypoints_m`` the filleted
    one ``(n, 2)`` m, ``sharp_corners_m`` ``(s, 2)`` the corners left unfilleted,
    ``min_radius_m`` the smallest arc radius used (``inf`` if none), ``cost_m`` the
    waypoint polyline's cost (metres, :mod:`framework.planning.segments`)."""

    shortcut_m: np.ndarray
    waypoints_m: np.ndarray
    sharp_corners_m: np.ndarray
    min_radius_m: float
    cost_m: float

    @property
    def curvature_ok(self) -> bool:
        """True when every corner was filleted with radius >= R_min."""
        return len(self.sharp_corners_m) == 0


def dedupe(points: np.ndarray, tol_m: float = 1e-9) -> np.ndarray:
    """``points`` without vertices closer than ``tol_m`` to the previous kept one."""
    keep = [points[0]]
    for p in points[1:]:
        if math.hypot(p[0] - keep[-1][0], p[1] - keep[-1][1]) > tol_m:
            keep.append(p)
    return np.array(keep, dtype=np.float64)


def drop_collinear(points: np.ndarray) -> np.ndarray:
    """``points`` without interior vertices where the polyline goes straight on."""
    if len(points) < 3:
        return points
    keep = [points[0]]
    for i in range(1, len(points) - 1):
        u, v = points[i] - keep[-1], points[i + 1] - points[i]
        if abs(_deflection(u, v)) > COLLINEAR_RAD:
            keep.append(points[i])
    keep.append(points[-1])
    return np.array(keep)


def _deflection(u: np.ndarray, v: np.ndarray) -> float:
    """Signed turn (rad, + left) from direction ``u`` to direction ``v``."""
    return math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1])


def shortcut(cost_map: CostMap, points_m: np.ndarray) -> np.ndarray:
    """Stage 1 (module doc): the kept vertices of ``points_m`` ``(n, 2)`` metres."""
    c = to_cell_coords(cost_map, points_m)
    g = cost_map.geometry
    keep = shortcut_kernel(
        np.ascontiguousarray(c[:, 0]),
        np.ascontiguousarray(c[:, 1]),
        cost_map.penalty.reshape(-1),
        cost_map.forbidden.reshape(-1),
        g.width,
        g.height,
        SHORTCUT_REL_TOL,
    )
    return drop_collinear(np.asarray(points_m, dtype=np.float64)[keep])


def fillet(
    cost_map: CostMap,
    points_m: np.ndarray,
    min_radius_m: float,
    preferred_radius_m: float | None = None,
    arc_step_m: float = 0.1,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Stage 2 (module doc): ``(waypoints, sharp corners, smallest radius used)``."""
    pts = drop_collinear(dedupe(np.asarray(points_m, dtype=np.float64)))
    pref = max(preferred_radius_m or min_radius_m, min_radius_m)
    radii = sorted({pref, min_radius_m}, reverse=True)
    waypoints, sharp, used = chain_circles(
        pts, radii, arc_step_m, lambda poly: polyline_blocked(cost_map, poly)
    )
    return dedupe(waypoints), pts[sharp].reshape(-1, 2), used


def smooth_path(
    cost_map: CostMap,
    points_m: np.ndarray,
    min_radius_m: float,
    preferred_radius_m: float | None = None,
    arc_step_m: float = 0.1,
) -> SmoothedPath:
    """Both stages on the polyline ``points_m`` ``(n, 2)`` m (which must not be blocked)."""
    short = shortcut(cost_map, points_m)
    waypoints, sharp, used = fillet(cost_map, short, min_radius_m, preferred_radius_m, arc_step_m)
    if polyline_blocked(cost_map, waypoints):  # the stages never do this; keep it loud
        raise AssertionError("smoothing produced a polyline touching a forbidden cell")
    return SmoothedPath(short, waypoints, sharp, used, polyline_cost_m(cost_map, waypoints))
