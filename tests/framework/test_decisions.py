"""Decision rules (3.21, unknown band, threshold); never-observed cells stay unknown."""

from __future__ import annotations

import numpy as np

from framework.decisions import (
    EMPTY,
    OCCUPIED,
    UNKNOWN,
    BandDecision,
    MapDecision,
    ThresholdDecision,
)
from framework.grid import GridGeometry, OccupancyGrid, logit


def grid_with(ps: list[float], observed: list[bool]) -> OccupancyGrid:
    g = OccupancyGrid(GridGeometry(0.1, len(ps), 1))
    g.log_odds[0, :] = [np.float32(logit(p)) if p != 0.5 else 0.0 for p in ps]
    g.observed[0, :] = observed
    return g


def test_map_rule_exact_half_is_unknown():
    g = grid_with([0.2, 0.5, 0.5000001, 0.8, 0.9], [True, True, True, True, False])
    labels = MapDecision().decide(g)[0].tolist()
    assert labels == [EMPTY, UNKNOWN, OCCUPIED, OCCUPIED, UNKNOWN]


def test_band_rule():
    g = grid_with([0.3, 0.45, 0.55, 0.7], [True] * 4)
    labels = BandDecision(0.4, 0.6).decide(g)[0].tolist()
    assert labels == [EMPTY, UNKNOWN, UNKNOWN, OCCUPIED]


def test_threshold_rule_60_percent():
    g = grid_with([0.59, 0.61, 0.3, 0.9], [True, True, True, False])
    labels = ThresholdDecision(0.6).decide(g)[0].tolist()
    assert labels == [EMPTY, OCCUPIED, EMPTY, UNKNOWN]
