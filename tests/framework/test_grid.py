"""Occupancy grid geometry and storage (3.3.1): world/cell transforms, prior, clamps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.grid import GridGeometry, OccupancyGrid, logit, probability_from_log_odds

GEO = GridGeometry(0.1, 30, 20, origin_x_m=-1.0, origin_y_m=2.0)


def test_shape_and_extent():
    assert GEO.shape == (20, 30)
    assert GEO.extent_m == pytest.approx((3.0, 2.0))


def test_world_to_cell_and_back():
    # the lower-left corner of cell (0, 0) is the origin; cell (ix, iy) spans [o + i*res, ...)
    pts = np.array([[-1.0, 2.0], [-0.95, 2.05], [0.2499, 3.0], [-1.0001, 1.9999]])
    assert GEO.world_to_cell(pts).tolist() == [[0, 0], [0, 0], [12, 10], [-1, -1]]
    centres = GEO.cell_to_world(np.array([[0, 0], [29, 19]]))
    assert centres == pytest.approx(np.array([[-0.95, 2.05], [1.95, 3.95]]))
    assert GEO.world_to_cell(centres).tolist() == [[0, 0], [29, 19]]
    xs, ys = GEO.cell_centers()
    assert xs.shape == GEO.shape and xs[0, 0] == pytest.approx(-0.95)
    assert ys[19, 0] == pytest.approx(3.95)  # row iy grows with world y
    assert GEO.contains_cell(29, 19) and not GEO.contains_cell(30, 0)


def test_bad_geometry_is_refused():
    with pytest.raises(ValueError, match="resolution"):
        GridGeometry(0.0, 10, 10)
    with pytest.raises(ValueError, match="size"):
        GridGeometry(0.1, 0, 10)


def test_prior_clamps_and_observed_mask():
    g = OccupancyGrid(GEO, prior=0.3, clamp_min=0.01, clamp_max=0.99)
    assert g.log_odds.dtype == np.float32 and not g.observed.any()
    assert g.probabilities() == pytest.approx(np.full(GEO.shape, 0.3), abs=1e-6)
    lo, hi = g.clamp_log_odds
    assert float(lo) == pytest.approx(math.log(0.01 / 0.99), rel=1e-6)
    assert float(hi) == pytest.approx(-float(lo), rel=1e-6)
    g.log_odds[0, 0] = 3.0
    g.observed[0, 0] = True
    c = g.copy()
    g.reset()
    assert c.log_odds[0, 0] == 3.0 and c.observed[0, 0]
    assert not g.observed.any() and g.log_odds[0, 0] == pytest.approx(logit(0.3))
    with pytest.raises(ValueError, match="clamp_min < prior"):
        OccupancyGrid(GEO, prior=0.5, clamp_min=0.6, clamp_max=0.9)


def test_half_is_exact_and_probabilities_are_finite():
    p = probability_from_log_odds(np.array([0.0, -50.0, 50.0], dtype=np.float32))
    assert p[0] == 0.5 and 0.0 <= p[1] < 1e-20 and p[2] == 1.0
    assert np.all(np.isfinite(p))
