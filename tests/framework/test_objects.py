"""Objects of the thresholded map (3.4.6): regions at known world positions and sizes on a
grid with a non-zero origin, outlines on cell edges, wire frames."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import GridGeometry
from framework.objects import MapObject, extrude_wireframe, find_objects, format_objects

RES = 0.1
GEO = GridGeometry(RES, 80, 60, origin_x_m=-2.35, origin_y_m=1.15)  # x to 5.65, y to 7.15
ROT_CENTRE, ROT_SIZE, ROT_ANGLE = (3.6, 5.8), (1.2, 0.5), 30.0


def rotated_rectangle_cells() -> np.ndarray:
    """Cells whose centre lies inside the rotated rectangle (centre-inside rasterisation)."""
    xs, ys = GEO.cell_centers()
    a = math.radians(ROT_ANGLE)
    dx, dy = xs - ROT_CENTRE[0], ys - ROT_CENTRE[1]
    u, v = dx * math.cos(a) + dy * math.sin(a), -dx * math.sin(a) + dy * math.cos(a)
    return (np.abs(u) <= ROT_SIZE[0] / 2) & (np.abs(v) <= ROT_SIZE[1] / 2)


def scene() -> np.ndarray:
    labels = np.full(GEO.shape, EMPTY, dtype=np.uint8)
    labels[40:, :] = UNKNOWN  # unknown cells are not objects
    labels[2:12, 55:65] = OCCUPIED  # a ring of walls around an 8 x 8 cell hole
    labels[3:11, 56:64] = EMPTY
    labels[5:9, 10:20] = OCCUPIED  # A: 10 x 4 cells at iy 5..8, ix 10..19
    labels[20:35, 40:43] = OCCUPIED  # B: 3 x 15 cells at iy 20..34, ix 40..42
    labels[rotated_rectangle_cells()] = OCCUPIED
    labels[55, 75] = OCCUPIED  # a speck of one cell (0.01 m2)
    labels[50, 2:4] = OCCUPIED  # two cells, 0.02 m2: kept at the default min area
    return labels


@pytest.fixture(scope="module")
def objects() -> list[MapObject]:
    return find_objects(scene(), GEO)


def corners(poly: np.ndarray) -> set[tuple[float, float]]:
    return {(round(float(x), 9), round(float(y), 9)) for x, y in poly}


def test_found_in_row_major_order_and_the_speck_dropped(objects):
    # first cells: ring iy 2, A iy 5, B iy 20, rotated iy ~41, pair iy 50 (speck at iy 55)
    assert len(objects) == 5
    ring, a, b, rot, pair = objects
    assert ring.cells == 100 - 64 and a.cells == 40 and b.cells == 45 and pair.cells == 2
    assert pair.area_m2 == pytest.approx(0.02)
    assert rot.centre_m[1] > 5.0


def test_axis_aligned_rectangles_are_exact(objects):
    _, a, b, _, _ = objects
    # A covers x in [-2.35 + 1.0, -2.35 + 2.0], y in [1.15 + 0.5, 1.15 + 0.9]
    assert a.centre_m == pytest.approx((-0.85, 1.85), abs=1e-6)
    assert a.size_m == pytest.approx((1.0, 0.4), abs=1e-6)
    assert a.angle_deg == 0.0 and a.area_m2 == pytest.approx(0.4)
    assert corners(a.outline_m) == {(-1.35, 1.65), (-0.35, 1.65), (-0.35, 2.05), (-1.35, 2.05)}
    assert a.holes_m == ()
    # B covers x in [1.65, 1.95], y in [3.15, 4.65]: its long side runs along world y
    assert b.centre_m == pytest.approx((1.8, 3.9), abs=1e-6)
    assert b.size_m == pytest.approx((1.5, 0.3), abs=1e-6)
    assert b.angle_deg == 90.0
    assert corners(b.outline_m) == {(1.65, 3.15), (1.95, 3.15), (1.95, 4.65), (1.65, 4.65)}


def test_rotated_rectangle_within_half_a_cell_and_one_cell(objects):
    rot = objects[3]
    assert abs(rot.centre_m[0] - ROT_CENTRE[0]) <= RES / 2
    assert abs(rot.centre_m[1] - ROT_CENTRE[1]) <= RES / 2
    assert abs(rot.size_m[0] - ROT_SIZE[0]) <= RES and abs(rot.size_m[1] - ROT_SIZE[1]) <= RES
    # one cell over the 1.2 m length turns the long side by at most atan(0.1 / 1.2) ~ 4.8 deg
    assert abs(rot.angle_deg - ROT_ANGLE) <= 5.0
    assert rot.area_m2 == pytest.approx(rotated_rectangle_cells().sum() * RES**2)
    # the simplified outline stays within half a cell (+ the cell itself) of the rectangle
    a = math.radians(ROT_ANGLE)
    d = rot.outline_m - np.array(ROT_CENTRE)
    u = d[:, 0] * math.cos(a) + d[:, 1] * math.sin(a)
    v = -d[:, 0] * math.sin(a) + d[:, 1] * math.cos(a)
    reach = math.sqrt(2) * RES
    assert np.all(np.abs(u) <= ROT_SIZE[0] / 2 + reach)
    assert np.all(np.abs(v) <= ROT_SIZE[1] / 2 + reach)


def test_ring_of_walls_has_its_hole(objects):
    ring = objects[0]
    # outer cells ix 55..64, iy 2..11 -> x [-2.35 + 5.5, -2.35 + 6.5], y [1.15 + .2, 1.15 + 1.2]
    assert corners(ring.outline_m) == {(3.15, 1.35), (4.15, 1.35), (4.15, 2.35), (3.15, 2.35)}
    assert len(ring.holes_m) == 1
    # hole cells ix 56..63, iy 3..10 -> x [3.25, 4.05], y [1.45, 2.25]
    assert corners(ring.holes_m[0]) == {(3.25, 1.45), (4.05, 1.45), (4.05, 2.25), (3.25, 2.25)}
    assert ring.size_m == pytest.approx((1.0, 1.0), abs=1e-6) and ring.angle_deg == 0.0


def test_min_area_and_a_single_cell_object():
    labels = np.zeros(GEO.shape, dtype=np.uint8)
    labels[55, 75] = OCCUPIED
    assert find_objects(labels, GEO) == []
    (speck,) = find_objects(labels, GEO, min_area_m2=0.0)
    # the centre of cell (75, 55): x = -2.35 + 7.55, y = 1.15 + 5.55
    assert speck.centre_m == pytest.approx((5.2, 6.7), abs=1e-6)
    assert speck.size_m == pytest.approx((RES, RES), abs=1e-9)
    assert corners(speck.outline_m) == {(5.15, 6.65), (5.25, 6.65), (5.25, 6.75), (5.15, 6.75)}
    with pytest.raises(ValueError, match="shape"):
        find_objects(labels[:, :10], GEO)


def test_diagonal_neighbours_are_one_object():
    labels = np.zeros(GEO.shape, dtype=np.uint8)
    labels[10, 10] = labels[11, 11] = labels[12, 12] = OCCUPIED
    (diag,) = find_objects(labels, GEO)
    assert diag.cells == 3 and diag.angle_deg == 45.0
    # centres span sqrt(2) * 2 cells along the diagonal, plus one cell
    assert diag.size_m == pytest.approx((2 * math.sqrt(2) * RES + RES, RES), abs=1e-6)


def test_wireframe_strips_count_and_heights():
    outline = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5], [0.0, 0.5]])
    strips = extrude_wireframe(outline, 0.7, base_z_m=0.1)
    assert len(strips) == 4 + 2
    bottom, top, *edges = strips
    assert bottom.shape == top.shape == (5, 3)
    np.testing.assert_array_equal(bottom[:, 2], 0.1)
    np.testing.assert_allclose(top[:, 2], 0.8)
    np.testing.assert_array_equal(bottom[0], bottom[-1])  # rings are closed
    np.testing.assert_array_equal(top[:4, :2], outline)
    for edge, (x, y) in zip(edges, outline, strict=True):
        np.testing.assert_allclose(edge, [[x, y, 0.1], [x, y, 0.8]])
    closed = np.vstack([outline, outline[:1]])  # a repeated first vertex changes nothing
    assert len(extrude_wireframe(closed, 0.7)) == 6
    assert extrude_wireframe(np.zeros((0, 2)), 1.0) == []
    with pytest.raises(ValueError, match="height_m"):
        extrude_wireframe(outline, 0.0)


def test_format_and_as_dict(objects):
    text = format_objects(objects)
    lines = text.splitlines()
    assert lines[0].split() == ["objects", "5"]
    assert "length (m)" in lines[1] and len(lines) == 2 + 5
    assert lines[3].split()[:6] == ["1", "-0.85", "1.85", "1.00", "0.40", "0.0"]
    assert format_objects([]) == "objects          none"
    d = objects[1].as_dict()
    assert d["centre_m"] == [-0.85, 1.85] and d["cells"] == 40
    assert json.loads(json.dumps(d)) == d


def signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_concave_corner_and_one_cell_hole_are_exact():
    labels = np.zeros(GEO.shape, dtype=np.uint8)
    labels[10:12, 10:14] = OCCUPIED  # an L: 4 x 2 cells along x ...
    labels[12:14, 10:12] = OCCUPIED  # ... and 2 x 2 above its left end
    labels[30:33, 30:33] = OCCUPIED  # a 3 x 3 block with its middle cell empty
    labels[31, 31] = EMPTY
    ell, ring = find_objects(labels, GEO)
    x0, y0 = -2.35 + 1.0, 1.15 + 1.0  # lower-left corner of cell (10, 10)
    expected = [(0, 0), (4, 0), (4, 2), (2, 2), (2, 4), (0, 4)]  # in cells, CCW
    got = [((x - x0) / RES, (y - y0) / RES) for x, y in ell.outline_m]
    k = got.index(pytest.approx((0.0, 0.0), abs=1e-6))
    assert got[k:] + got[:k] == [pytest.approx(e, abs=1e-6) for e in expected]
    assert signed_area(ell.outline_m) == pytest.approx(ell.area_m2)  # CCW, the cells' area
    (hole,) = ring.holes_m
    # cell (31, 31): x in [-2.35 + 3.1, -2.35 + 3.2], y in [1.15 + 3.1, 1.15 + 3.2]
    assert corners(hole) == {(0.75, 4.25), (0.85, 4.25), (0.85, 4.35), (0.75, 4.35)}
    assert signed_area(hole) == pytest.approx(-(RES**2))  # clockwise
    assert signed_area(ring.outline_m) + signed_area(hole) == pytest.approx(ring.area_m2)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.05, 0.6))
def test_random_maps_every_occupied_cell_in_one_object(seed, fill):
    geo = GridGeometry(0.25, 17, 11, origin_x_m=1.3, origin_y_m=-0.6)
    labels = (np.random.default_rng(seed).random(geo.shape) < fill).astype(np.uint8)
    objs = find_objects(labels, geo, min_area_m2=0.0)
    assert sum(o.cells for o in objs) == int(labels.sum())
    for o in objs:
        assert o.area_m2 == pytest.approx(o.cells * 0.25**2)
        for poly in (o.outline_m, *o.holes_m):
            j = (poly - [1.3, -0.6]) / 0.25  # outline vertices are lattice points (cell corners)
            np.testing.assert_allclose(j, np.rint(j), atol=1e-9)
        assert o.size_m[0] >= o.size_m[1] >= 0.25 - 1e-9
        assert 0.0 <= o.angle_deg < 180.0
