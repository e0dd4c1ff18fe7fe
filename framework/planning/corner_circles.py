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
TRIES_PER_CORNER = 20
"""Search budget: this many tried pieces per corner (plus 100) before the polyline is split
in two at its middle corner, which then stays sharp, and each half is chained alone."""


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


def _options(cands: list[list[TurnCircle]], i: int, skip: int) -> list[tuple[int, int]]:
    """What may follow level ``i``: levels ``i+1 .. i+skip`` (farthest first), turning
    circles before sharp points, so the search prefers fewer and rounder corners."""
    n = len(cands)
    js = range(min(n - 1, i + skip), i, -1)
    round_ = [(j, c) for j in js for c in range(len(cands[j])) if cands[j][c].radius_m > 0]
    return round_ + [(j, c) for j in js for c in range(len(cands[j])) if cands[j][c].radius_m == 0]


def chain_circles(
    points: np.ndarray,
    radii: list[float],
    step_m: float,
    blocked: Callable[[np.ndarray], bool],
    skip: int = 6,
) -> tuple[np.ndarray, list[int], float]:
    """Waypoints through the polyline ``points`` ``(n, 2)`` (module doc); the chain may
    leave out up to ``skip - 1`` consecutive corners when what replaces them is not
    blocked. Returns the waypoints, the indices of the corners kept sharp, and the smallest
    radius used. When the budget runs out, see :data:`TRIES_PER_CORNER`."""
    n = len(points)
    found = _chain(points, radii, step_m, blocked, skip)
    if found is not None or n <= 3:
        return found if found is not None else (points.copy(), list(range(1, n - 1)), math.inf)
    m = n // 2
    a_pts, a_sharp, a_r = chain_circles(points[: m + 1], radii, step_m, blocked, skip)
    b_pts, b_sharp, b_r = chain_circles(points[m:], radii, step_m, blocked, skip)
    sharp = a_sharp + [m] + [m + i for i in b_sharp]
    return np.vstack([a_pts, b_pts[1:]]), sharp, min(a_r, b_r)


def _chain(
    points: np.ndarray,
    radii: list[float],
    step_m: float,
    blocked: Callable[[np.ndarray], bool],
    skip: int,
) -> tuple[np.ndarray, list[int], float] | None:
    """The depth-first search of :func:`chain_circles`; None when out of budget."""
    n = len(points)
    budget = TRIES_PER_CORNER * n + 100
    cands: list[list[TurnCircle]] = [[TurnCircle(points[0], 0.0, 1.0)]]
    for i in range(1, n - 1):
        u_in = points[i] - points[i - 1]
        u_out = points[i + 1] - points[i]
        u_in, u_out = u_in / np.linalg.norm(u_in), u_out / np.linalg.norm(u_out)
        cands.append(corner_candidates(points[i], u_in, u_out, radii))
    cands.append([TurnCircle(points[-1], 0.0, 1.0)])
    # a frame: (level, candidate, entry point, its options, next option, piece into it)
    stack = [[0, 0, points[0], _options(cands, 0, skip), 0, points[:1]]]
    tries = 0
    while stack and stack[-1][0] != n - 1 and tries < budget:
        frame = stack[-1]
        level, cand, entry, opts, k = frame[:5]
        if k >= len(opts):
            stack.pop()
            continue
        frame[4] = k + 1
        tries += 1
        j, c = opts[k]
        prev, circ = cands[level][cand], cands[j][c]
        t = tangent(prev, circ)
        if t is None:
            continue
        arc = arc_points(prev, entry, t[0], step_m)
        if arc is None:
            continue
        piece = np.vstack([arc, t[1:]])
        if not blocked(piece):
            stack.append([j, c, t[1], _options(cands, j, skip), 0, piece])
    if not stack or stack[-1][0] != n - 1:
        return None
    chosen = [(f[0], cands[f[0]][f[1]]) for f in stack[1:-1]]
    sharp = [i for i, circ in chosen if circ.radius_m == 0.0]
    used = min((circ.radius_m for _, circ in chosen if circ.radius_m > 0.0), default=math.inf)
    return np.vstack([f[5] for f in stack]), sharp, used
