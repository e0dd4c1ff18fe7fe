"""Ground-truth raster: occupied if any sample point of the cell lies inside an obstacle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from framework.grid import GridGeometry
from framework.sim import (
    Annulus,
    Polygon,
    World,
    WorldConfig,
    cell_sample_offsets,
    free_space_raster,
    ground_truth_raster,
)
from framework.sim.world import _box_vertices, _wall_rectangles

CYLINDER = Path(__file__).resolve().parents[2] / "pipelines" / "worlds" / "cylinder.yaml"


def cylinder_world() -> World:
    return World.from_config(WorldConfig.model_validate(yaml.safe_load(CYLINDER.read_text())))


def brute_force_raster(world: World, g: GridGeometry, supersample: int) -> np.ndarray:
    """Every sample point of every cell, no bounding-box windows."""
    offsets = cell_sample_offsets(supersample) * g.resolution_m
    iy, ix = np.mgrid[0 : g.height, 0 : g.width]
    x0 = g.origin_x_m + ix.ravel() * g.resolution_m
    y0 = g.origin_y_m + iy.ravel() * g.resolution_m
    pts = np.stack([x0[:, None] + offsets[:, 0], y0[:, None] + offsets[:, 1]], axis=-1)
    inside = world.contains(pts.reshape(-1, 2)).reshape(len(x0), len(offsets))
    return inside.any(axis=1).reshape(g.shape)


def test_sample_offsets():
    off = cell_sample_offsets(5)
    assert off.shape == (25 + 8, 2)
    assert np.all((off > 0) & (off < 1))
    assert {0.1, 0.3, 0.5, 0.7, 0.9} <= set(np.round(off[:25, 0], 12))
    assert np.count_nonzero(np.min(np.minimum(off, 1 - off), axis=1) < 1e-5) == 8
    with pytest.raises(ValueError):
        cell_sample_offsets(0)


def test_box_inside_and_far_cells():
    g = GridGeometry(0.1, 40, 30, origin_x_m=-2.0, origin_y_m=-1.0)
    box = Polygon(_box_vertices((0.0, 0.0), (0.55, 0.35), 20.0))
    occ = ground_truth_raster(World("b", (-2, -1, 2, 2), [], [box]), g)
    assert occ.shape == (30, 40) and occ.dtype == np.bool_
    ix, iy = g.world_to_cell(np.array([[0.01, 0.01]]))[0]
    assert occ[iy, ix]  # the cell [0, 0.1) x [0, 0.1) lies inside the box
    ix, iy = g.world_to_cell(np.array([[1.5, 1.5]]))[0]
    assert not occ[iy, ix]
    assert 12 <= occ.sum() <= 40  # box area 0.19 m^2 = 19 cells, plus the cells it touches


def test_grid_aligned_box_marks_exactly_its_cells():
    # a box whose edges lie on cell borders touches but does not cover its neighbours
    g = GridGeometry(0.25, 8, 8)
    box = Polygon(np.array([(0.5, 0.5), (1.5, 0.5), (1.5, 1.5), (0.5, 1.5)]))
    occ = ground_truth_raster(World("a", (0, 0, 2, 2), [], [box]), g)
    want = np.zeros((8, 8), dtype=bool)
    want[2:6, 2:6] = True
    np.testing.assert_array_equal(occ, want)


@pytest.mark.parametrize("angle_deg", [0.0, 17.0, 45.0, 71.0, 90.0])
def test_wall_thinner_than_a_cell_marks_the_cells_it_crosses(angle_deg):
    res, n = 0.1, 5
    thickness = 0.3 * res  # thinner than a cell, thicker than sqrt(2) * res / n
    g = GridGeometry(res, 40, 40, origin_x_m=-2.0, origin_y_m=-2.0)
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), math.sin(a)])
    p0, p1 = -1.5 * u + 0.0123, 1.5 * u + 0.0123  # off the cell lattice
    world = World(
        "w", (-2, -2, 2, 2), [], [Polygon(v) for v in _wall_rectangles([p0, p1], thickness)]
    )
    occ = ground_truth_raster(world, g, supersample=n)
    # every cell whose sample lattice hull [0.1, 0.9]^2 the centre line crosses is occupied
    t = np.linspace(0.05, 0.95, 20_000)[:, None]
    line = p0 + t * (p1 - p0)
    frac = g.world_to_cell_coords(line)
    inner = np.all((frac % 1 >= 0.1) & (frac % 1 <= 0.9), axis=1)
    cells = np.unique(np.floor(frac[inner]).astype(int), axis=0)
    assert len(cells) >= 15
    assert np.all(occ[cells[:, 1], cells[:, 0]])
    # and no cell whose centre is farther than half the thickness + half a diagonal
    cx, cy = g.cell_centers()
    rel = np.stack([cx - p0[0], cy - p0[1]], axis=-1)
    along = np.clip(rel @ u, 0, 3.0)
    dist = np.linalg.norm(rel - along[..., None] * u, axis=-1)
    assert not np.any(occ & (dist > thickness / 2 + res * math.sqrt(2) / 2))


def test_cylinder_world_ring():
    res = 0.05
    g = GridGeometry(res, 120, 120, origin_x_m=-3.0, origin_y_m=-3.0)
    occ = ground_truth_raster(cylinder_world(), g)
    cx, cy = g.cell_centers()
    r = np.hypot(cx, cy)
    half_diag = res * math.sqrt(2) / 2
    assert np.all(occ[(r >= 1.0) & (r <= 1.05)])
    assert not np.any(occ[(r < 1.0 - half_diag) | (r > 1.05 + half_diag)])
    centre = g.world_to_cell(np.array([[0.0, 0.0]]))[0]
    assert not occ[centre[1], centre[0]]
    # the ring is closed: every direction from the centre meets an occupied cell
    angles = np.linspace(0, 2 * math.pi, 3600, endpoint=False)
    rs = np.linspace(0.9, 1.2, 300)
    pts = np.stack([np.outer(np.cos(angles), rs), np.outer(np.sin(angles), rs)], axis=-1)
    idx = g.world_to_cell(pts.reshape(-1, 2)).reshape(3600, 300, 2)
    assert np.all(occ[idx[..., 1], idx[..., 0]].any(axis=1))
    np.testing.assert_array_equal(free_space_raster(cylinder_world(), g), ~occ)


def test_windows_match_brute_force_and_clip_to_grid():
    rng = np.random.default_rng(11)
    circles = [Annulus(tuple(rng.uniform(-1, 3, 2)), 0.0, 0.3), Annulus((2.9, 0.1), 0.4, 0.47)]
    polys = [Polygon(_box_vertices(tuple(rng.uniform(-1, 3, 2)), (0.4, 0.2), 33.0))]
    polys += [Polygon(v) for v in _wall_rectangles([(-0.5, 2.5), (1.0, 2.6), (1.2, 3.5)], 0.02)]
    world = World("r", (-1, -1, 3, 3), circles, polys)
    g = GridGeometry(0.07, 37, 31, origin_x_m=-0.33, origin_y_m=-0.21)  # cuts obstacles
    for n in (1, 3, 5):
        np.testing.assert_array_equal(
            ground_truth_raster(world, g, n), brute_force_raster(world, g, n)
        )


def test_obstacles_outside_the_grid_are_ignored():
    g = GridGeometry(0.1, 10, 10)
    world = World("o", (-5, -5, 5, 5), [Annulus((-3.0, -3.0), 0.0, 1.0)], [])
    assert not ground_truth_raster(world, g).any()
