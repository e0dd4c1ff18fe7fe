"""Exact analytic ray casting and point containment against circles and polygon edges.

Rays are ``origin + t * (cos a, sin a)``, ``t >= 0`` in metres; a ray's distance is the
smallest ``t`` at which it meets a circle rim or a segment, ``np.inf`` when there is none.
Ray vs circle solves ``t^2 + 2bt + c = 0`` with the cancellation-free root forms (a ray from
a circle's centre hits at exactly its radius); ray vs segment solves the 2x2 cross-product
system. Both run in numba kernels (one pass over rays x primitives, no temporaries; about
6x the equivalent numpy tables), behind public functions that check shapes and values.
The kernels sit here rather than in ``framework/kernels/`` only because this module owns
them for now; the numpy references they are tested against live in ``tests/sim``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

_SEGMENT_PARAM_EPS = 1e-12  # a ray through a shared vertex must hit one of its two edges


class RayScene(NamedTuple):
    """Circles and segments laid out for :func:`_cast_kernel` (structure of arrays, metres):
    every rim (outer rims, then the inner rims of annuli) as ``cx, cy, r``, every segment as
    its start ``x0, y0`` and edge vector ``ex, ey``. Built once by :func:`prepare_scene` for
    a scene cast many times (``World`` keeps one)."""

    cx: np.ndarray
    cy: np.ndarray
    r: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    ex: np.ndarray
    ey: np.ndarray


def prepare_scene(circles: np.ndarray, segments: np.ndarray) -> RayScene:
    """The :class:`RayScene` of ``circles`` ``(k, 4)`` and ``segments`` ``(E, 4)`` (rows as in
    :func:`cast_rays`); raises ``ValueError`` if any is not finite."""
    circ = np.asarray(circles, dtype=np.float64).reshape(-1, 4)
    segs = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if not (np.all(np.isfinite(circ)) and np.all(np.isfinite(segs))):
        raise ValueError("circles and segments must be finite")
    inner = circ[circ[:, 2] > 0]
    rims = np.vstack([circ[:, [0, 1, 3]], inner[:, [0, 1, 2]]]).reshape(-1, 3)
    cx, cy, r = (np.ascontiguousarray(col) for col in rims.T)
    return RayScene(
        cx,
        cy,
        r,
        np.ascontiguousarray(segs[:, 0]),
        np.ascontiguousarray(segs[:, 1]),
        segs[:, 2] - segs[:, 0],
        segs[:, 3] - segs[:, 1],
    )


def _checked_rays(
    origins: np.ndarray, angles_rad: np.ndarray, max_range_m: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Origins ``(n, 2)``, angles ``(n,)`` and per-ray maximum ranges ``(n,)`` (float64,
    contiguous), or ``ValueError`` for bad shapes, non-finite rays or a negative range."""
    org = np.asarray(origins, dtype=np.float64)
    ang = np.asarray(angles_rad, dtype=np.float64)
    if org.ndim != 2 or org.shape[1] != 2 or ang.shape != (len(org),):
        raise ValueError(f"need origins (n, 2) and angles (n,), got {org.shape}, {ang.shape}")
    if not (np.isfinite(org).all() and np.isfinite(ang).all()):
        raise ValueError("origins and angles must be finite")
    if np.ndim(max_range_m) == 0:  # one range for all rays: checked once
        r = float(max_range_m)
        if math.isnan(r) or r < 0:
            raise ValueError("max_range_m must be >= 0 (inf allowed)")
        return org, ang, np.full(ang.shape, r)
    max_r = np.ascontiguousarray(
        np.broadcast_to(np.asarray(max_range_m, dtype=np.float64), ang.shape)
    )
    if np.any(np.isnan(max_r)) or np.any(max_r < 0):
        raise ValueError("max_range_m must be >= 0 (inf allowed)")
    return org, ang, max_r


def cast_rays(
    origins: np.ndarray,
    angles_rad: np.ndarray,
    circles: np.ndarray,
    segments: np.ndarray,
    max_range_m: float | np.ndarray,
) -> np.ndarray:
    """Distance (metres) to the first surface along each ray, ``inf`` beyond ``max_range_m``.

    ``origins`` ``(n, 2)``, ``angles_rad`` ``(n,)`` CCW from +x; ``circles`` ``(k, 4)`` rows
    ``cx, cy, r_in, r_out`` (``r_in == 0``: solid disc, no inner rim); ``segments`` ``(E, 4)``
    rows ``x0, y0, x1, y1``; ``max_range_m`` scalar or ``(n,)``, inclusive. Surfaces only:
    a ray that starts inside a solid is not detected here (``World.raycast`` does that).
    """
    org, ang, max_r = _checked_rays(origins, angles_rad, max_range_m)
    return _cast(org, ang, prepare_scene(circles, segments), max_r)


def cast_rays_in_scene(
    origins: np.ndarray, angles_rad: np.ndarray, scene: RayScene, max_range_m: float | np.ndarray
) -> np.ndarray:
    """:func:`cast_rays` against a scene prepared once (:func:`prepare_scene`)."""
    org, ang, max_r = _checked_rays(origins, angles_rad, max_range_m)
    return _cast(org, ang, scene, max_r)


