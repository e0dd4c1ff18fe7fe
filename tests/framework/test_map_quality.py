"""Map quality against ground truth: every metric on hand-made grids, worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import GridGeometry, OccupancyGrid, logit
from framework.map_quality import (
    P_CLIP,
    TRUTH_CONVENTION,
    map_quality,
    wall_cells_reached,
)

EM, OC, UN = int(EMPTY), int(OCCUPIED), int(UNKNOWN)
GEO = GridGeometry(1.0, 3, 2, origin_x_m=-1.0, origin_y_m=2.0)  # rows iy = 0, 1; cols ix = 0..2


def grid_with(p: list[list[float]], observed: list[list[bool]]) -> OccupancyGrid:
    g = OccupancyGrid(GEO)
    g.log_odds[...] = np.array([[logit(v) for v in row] for row in p], dtype=np.float32)
    g.observed[...] = np.array(observed)
    return g


# truth        labels (decided)          P(occ)            observed
#  T F F       O E O                     0.9 0.2 0.7       1 1 1
#  T F F       E U U(unobserved)         0.4 0.5 0.5       1 1 0
TRUTH = np.array([[True, False, False], [True, False, False]])
LABELS = np.array([[OC, EM, OC], [EM, UN, UN]], dtype=np.uint8)
P = [[0.9, 0.2, 0.7], [0.4, 0.5, 0.5]]
OBSERVED = [[True, True, True], [True, True, False]]


def test_every_metric_on_a_hand_made_grid():
    q = map_quality(grid_with(P, OBSERVED), LABELS, TRUTH)
    # 6 cells, 5 observed, 4 decided (the observed unknown one is undecided), 2 truly occupied
    assert (q.cells, q.observed_cells, q.decided_cells, q.truth_occupied_cells) == (6, 5, 4, 2)
    assert q.coverage == pytest.approx(5 / 6)
    assert q.coverage_free == pytest.approx(3 / 4)  # free cells: 4, of them observed: 3
    assert q.coverage_occupied == 1.0
    assert q.undecided_observed == pytest.approx(1 / 5)
    # correct: (0,0) occupied/T and (0,1) empty/F; wrong: (0,2) occupied/F, (1,0) empty/T
    assert q.accuracy_observed == pytest.approx(2 / 4)
    assert q.accuracy_all == pytest.approx(2 / 6)
    assert q.false_occupied_rate == pytest.approx(1 / 4)
    assert q.false_empty_rate == pytest.approx(1 / 4)
    # cross-entropy, observed: t = 1,0,0,1,0 against p = .9,.2,.7,.4,.5
    ce_obs = [-math.log(0.9), -math.log(0.8), -math.log(0.3), -math.log(0.4), -math.log(0.5)]
    assert q.cross_entropy_observed == pytest.approx(sum(ce_obs) / 5, rel=1e-6)
    assert q.cross_entropy_all == pytest.approx((sum(ce_obs) + math.log(2)) / 6, rel=1e-6)
    # Brier: .1^2 + .2^2 + .7^2 + .6^2 + .5^2 = 1.15 over 5; + .5^2 over 6
    assert q.brier_observed == pytest.approx(1.15 / 5, rel=1e-6)
    assert q.brier_all == pytest.approx(1.40 / 6, rel=1e-6)
    assert q.truth_convention == TRUTH_CONVENTION == "any_part_covered_supersampled"


def test_as_dict_keys_are_stable_and_json_ready():
    d = map_quality(grid_with(P, OBSERVED), LABELS, TRUTH).as_dict()
    assert list(d) == [
        "cells",
        "observed_cells",
        "decided_cells",
        "truth_occupied_cells",
        "coverage",
        "coverage_free",
        "coverage_occupied",
        "undecided_observed",
        "accuracy_observed",
        "accuracy_all",
        "false_occupied_rate",
        "false_empty_rate",
        "cross_entropy_observed",
        "cross_entropy_all",
        "brier_observed",
        "brier_all",
        "truth_convention",
    ]
    assert d["accuracy_observed"] == 0.5 and d["coverage"] == 0.833333333
    assert json.loads(json.dumps(d)) == d


def test_nothing_decided_and_nothing_observed_give_none_not_nan():
    all_unknown = np.full(GEO.shape, UNKNOWN, dtype=np.uint8)
    q = map_quality(grid_with(P, [[True] * 3] * 2), all_unknown, TRUTH)
    assert q.decided_cells == 0 and q.undecided_observed == 1.0
    assert q.accuracy_observed is None and q.false_occupied_rate is None
    assert q.false_empty_rate is None
    assert q.accuracy_all == 0.0  # unknown counts as wrong over all cells
    q = map_quality(OccupancyGrid(GEO), all_unknown, TRUTH)  # never observed: prior 0.5
    assert q.coverage == 0.0 and q.coverage_free == 0.0 and q.coverage_occupied == 0.0
    assert q.undecided_observed is None and q.cross_entropy_observed is None
    assert q.brier_observed is None
    assert q.cross_entropy_all == pytest.approx(math.log(2))
    assert q.brier_all == 0.25


def test_no_truth_occupied_or_no_free_cells_give_none_for_their_coverage():
    labels = np.zeros(GEO.shape, dtype=np.uint8)
    g = grid_with(P, OBSERVED)
    assert map_quality(g, labels, np.zeros(GEO.shape, bool)).coverage_occupied is None
    assert map_quality(g, labels, np.ones(GEO.shape, bool)).coverage_free is None


class _ExactGrid(OccupancyGrid):
    """A grid whose P(occ) is given exactly (0 and 1 cannot come out of clamped log-odds)."""

    def __init__(self, p: np.ndarray) -> None:
        super().__init__(GEO)
        self._p = p.astype(np.float32)
        self.observed[...] = True

    def probabilities(self) -> np.ndarray:
        return self._p


def test_certain_probabilities_are_clipped_not_nan():
    # p: 1 on a free cell and 0 on an occupied one (maximally wrong), 1 / 0 where right
    p = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    q = map_quality(_ExactGrid(p), LABELS, TRUTH)
    # wrong cells: (0,0) t=1 p=0 and (0,1) t=0 p=1; the other four are right
    wrong, right = -math.log(P_CLIP), -math.log1p(-P_CLIP)
    assert q.cross_entropy_all == pytest.approx((2 * wrong + 4 * right) / 6, rel=1e-9)
    assert math.isfinite(q.cross_entropy_all) and q.brier_all == pytest.approx(2 / 6)
    # p from log-odds far beyond the clamps: float32 gives exactly 1.0 (and about 1e-38)
    g = OccupancyGrid(GEO)
    g.log_odds[...] = np.where(TRUTH, np.float32(-88.0), np.float32(30.0))
    g.observed[...] = True
    q = map_quality(g, LABELS, TRUTH)
    assert q.cross_entropy_observed == pytest.approx(-math.log(P_CLIP), rel=1e-6)
    assert q.brier_observed == pytest.approx(1.0)


def test_shape_and_dtype_are_checked():
    g = grid_with(P, OBSERVED)
    with pytest.raises(ValueError, match="shape"):
        map_quality(g, LABELS[:, :2], TRUTH)
    with pytest.raises(ValueError, match="bool"):
        map_quality(g, LABELS, TRUTH.astype(np.uint8))
    with pytest.raises(ValueError, match="UNKNOWN"):
        map_quality(g, LABELS + 3, TRUTH)


def test_wall_cells_reached_by_mask_and_by_indices():
    # reached: (ix, iy) = (0, 0) truth-occupied & decided occupied, (0, 1) truth-occupied &
    # decided empty, (2, 0) free: 2 walls reached, 1 of them decided occupied
    mask = np.array([[True, False, True], [True, False, False]])
    w = wall_cells_reached(LABELS, TRUTH, mask)
    assert (w.reached_cells, w.truth_occupied_reached, w.decided_occupied) == (3, 2, 1)
    assert w.fraction == 0.5
    # the same cells as indices, with a duplicate and one outside the grid
    idx = np.array([[0, 0], [0, 1], [2, 0], [0, 0], [5, 9]])
    assert wall_cells_reached(LABELS, TRUTH, idx) == w
    assert w.as_dict() == {
        "reached_cells": 3,
        "truth_occupied_reached": 2,
        "decided_occupied": 1,
        "fraction": 0.5,
    }
    nothing = wall_cells_reached(LABELS, TRUTH, np.zeros((0, 2), dtype=np.int64))
    assert nothing.truth_occupied_reached == 0 and nothing.fraction is None


def test_assembly_map_quality_on_the_cylinder_run(plugins):
    import dataclasses

    from framework.assembly import assemble
    from framework.config.pipeline import load_pipeline
    from framework.map_quality import assembly_map_quality
    from framework.recording import Recorder
    from framework.runner import Runner
    from framework.sim.ground_truth import ground_truth_raster
    from tests.conftest import PIPELINES

    path = PIPELINES / "cylinder.yaml"
    cfg = load_pipeline(path, plugins.registry)
    cfg = cfg.model_copy(update={"run": cfg.run.model_copy(update={"duration_s": 1.44})})
    asm = assemble(cfg, plugins.registry, path)
    Runner(asm, Recorder("t", path=None)).run()
    q = assembly_map_quality(asm)
    assert q is not None
    labels = asm.decision.decide(asm.fusion.global_map)
    assert q == map_quality(
        asm.fusion.global_map, labels, ground_truth_raster(asm.world, asm.geometry)
    )
    assert q.cells == 41 * 41 and q.observed_cells == int(asm.fusion.global_map.observed.sum())
    assert q.decided_cells == int((labels != UNKNOWN).sum())
    assert q.accuracy_observed + q.false_occupied_rate + q.false_empty_rate == pytest.approx(1.0)
    # the ring (length 2 pi m) touches at least 2 pi / (sqrt 2 * 0.1) > 44 cells; two turns of
    # beams reach most, not all, of them (cells touched only at a corner may lie between rays)
    assert q.truth_occupied_cells > 44 and 0.5 < q.coverage_occupied <= 1.0
    assert assembly_map_quality(dataclasses.replace(asm, world=None)) is None
