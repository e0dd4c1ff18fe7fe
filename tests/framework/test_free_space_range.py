"""``fusion.occupied_max_range_m``: readings beyond a range sensor's limit are fused as free
space only (framework/sensor_models.py ``free_space_windows``, framework/fusion/global_grid.py
``view_windows``): free up to where their window would start, nothing from there on; nearer
readings are fused as before; the option is validated against the rule and the sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from framework.blackboard import DropCounter
from framework.fusion.global_grid import GlobalGridConfig, GlobalGridFusion
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.observations import RangeObservation
from framework.sensor_models import GaussianRangeModel, HistogramRangeModel

GEO = GridGeometry(0.1, 80, 20)  # 8 x 2 m
FIVE = [0.1, 0.2, 0.4, 0.2, 0.1]


def _fused(ranges: list[float], **fusion) -> OccupancyGrid:
    """A fresh map after one view of beams along +x from (0.05, 1.05)."""
    models = {"ir": HistogramRangeModel(FIVE, 0.1)}
    cfg = GlobalGridConfig(kind="global_grid", free_probability=0.3, **fusion)
    gg = GlobalGridFusion(cfg, lambda: OccupancyGrid(GEO), models, DropCounter())
    n = len(ranges)
    obs = RangeObservation(0, "ir", np.zeros((n, 2)), np.zeros(n), np.array(ranges),
                           np.ones(n, dtype=bool))  # fmt: skip
    gg.integrate(obs, Pose2D(0.05, 1.05, 0.0))
    return gg.global_map


def test_free_space_windows_are_one_free_bin_ending_where_the_window_starts():
    model = HistogramRangeModel(FIVE, 0.1)
    r = np.array([3.47, 0.12])
    whole, free = model.windows(r), model.free_space_windows(r, 0.3)
    np.testing.assert_array_equal(free.n_bins, [1, 1])
    np.testing.assert_allclose(free.masses[:, 0], [0.3, 0.3])
    np.testing.assert_allclose(free.window_start_m[0], whole.window_start_m[0] - 0.1)
    assert free.window_start_m[1] == 0.0  # a window starting at the sensor: its bin there
    with pytest.raises(ValueError, match="free_probability"):
        model.free_space_windows(r, 0.5)


def test_a_reading_beyond_the_limit_clears_the_cells_before_its_window_and_no_further():
    # 3.47 m: the window of five 0.1 m bins starts at 3.47 - 0.25 = 3.22 m; the cells whose
    # centres lie before 3.2 m are free, the window's cells and those behind never observed
    grid = _fused([3.47], occupied_max_range_m={"ir": 2.0})
    row = grid.probabilities()[10]
    seen = grid.observed[10]
    centres = (np.arange(GEO.width) + 0.5) * 0.1
    assert np.allclose(row[centres < 3.1], 0.3, atol=1e-6)
    assert not seen[centres > 3.25].any() and np.allclose(row[centres > 3.25], 0.5)
    assert (row <= 0.5 + 1e-6).all()  # no cell occupied anywhere


def test_readings_within_the_limit_are_fused_as_before():
    limited = _fused([1.53], occupied_max_range_m={"ir": 2.0})
    plain = _fused([1.53])
    assert np.array_equal(limited.log_odds, plain.log_odds)
    assert limited.probabilities()[10].max() > 0.54  # the surface is still placed
    far_plain = _fused([3.47])
    assert far_plain.probabilities()[10].max() > 0.54  # without the limit: placed far too


def test_the_limit_applies_per_sensor_and_to_the_surface_windows():
    # a limit for another name leaves "ir" alone (caught at construction: not a sensor)
    with pytest.raises(ValueError, match=r"\['sonar'\].*valid choices: \['ir'\]"):
        _fused([3.47], occupied_max_range_m={"sonar": 2.0})
    surface = _fused([3.47], occupied_max_range_m={"ir": 2.0}, inverse_model="surface")
    assert surface.probabilities()[10].max() <= 0.5 + 1e-6


def test_the_limit_applies_to_the_named_sensor_only():
    # two range sensors on one map, the limit for "ir" alone: the same far reading places a
    # surface from "sonar" and none from "ir"
    models = {"ir": HistogramRangeModel(FIVE, 0.1), "sonar": HistogramRangeModel(FIVE, 0.1)}
    cfg = GlobalGridConfig(kind="global_grid", free_probability=0.3,
                           occupied_max_range_m={"ir": 2.0})  # fmt: skip
    gg = GlobalGridFusion(cfg, lambda: OccupancyGrid(GEO), models, DropCounter())
    for source, y in (("ir", 0.55), ("sonar", 1.55)):
        obs = RangeObservation(0, source, np.zeros((1, 2)), np.zeros(1), np.array([3.47]),
                               np.ones(1, dtype=bool))  # fmt: skip
        gg.integrate(obs, Pose2D(0.05, y, 0.0))
    p = gg.global_map.probabilities()
    assert p[5].max() <= 0.5 + 1e-6  # the ir row: free space only
    assert p[15].max() > 0.54  # the sonar row: its surface placed


def test_the_limit_needs_the_bayes_rule_and_a_positive_range():
    with pytest.raises(ValidationError, match="rule: bayes"):
        GlobalGridConfig(kind="global_grid", rule="thesis", occupied_max_range_m={"ir": 2.0})
    with pytest.raises(ValidationError, match="greater than 0"):
        GlobalGridConfig(kind="global_grid", occupied_max_range_m={"ir": 0.0})


def test_mixed_views_clear_far_beams_and_place_near_ones():
    # one view, four bearings: only the near beam places an occupied cell
    models = {"ir": GaussianRangeModel(0.05, 0.1)}
    cfg = GlobalGridConfig(kind="global_grid", occupied_max_range_m={"ir": 2.0})
    gg = GlobalGridFusion(cfg, lambda: OccupancyGrid(GridGeometry(0.1, 100, 100)), models,
                          DropCounter())  # fmt: skip
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])
    ranges = np.array([1.52, 3.03, 4.48, 2.47])
    obs = RangeObservation(0, "ir", np.zeros((4, 2)), angles, ranges, np.ones(4, dtype=bool))
    gg.integrate(obs, Pose2D(5.05, 5.05, 0.0))
    occupied = np.argwhere(gg.global_map.probabilities() > 0.6)
    assert len(occupied) >= 1
    xs = (occupied[:, 1] + 0.5) * 0.1
    ys = (occupied[:, 0] + 0.5) * 0.1
    assert np.allclose(ys, 5.05, atol=0.06) and np.all(np.abs(xs - 6.55) < 0.2)
