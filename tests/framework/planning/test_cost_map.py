"""Cost map: inflation against a brute-force disc-meets-square test, penalties by label."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import GridGeometry
from framework.planning import PlannerConfig, build_cost_map, inflate
from framework.planning import config as planning_config
from plugins.vehicle import kinematics
from tests.framework.planning.maps import random_labels


def _inflate_brute(occupied: np.ndarray, radius_m: float, res: float) -> np.ndarray:
    """A cell is forbidden if the disc about its centre meets an occupied cell's square
    (in cell units, where centres and borders are exact)."""
    h, w = occupied.shape
    out = occupied.copy()
    occ = np.argwhere(occupied)
    r = radius_m / res
    for iy in range(h):
        for ix in range(w):
            cx, cy = ix + 0.5, iy + 0.5
            for oy, ox in occ:
                nx = min(max(cx, ox), ox + 1)
                ny = min(max(cy, oy), oy + 1)
                if math.hypot(cx - nx, cy - ny) < r:
                    out[iy, ix] = True
                    break
    return out


@pytest.mark.parametrize("radius_m", [0.0, 0.05, 0.1, 0.25, 0.36, 0.5])
def test_inflation_matches_brute_force(radius_m: float) -> None:
    rng = np.random.default_rng(int(radius_m * 100))
    occupied = rng.random((17, 23)) < 0.04
    got = inflate(occupied, radius_m, 0.1)
    assert np.array_equal(got, _inflate_brute(occupied, radius_m, 0.1))


def test_penalties_by_label() -> None:
    rng = np.random.default_rng(3)
    geo = GridGeometry(0.1, 30, 20)
    labels, prob = random_labels(rng, geo.shape, 0.05, 0.2)
    cfg = PlannerConfig(occupancy_weight=3.0, unknown_cost_per_m=1.5, inflation_radius_m=0.12)
    cm = build_cost_map(labels, prob, geo, cfg)
    free = ~cm.forbidden
    assert cm.forbidden[labels == OCCUPIED].all()
    assert np.array_equal(np.isinf(cm.penalty), cm.forbidden)
    unk, emp = free & (labels == UNKNOWN), free & (labels == EMPTY)
    assert np.all(cm.penalty[unk] == 1.5)
    assert np.allclose(cm.penalty[emp], 3.0 * prob[emp])
    assert cm.inflation_m == 0.12


def test_bad_inputs_are_refused() -> None:
    geo = GridGeometry(0.1, 4, 3)
    with pytest.raises(ValueError, match="shape"):
        build_cost_map(np.zeros((3, 3), np.uint8), np.zeros((3, 3)), geo)
    with pytest.raises(ValueError, match="labels"):
        build_cost_map(np.full(geo.shape, 7, np.uint8), np.zeros(geo.shape), geo)
    with pytest.raises(ValueError, match="probabilities"):
        build_cost_map(np.zeros(geo.shape, np.uint8), np.full(geo.shape, 1.5), geo)


def test_vehicle_figures_agree_with_the_vehicle_plugin() -> None:
    assert planning_config.FOOTPRINT_M == kinematics.FOOTPRINT_M
    assert planning_config.REAR_OVERHANG_M == kinematics.REAR_OVERHANG_M
    assert planning_config.WHEELBASE_M == kinematics.WHEELBASE_M
    assert planning_config.MAX_STEERING_DEG == kinematics.MAX_STEERING_DEG
    r_min = abs(kinematics.turning_radius(math.radians(kinematics.MAX_STEERING_DEG)))
    assert PlannerConfig().min_turning_radius_m == pytest.approx(r_min)
    corners = kinematics.footprint_rect()
    far = max(math.hypot(x, y) for x in corners[:2] for y in corners[2:])
    assert PlannerConfig(inflation="circumscribed").inflation_m() == pytest.approx(far)
    assert PlannerConfig().inflation_m() == pytest.approx(0.36)
