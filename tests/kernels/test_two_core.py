"""Two-core mode of ``apply_beams`` (issue 7 item 2): spatial tiles, bit-identical to one core.

Every cell is owned by one tile and each tile applies the beams in batch order, so the grid
must equal the one-core grid bit for bit, with clamps binding or not, for every rule and
rasterizer, and the count of cell updates must be the same (no update lost or doubled).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import framework.beam_update as bu
from framework.beam_update import RASTERIZERS, UPDATE_RULES, BeamBatch, apply_beams, plan_threads
from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels import _two_core
from tests.kernels.test_update_rules import random_batch

SETTINGS = settings(
    max_examples=80, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
GEOMETRIES = [
    GridGeometry(0.25, 17, 13, origin_x_m=-1.3, origin_y_m=0.7),
    GridGeometry(0.1, 60, 45),
]


def start_grid(geometry: GridGeometry, seed: int, clamp: float) -> OccupancyGrid:
    grid = OccupancyGrid(geometry, clamp_min=clamp, clamp_max=1 - clamp)
    lmin, lmax = grid.clamp_log_odds
    rng = np.random.default_rng(seed)
    grid.log_odds[...] = rng.uniform(0.8 * lmin, 0.8 * lmax, geometry.shape).astype(np.float32)
    grid.observed[...] = rng.uniform(size=geometry.shape) < 0.2
    return grid


def assert_bit_identical(one: OccupancyGrid, two: OccupancyGrid, n_one: int, n_two: int):
    assert n_two == n_one
    np.testing.assert_array_equal(two.log_odds, one.log_odds)
    np.testing.assert_array_equal(two.observed, one.observed)


def run_both(batch, grid, rasterizer, rule, free_p=0.3, repeats=1):
    one, two = grid.copy(), grid.copy()
    n_one = n_two = 0
    for _ in range(repeats):
        kw = dict(rasterizer=rasterizer, rule=rule, free_probability=free_p)
        n_one += apply_beams(one, batch, threads=1, **kw)
        n_two += apply_beams(two, batch, threads=2, **kw)
    return one, two, n_one, n_two


def positive_pdfs(batch: BeamBatch) -> BeamBatch:
    """The batch with every pdf spread over at least three bins and mixed with a uniform
    one: no cell probability comes near 0 or 1, so neither the probability clip nor the
    log-odds clamp binds."""
    masses = batch.masses.copy()
    n_bins = np.maximum(batch.n_bins, 3).astype(np.int32)
    for b, n in enumerate(n_bins):
        masses[b, :n] = 0.8 * masses[b, :n] + 0.2 / n
    return dataclasses.replace(batch, masses=masses, n_bins=n_bins)


@SETTINGS
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(RASTERIZERS),
    st.sampled_from(UPDATE_RULES),
    st.sampled_from([0.3, 0.55]),
    st.booleans(),
    st.sampled_from([0, 1]),
)
def test_random_batches_equal_one_core_unclamped(seed, rasterizer, rule, free_p, shared, geo):
    # clamps far outside what the updates reach: nothing binds
    geometry = GEOMETRIES[geo]
    batch = positive_pdfs(random_batch(seed, 40, geometry=geometry, shared_model=shared))
    grid = start_grid(geometry, seed, 1e-12)
    grid.log_odds[...] = np.random.default_rng(seed).uniform(-3, 3, geometry.shape)
    one, two, n1, n2 = run_both(batch, grid, rasterizer, rule, free_p)
    lmin, lmax = grid.clamp_log_odds
    # really unclamped: a cell holding a whole pdf gets p = 1, clipped; such draws are left out
    assume(one.log_odds.min() > lmin + 1 and one.log_odds.max() < lmax - 1)
    assert_bit_identical(one, two, n1, n2)


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
@pytest.mark.parametrize("rule", UPDATE_RULES)
def test_random_batches_equal_one_core_with_clamps_binding(rasterizer, rule):
    # narrow clamps and the same batch three times: many updates hit the limits, and the
    # result depends on each cell's order of updates, which the tiles keep
    for seed in range(12):
        geometry = GEOMETRIES[seed % 2]
        batch = random_batch(100 + seed, 60, geometry=geometry, shared_model=seed % 3 == 0)
        grid = start_grid(geometry, seed, 0.2)
        one, two, n1, n2 = run_both(batch, grid, rasterizer, rule, repeats=3)
        lmin, lmax = grid.clamp_log_odds
        assert (one.log_odds == np.float32(lmin)).any() or (one.log_odds == np.float32(lmax)).any()
        assert_bit_identical(one, two, n1, n2)


def scans(geometry: GridGeometry, n_scans: int, seed: int, range_m: float = 2.0) -> BeamBatch:
    """360-beam scans from poses inside the grid (beams at exact axis angles included)."""
    rng = np.random.default_rng(seed)
    w, h = geometry.extent_m
    model = np.array([0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01])
    parts = []
    for _ in range(n_scans):
        xy = rng.uniform([0.1 * w, 0.1 * h], [0.9 * w, 0.9 * h])
        angles = np.linspace(0.0, 2 * math.pi, 360, endpoint=False) + rng.choice([0.0, 0.3])
        r = range_m - rng.uniform(0.0, 0.3, 360)
        parts.append((np.tile(xy, (360, 1)), angles, r - 0.45))
    n = 360 * n_scans
    return BeamBatch(
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        np.maximum(0.0, np.concatenate([p[2] for p in parts])),
        np.tile(model, (n, 1)),
        np.full(n, 9, np.int32),
        geometry.resolution_m,
    )


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
@pytest.mark.parametrize("rule", UPDATE_RULES)
def test_every_cut_gives_the_one_core_grid(rasterizer, rule):
    # the tiles' ownership logic on its own: each column border of a small grid as the cut
    geometry = GridGeometry(0.1, 31, 23)
    batch = scans(geometry, 3, seed=4, range_m=1.5)
    grid = start_grid(geometry, 1, 0.15)
    one = grid.copy()
    n_one = apply_beams(one, batch, rasterizer=rasterizer, rule=rule, threads=1)
    args_grid = grid.copy()
    plan = plan_threads(geometry, batch, rule, 2)
    for split in range(1, geometry.width):
        barriers = np.zeros(len(batch), np.bool_)
        if rule == "thesis":
            _two_core.mark_barriers(plan.ranges, split, barriers)
        box = (0, geometry.height, split, geometry.width)  # tile 1's part for this cut
        cut = dataclasses.replace(plan, split=split, barriers=barriers, box=box)
        two = args_grid.copy()
        n_two = tiles(two, batch, rasterizer, rule, cut)
        assert_bit_identical(one, two, n_one, n_two)


def tiles(grid, batch, rasterizer, rule, plan) -> int:
    """``apply_beams(threads=2)`` with a given plan (the cut is normally chosen for balance)."""
    g = grid.geometry
    r_code, u_code = bu._codes(rasterizer, rule)
    lo, hi = grid.clamp_log_odds
    args = (grid.log_odds, grid.observed, batch.origins_m, batch.angles_rad,
            batch.window_start_m, batch.masses, batch.n_bins, float(g.origin_x_m),
            float(g.origin_y_m), float(g.resolution_m), batch.bin_width_m,
            math.log(0.3 / 0.7), float(grid.clamp_min), float(grid.clamp_max), float(lo),
            float(hi), r_code, u_code)  # fmt: skip
    return bu._apply_two_tiles(args, batch, g, plan)


def test_scans_exercise_crossing_beams_and_barriers():
    # the cases the tiles must get right are present in the batches above
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 4, seed=2)
    plan = plan_threads(geometry, batch, "thesis", 2)
    assert 0 < plan.crossing < len(batch)
    assert plan.barriers.sum() > 0
    steep = np.abs(np.sin(batch.angles_rad)) > np.abs(np.cos(batch.angles_rad))
    crossing = (plan.ranges[:, 0] < plan.split) & (plan.split <= plan.ranges[:, 1])
    assert (crossing & steep).any() and (crossing & ~steep).any()
    for rule in UPDATE_RULES:
        for rasterizer in RASTERIZERS:
            grid = start_grid(geometry, 3, 0.1)
            assert_bit_identical(*run_both(batch, grid, rasterizer, rule, repeats=2))


def test_auto_keeps_small_batches_on_one_core_and_splits_large_ones():
    geometry = GridGeometry(0.1, 250, 200)
    small = scans(geometry, 1, seed=5, range_m=5.0)
    assert plan_threads(geometry, small, "bayes", "auto").threads == 1
    large = scans(geometry, 40, seed=5, range_m=5.0)
    plan = plan_threads(geometry, large, "bayes", "auto")
    assert plan.threads == (2 if bu._usable_cpus() >= 2 else 1)
    left, right = plan.cost_tiles
    assert max(left, right) < 0.6 * plan.cost_one_core
    one, two, n1, n2 = run_both(large, OccupancyGrid(geometry), "center_point", "bayes")
    three = OccupancyGrid(geometry)
    n3 = apply_beams(three, large, threads="auto")
    assert_bit_identical(one, two, n1, n2)
    assert_bit_identical(one, three, n1, n3)


def test_threads_setting_is_checked():
    grid = OccupancyGrid(GEOMETRIES[0])
    with pytest.raises(ValueError, match="threads"):
        apply_beams(grid, random_batch(0, 3), threads=3)  # type: ignore[arg-type]


def test_one_column_grid_runs_on_one_core():
    geometry = GridGeometry(0.1, 1, 30)
    batch = BeamBatch([[0.05, 0.05]], [math.pi / 2], [1.0], [[0.5, 0.5]], [2], 0.1)
    one, two, n1, n2 = run_both(batch, OccupancyGrid(geometry), "center_point", "bayes")
    assert_bit_identical(one, two, n1, n2)
    assert n1 > 0
