"""Ray caster: analytic cases, the numba kernel against a numpy reference, and worlds against
brute-force ray marching."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from framework.sim import Annulus, Polygon, World, cast_rays
from framework.sim.world import _box_vertices

NO_CIRCLES = np.empty((0, 4))
NO_SEGMENTS = np.empty((0, 4))


# --- slow, obvious references -----------------------------------------------------------


def ref_ray_circle(o: np.ndarray, d: np.ndarray, centers: np.ndarray, radii: np.ndarray):
    """(n, k) first rim crossing; the kernel promises this arithmetic."""
    ocx = o[:, 0:1] - centers[None, :, 0]
    ocy = o[:, 1:2] - centers[None, :, 1]
    b = d[:, 0:1] * ocx + d[:, 1:2] * ocy
    c = ocx * ocx + ocy * ocy - radii[None, :] * radii[None, :]
    disc = b * b - c
    hit = disc > 0
    sq = np.sqrt(np.where(hit, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        far = np.where(b <= 0, sq - b, c / (-b - sq))
        near = np.where(b <= 0, c / far, -b - sq)
    t = np.where(near >= 0, near, far)
    return np.where(hit & (t >= 0), t, np.inf)


def ref_ray_segment(o: np.ndarray, d: np.ndarray, segs: np.ndarray):
    """(n, E) distance along each ray to each segment (x0, y0, x1, y1)."""
    dx, dy = d[:, 0:1], d[:, 1:2]
    ex, ey = (segs[:, 2] - segs[:, 0])[None, :], (segs[:, 3] - segs[:, 1])[None, :]
    wx, wy = segs[None, :, 0] - o[:, 0:1], segs[None, :, 1] - o[:, 1:2]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = (wx * ey - wy * ex) / denom
        s = (wx * dy - wy * dx) / denom
    ok = (denom != 0) & (t >= 0) & (s >= -1e-12) & (s <= 1 + 1e-12)
    return np.where(ok, t, np.inf)


def ref_cast(o, angles, circles, segs, max_range):
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    best = np.full(len(o), np.inf)
    if len(circles):
        inner = circles[circles[:, 2] > 0]
        centers = np.vstack([circles[:, :2], inner[:, :2]])
        radii = np.concatenate([circles[:, 3], inner[:, 2]])
        best = np.minimum(best, ref_ray_circle(o, d, centers, radii).min(axis=1))
    if len(segs):
        best = np.minimum(best, ref_ray_segment(o, d, segs).min(axis=1))
    best[best > max_range] = np.inf
    return best


def inside_rotated_box(pts, center, size, angle_deg):
    a = math.radians(angle_deg)
    rel = pts - np.asarray(center)
    u = rel[:, 0] * math.cos(a) + rel[:, 1] * math.sin(a)
    v = -rel[:, 0] * math.sin(a) + rel[:, 1] * math.cos(a)
    return (np.abs(u) <= size[0] / 2) & (np.abs(v) <= size[1] / 2)


# U shape, concave, = union of three axis-aligned rectangles (analytic containment)
U_VERTICES = np.array(
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (0.6, 1.0), (0.6, -0.5), (-0.6, -0.5), (-0.6, 1.0),
     (-1.0, 1.0)]
)  # fmt: skip
U_RECTS = [(-1.0, -1.0, 1.0, -0.5), (-1.0, -1.0, -0.6, 1.0), (0.6, -1.0, 1.0, 1.0)]


def inside_u(pts):
    x, y = pts[:, 0], pts[:, 1]
    out = np.zeros(len(pts), dtype=bool)
    for x0, y0, x1, y1 in U_RECTS:
        out |= (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    return out


def march(inside, o, angle, max_range, step=1e-4):
    """Index of the first marching sample inside an obstacle, or None."""
    t = np.arange(0.0, max_range + step, step)
    pts = o[None, :] + t[:, None] * np.array([math.cos(angle), math.sin(angle)])[None, :]
    hit = np.flatnonzero(inside(pts))
    return (t, None) if len(hit) == 0 else (t, int(hit[0]))


def check_against_marching(world, inside, n_rays, seed, box=3.0, max_range=6.0):
    rng = np.random.default_rng(seed)
    origins = rng.uniform(-box, box, (4 * n_rays, 2))
    origins = origins[~inside(origins)][:n_rays]
    # two rays in three aimed at a random point of an obstacle, the rest anywhere
    targets = rng.uniform(-box, box, (400 * n_rays, 2))
    targets = targets[inside(targets)][: len(origins)]
    assert len(targets) == len(origins)
    aim = targets - origins
    angles = np.where(
        np.arange(len(origins)) % 3 == 0,
        rng.uniform(-math.pi, math.pi, len(origins)),
        np.arctan2(aim[:, 1], aim[:, 0]),
    )
    dist = world.raycast(origins, angles, max_range)
    hits = 0
    for o, a, got in zip(origins, angles, dist, strict=True):
        t, i = march(inside, o, a, max_range)
        if i is None:
            assert got == np.inf, (o, a, got)
        else:
            hits += 1
            assert t[i - 1] - 1e-9 <= got <= t[i] + 1e-9, (o, a, got, t[i])
    assert hits > len(origins) // 2  # the test must actually exercise hits


# --- analytic cases ---------------------------------------------------------------------


@pytest.mark.parametrize("r", [0.1, 0.37, 1.0, 2.5])
def test_ray_from_centre_hits_exactly_radius(r):
    c = (0.3, -1.7)
    angles = np.linspace(-math.pi, math.pi, 3601)
    circles = np.array([[c[0], c[1], 0.0, r]])
    d = cast_rays(np.tile(c, (len(angles), 1)), angles, circles, NO_SEGMENTS, 10.0)
    assert np.all(d == r)


def test_ray_from_outside_towards_centre_hits_d_minus_r():
    rng = np.random.default_rng(1)
    angles = rng.uniform(-math.pi, math.pi, 500)
    dists = rng.uniform(1.5, 20.0, 500)
    c, r = np.array([0.5, 0.25]), 1.2
    origins = c - dists[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    got = cast_rays(origins, angles, np.array([[*c, 0.0, r]]), NO_SEGMENTS, 100.0)
    np.testing.assert_allclose(got, dists - r, rtol=0, atol=1e-12)


def test_off_axis_chord():
    h = np.linspace(-0.99, 0.99, 41)
    origins = np.column_stack([np.full_like(h, -3.0), h])
    got = cast_rays(origins, np.zeros_like(h), np.array([[0, 0, 0, 1.0]]), NO_SEGMENTS, 10.0)
    np.testing.assert_allclose(got, 3.0 - np.sqrt(1 - h**2), atol=1e-12)


def test_tangent_and_missing_rays_are_inf():
    circles = np.array([[0.0, 0.0, 0.0, 1.0]])
    origins = np.array([(-2.0, 1.0), (-2.0, 1.0 + 1e-9), (-2.0, -1.0), (2.0, 0.0), (0.0, 3.0)])
    angles = np.array([0.0, 0.0, 0.0, 0.0, 0.5 * math.pi])  # tangent x3, pointing away x2
    assert np.all(cast_rays(origins, angles, circles, NO_SEGMENTS, 10.0) == np.inf)


def test_annulus_from_inside_hits_inner_rim():
    circles = np.array([[0.0, 0.0, 1.0, 1.05]])
    angles = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    assert np.all(cast_rays(np.zeros((360, 2)), angles, circles, NO_SEGMENTS, 5.0) == 1.0)
    # off-centre inside the hollow: exit chord of the inner circle, not the outer rim
    got = cast_rays(np.array([[0.5, 0.0], [0.5, 0.0]]), np.array([0.0, math.pi]), circles,
                    NO_SEGMENTS, 5.0)  # fmt: skip
    np.testing.assert_allclose(got, [0.5, 1.5], atol=1e-12)
    # from outside: the outer rim
    got = cast_rays(np.array([[-3.0, 0.0]]), np.array([0.0]), circles, NO_SEGMENTS, 5.0)
    np.testing.assert_allclose(got, [3.0 - 1.05], atol=1e-12)


def test_segment_hits_and_vertex():
    diamond = Polygon(np.array([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]) + 3.0)
    world = World("d", (-5, -5, 10, 10), [], [diamond])
    # aimed exactly at vertices (shared by two edges) and at an edge midpoint
    origins = np.array([(0.0, 3.0), (3.0, 0.0), (0.0, 0.0)])
    angles = np.array([0.0, 0.5 * math.pi, math.pi / 4])
    got = world.raycast(origins, angles, 10.0)
    np.testing.assert_allclose(got, [2.0, 2.0, 3.0 * math.sqrt(2) - math.sqrt(0.5)], atol=1e-12)


def test_max_range_is_respected_inclusively():
    circles = np.array([[0.0, 0.0, 0.0, 1.0]])
    o = np.array([[-3.0, 0.0]] * 4)
    a = np.zeros(4)
    assert np.all(cast_rays(o, a, circles, NO_SEGMENTS, 1.999) == np.inf)
    assert np.all(cast_rays(o, a, circles, NO_SEGMENTS, 2.0) == 2.0)
    got = cast_rays(o, a, circles, NO_SEGMENTS, np.array([1.0, 2.0, 3.0, np.inf]))
    assert got.tolist() == [np.inf, 2.0, 2.0, 2.0]


def test_world_bounds_are_not_obstacles():
    world = World("empty", (-1.0, -1.0, 1.0, 1.0), [], [])
    got = world.raycast(np.zeros(2), np.linspace(0, 6, 50), np.inf)
    assert got.shape == (50,) and np.all(got == np.inf)


def test_ray_starting_inside_returns_zero():
    world = World(
        "w",
        (-5, -5, 5, 5),
        [Annulus((0.0, 0.0), 0.0, 0.5), Annulus((3.0, 0.0), 1.0, 1.2)],
        [Polygon(_box_vertices((-3.0, 0.0), (1.0, 1.0), 30.0)), Polygon(U_VERTICES + (0, 3.5))],
    )
    origins = np.array([(0.1, 0.1), (4.1, 0.0), (-3.0, 0.2), (-0.8, 3.5), (0.0, 2.8), (3.0, 0.0)])
    got = world.raycast(origins, np.full(len(origins), 0.3), 10.0)
    assert got[:5].tolist() == [0.0] * 5
    assert got[5] == 1.0  # inside the hollow of the annulus is free space


def test_bad_inputs_raise():
    with pytest.raises(ValueError):
        cast_rays(np.zeros((3, 2)), np.zeros(2), NO_CIRCLES, NO_SEGMENTS, 1.0)
    with pytest.raises(ValueError):
        cast_rays(np.zeros((1, 2)), np.array([np.nan]), NO_CIRCLES, NO_SEGMENTS, 1.0)
    with pytest.raises(ValueError):
        cast_rays(np.zeros((1, 2)), np.zeros(1), NO_CIRCLES, NO_SEGMENTS, -1.0)


# --- kernel vs numpy reference ----------------------------------------------------------

coords = st.floats(-5, 5, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    origins=hnp.arrays(np.float64, st.tuples(st.integers(1, 40), st.just(2)), elements=coords),
    segs=hnp.arrays(np.float64, st.tuples(st.integers(0, 30), st.just(4)), elements=coords),
    circ=hnp.arrays(np.float64, st.tuples(st.integers(0, 5), st.just(4)), elements=coords),
    seed=st.integers(0, 2**31),
    max_range=st.floats(0, 20),
)
def test_kernel_matches_numpy_reference(origins, segs, circ, seed, max_range):
    circles = circ.copy()
    circles[:, 2] = np.abs(circ[:, 2]) % 2.0 * (np.arange(len(circ)) % 2)  # some solid discs
    circles[:, 3] = circles[:, 2] + 0.01 + np.abs(circ[:, 3]) % 2.0
    angles = np.random.default_rng(seed).uniform(-4, 4, len(origins))
    got = cast_rays(origins, angles, circles, segs, max_range)
    want = ref_cast(origins, angles, circles, segs, max_range)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


# --- worlds against brute-force ray marching (step 1e-4) --------------------------------


def test_rotated_box_matches_marching():
    center, size, angle = (0.4, -0.3), (1.3, 0.6), 30.0
    world = World("box", (-3, -3, 3, 3), [], [Polygon(_box_vertices(center, size, angle))])
    check_against_marching(world, lambda p: inside_rotated_box(p, center, size, angle), 120, 3)


def test_concave_polygon_matches_marching():
    world = World("u", (-3, -3, 3, 3), [], [Polygon(U_VERTICES)])
    check_against_marching(world, inside_u, 150, 4, box=2.0)


def test_mixed_world_matches_marching():
    center, size, angle = (1.5, 1.5), (0.5, 0.3), -65.0
    world = World(
        "mixed",
        (-3, -3, 3, 3),
        [Annulus((0.0, 0.0), 1.0, 1.05)],
        [Polygon(_box_vertices(center, size, angle))],
    )

    def inside(p):
        r = np.hypot(p[:, 0], p[:, 1])
        return ((r >= 1.0) & (r <= 1.05)) | inside_rotated_box(p, center, size, angle)

    check_against_marching(world, inside, 120, 5)