def _cast(org: np.ndarray, ang: np.ndarray, scene: RayScene, max_r: np.ndarray) -> np.ndarray:
    return _cast_kernel(
        np.ascontiguousarray(org[:, 0]),
        np.ascontiguousarray(org[:, 1]),
        np.cos(ang),
        np.sin(ang),
        *scene,
        max_r,
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cast_kernel(ox, oy, dx, dy, cx, cy, r, x0, y0, ex, ey, max_r):
    """Per ray, the smallest hit over circle rims (``cx, cy, r``) and segments (``x0, y0``
    plus edge vector ``ex, ey``), all structure-of-arrays. The arithmetic is the numpy
    reference's; the segment loop is branch-free so LLVM vectorises it (random hit/miss
    branches cost 3x)."""
    n = ox.shape[0]
    out = np.empty(n)
    for i in range(n):
        best = np.inf
        for k in range(cx.shape[0]):
            ocx = ox[i] - cx[k]
            ocy = oy[i] - cy[k]
            b = dx[i] * ocx + dy[i] * ocy
            c = ocx * ocx + ocy * ocy - r[k] * r[k]
            disc = b * b - c
            if disc <= 0.0:
                continue
            sq = np.sqrt(disc)
            if b <= 0.0:
                far = sq - b
                near = c / far
            else:
                near = -b - sq
                far = c / near
            t = near if near >= 0.0 else far
            if 0.0 <= t < best:
                best = t
        for k in range(x0.shape[0]):
            denom = dx[i] * ey[k] - dy[i] * ex[k]
            wx = x0[k] - ox[i]
            wy = y0[k] - oy[i]
            safe = denom if denom != 0.0 else 1.0  # a select, not a branch
            t = (wx * ey[k] - wy * ex[k]) / safe
            s = (wx * dy[i] - wy * dx[i]) / safe
            ok = (denom != 0.0) & (t >= 0.0) & (s >= -_SEGMENT_PARAM_EPS)
            ok = ok & (s <= 1.0 + _SEGMENT_PARAM_EPS)
            best = min(best, t if ok else np.inf)
        out[i] = best if best <= max_r[i] else np.inf
    return out


def points_inside(
    points: np.ndarray, circles: np.ndarray, segments: np.ndarray, polygon_starts: np.ndarray
) -> np.ndarray:
    """Whether each point ``(n, 2)`` lies inside any circle or polygon, bool ``(n,)``.

    ``circles`` ``(k, 4)`` as in :func:`cast_rays` (inside: ``r_in <= d <= r_out``, rims
    included); ``segments`` ``(E, 4)`` the edges of all polygons concatenated, polygon ``p``
    owning rows ``polygon_starts[p]:polygon_starts[p + 1]`` (``polygon_starts`` has one entry
    per polygon plus the final ``E``). Polygons use the even-odd rule, each on its own, so
    overlapping polygons (wall joints) stay solid.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    circ = np.asarray(circles, dtype=np.float64).reshape(-1, 4)
    segs = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    starts = np.asarray(polygon_starts, dtype=np.int64)
    if starts.ndim != 1 or len(starts) < 1 or starts[0] != 0 or starts[-1] != len(segs):
        raise ValueError("polygon_starts must run from 0 to len(segments)")
    return _inside_kernel(
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        np.ascontiguousarray(circ),
        np.ascontiguousarray(segs),
        starts,
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inside_kernel(px, py, circ, segs, starts):
    """Same tests as ``Annulus.contains`` and ``Polygon.contains`` in ``world.py``."""
    n_poly = starts.shape[0] - 1
    lo = np.empty((n_poly, 2))
    hi = np.empty((n_poly, 2))
    for p in range(n_poly):
        lo[p, 0] = lo[p, 1] = np.inf
        hi[p, 0] = hi[p, 1] = -np.inf
        for e in range(starts[p], starts[p + 1]):
            lo[p, 0] = min(lo[p, 0], segs[e, 0])
            lo[p, 1] = min(lo[p, 1], segs[e, 1])
            hi[p, 0] = max(hi[p, 0], segs[e, 0])
            hi[p, 1] = max(hi[p, 1], segs[e, 1])
    out = np.zeros(px.shape[0], dtype=np.bool_)
    for i in range(px.shape[0]):
        x, y = px[i], py[i]
        for k in range(circ.shape[0]):
            d2 = (x - circ[k, 0]) ** 2 + (y - circ[k, 1]) ** 2
            if circ[k, 2] * circ[k, 2] <= d2 <= circ[k, 3] * circ[k, 3]:
                out[i] = True
                break
        for p in range(n_poly):
            if out[i]:
                break
            if x < lo[p, 0] or x > hi[p, 0] or y < lo[p, 1] or y > hi[p, 1]:
                continue
            odd = False
            for e in range(starts[p], starts[p + 1]):
                x0, y0, x1, y1 = segs[e, 0], segs[e, 1], segs[e, 2], segs[e, 3]
                if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
                    odd = not odd
            out[i] = odd
    return out
