"""Curvature-bounded paths through the corners of a polyline: circles and their tangents.

Each interior corner ``V`` of a polyline (deflection ``phi``, inner bisector ``n_in``) is
replaced by a *turning circle* of radius ``R >= R_min``, turned in the corner's direction,
with its centre on the inner bisector at ``V + d n_in``: ``d = R / cos(phi / 2)`` is the
classic fillet (tangent to both segments, cutting the corner inwards), ``d = R`` a circle
through ``V`` (the path swings out and touches ``V``), smaller ``d`` swings out further.
The start and the goal are circles of radius 0. Consecutive circles are joined by their
directed common tangent (a Dubins CSC piece), each circle traversed in its own direction
between the tangent points, so the curve is tangent-continuous with curvature ``0`` or
``1 / R``. A corner may also stay sharp (radius 0 at ``V``) when nothing else fits.

The circles are chosen corner by corner, depth first with backtracking, taking the first
candidate whose incoming tangent and the previous circle's arc touch no forbidden cell.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

MAX_EXTRA_SWEEP_RAD = 0.5 * math.pi
"""An arc may turn at most this much more than its corner's deflection (no loops)."""
MAX_TRIES = 2000


@dataclass(frozen=True, slots=True)
class TurnCircle:
    """``centre`` (m), ``radius_m`` (0: a point), ``turn`` +1 counter-clockwise / -1."""

    centre: np.ndarray
    radius_m: float
    turn: float
    deflection_rad: float = 0.0

    @property
    def signed_radius(self) -> float:
        return self.turn * self.radius_m


def tangent(a: TurnCircle, b: TurnCircle) -> tuple[np.ndarray, np.ndarray] | None:
    """Points where the directed tangent leaving ``a`` (in its turn) meets ``b`` (in its
    turn), or None when the circles leave no such tangent. With signed radii ``rho`` (centre
    on the left of the travel at distance ``rho``) the tangent's left normal ``n`` satisfies
    ``(c_b - c_a) . n = rho_b - rho_a``; the tangent points are ``c - rho n``."""
    d = b.centre - a.centre
    length = math.hypot(d[0], d[1])
    k = b.signed_radius - a.signed_radius
    if length == 0.0 or abs(k) > length:
        return None
    dh = d / length
    perp = np.array([-dh[1], dh[0]])
    q = k / length
    n = q * dh + math.sqrt(max(0.0, 1.0 - q * q)) * perp
    return a.centre - a.signed_radius * n, b.centre - b.signed_radius * n


def arc_points(circle: TurnCircle, p_in: np.ndarray, p_out: np.ndarray, step_m: float):
    """Points from ``p_in`` to ``p_out`` along ``circle`` in its turn, chords at most
    ``step_m``; None if the arc would turn too far (a loop)."""
    if circle.radius_m == 0.0:
        return np.array([p_in])
    c = circle.centre
    a0 = math.atan2(p_in[1] - c[1], p_in[0] - c[0])
    a1 = math.atan2(p_out[1] - c[1], p_out[0] - c[0])
    sweep = ((a1 - a0) * circle.turn) % (2.0 * math.pi)
    if sweep > 2.0 * math.pi - 1e-9:
        sweep = 0.0
    if sweep > abs(circle.deflection_rad) + MAX_EXTRA_SWEEP_RAD:
        return None
    k = max(1, math.ceil(sweep * circle.radius_m / step_m))
    ang = a0 + circle.turn * sweep * np.arange(k + 1) / k
    pts = c + circle.radius_m * np.column_stack([np.cos(ang), np.sin(ang)])
    pts[0], pts[-1] = p_in, p_out
    return pts


def corner_candidates(
    v: np.ndarray, u_in: np.ndarray, u_out: np.ndarray, radii: list[float]
) -> list[TurnCircle]:
    """Turning circles for corner ``v`` (module doc), fillet first, the sharp point last."""
    phi = math.atan2(u_in[0] * u_out[1] - u_in[1] * u_out[0], float(u_in @ u_out))
    turn = math.copysign(1.0, phi)
    bis = u_out - u_in
    n_in = bis / math.hypot(bis[0], bis[1])
    cos_half = math.cos(0.5 * abs(phi))
    out = []
    for r in radii:
        for d in (r / cos_half, 0.5 * r * (1.0 + 1.0 / cos_half), r, 0.5 * r, 0.0):
            out.append(TurnCircle(v + d * n_in, r, turn, phi))
    out.append(TurnCircle(v.copy(), 0.0, turn, phi))
    return out


def chain_circles(
    points: np.ndarray,
    radii: list[float],
    step_m: float,
    blocked: Callable[[np.ndarray], bool],
) -> tuple[np.ndarray, list[int], float]:
    """Waypoints through the polyline ``points`` ``(n, 2)`` (module doc). Returns the
    waypoints, the indices of the corners left sharp, and the smallest radius used."""
    n = len(points)
    ends = [TurnCircle(points[0], 0.0, 1.0), TurnCircle(points[-1], 0.0, 1.0)]
    cands: list[list[TurnCircle]] = [[ends[0]]]
    for i in range(1, n - 1):
        u_in = points[i] - points[i - 1]
        u_out = points[i + 1] - points[i]
        u_in, u_out = u_in / np.linalg.norm(u_in), u_out / np.linalg.norm(u_out)
        cands.append(corner_candidates(points[i], u_in, u_out, radii))
    cands.append([ends[1]])
    # state per level: chosen circle, its entry point, the pieces so far
    choice = [0] * n
    entry: list[np.ndarray] = [points[0]] * n
    pieces: list[np.ndarray] = [points[:1]] * n
    level, tries = 1, 0
    while 0 < level < n:
        tries += 1
        if tries > MAX_TRIES:
            break
        prev = cands[level - 1][choice[level - 1]]
        ok = False
        while choice[level] < len(cands[level]):
            circ = cands[level][choice[level]]
            t = tangent(prev, circ)
            if t is not None:
                arc = arc_points(prev, entry[level - 1], t[0], step_m)
                if arc is not None:
                    piece = np.vstack([arc, t[1:]])
                    if not blocked(piece):
                        entry[level], pieces[level] = t[1], piece
                        ok = True
                        break
            choice[level] += 1
        if ok:
            level += 1
            if level < n:
                choice[level] = 0
        else:
            level -= 1
            if level > 0:
                choice[level] += 1
    if level < n:  # no chain found: every corner sharp (the polyline itself)
        return points.copy(), list(range(1, n - 1)), math.inf
    chosen = [cands[i][choice[i]] for i in range(n)]
    sharp = [i for i in range(1, n - 1) if chosen[i].radius_m == 0.0]
    used = min((c.radius_m for c in chosen if c.radius_m > 0.0), default=math.inf)
    return np.vstack(pieces[1:]), sharp, used
