"""Segment cost and blocking against the exact clipping reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.grid import GridGeometry
from framework.planning import CostMap, polyline_blocked, polyline_cost_m
from tests.framework.planning.reference import crossed_cells, line_cost


def _map(rng, w=12, h=9, p_forbid=0.0):
    pen = rng.uniform(0.0, 3.0, (h, w))
    pen[rng.random((h, w)) < p_forbid] = np.inf
    return CostMap.from_penalty(GridGeometry(0.5, w, h, -1.0, 2.0), pen)


def _segments(rng, n):
    pts = rng.uniform([0.0, 0.0], [12.0, 9.0], (n, 2, 2))
    # include grid-aligned and vertex-crossing cases
    pts[: n // 4] = np.floor(pts[: n // 4] * 2) / 2
    pts[n // 4 : n // 3, 1, 0] = pts[n // 4 : n // 3, 0, 0]
    return pts


def test_segment_cost_is_the_exact_line_integral() -> None:
    rng = np.random.default_rng(11)
    cm = _map(rng)
    for a, b in _segments(rng, 400):
        world = np.array([a, b]) * 0.5 + [-1.0, 2.0]
        want = line_cost(cm.penalty, np.array([a, b])) * 0.5
        assert polyline_cost_m(cm, world) == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_blocking_covers_every_crossed_forbidden_cell() -> None:
    rng = np.random.default_rng(12)
    cm = _map(rng, p_forbid=0.15)
    agree = 0
    for a, b in _segments(rng, 600):
        world = np.array([a, b]) * 0.5 + [-1.0, 2.0]
        crossed = crossed_cells(a, b)
        hits = any(cm.forbidden[iy, ix] for ix, iy, _ in crossed)
        blocked = polyline_blocked(cm, world)
        assert blocked or not hits  # conservative: never misses a crossed forbidden cell
        agree += blocked == hits
        assert math.isinf(polyline_cost_m(cm, world)) == hits
    assert agree > 500  # and only rarely blocks for a cell merely touched


def test_leaving_the_grid_is_blocked_and_infinite() -> None:
    cm = _map(np.random.default_rng(1))
    seg = np.array([[0.0, 3.0], [-1.5, 3.0]])
    assert polyline_blocked(cm, seg)
    assert math.isinf(polyline_cost_m(cm, seg))
