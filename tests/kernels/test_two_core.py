"""Two-core mode of ``apply_beams`` (issue 7 item 2): the batch split in two, the second part
composed into per-cell clamp maps on the second core, then applied to the grid.

Every cell must get the updates and clamps it gets on one core, in the same order: the count
of cell updates and the ``observed`` marks must be equal, the log-odds equal up to float32
rounding (the sums are rounded in another order). A lost or doubled update, or clamps
applied out of order, moves a cell by far more than that rounding (checked below)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numba import njit

import framework.beam_update as bu
from framework.beam_update import RASTERIZERS, BeamBatch, apply_beams, plan_threads
from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels._traverse import compose_add
from tests.kernels.test_update_rules import random_batch

SETTINGS = settings(
    max_examples=80, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
GEOMETRIES = [
    GridGeometry(0.25, 17, 13, origin_x_m=-1.3, origin_y_m=0.7),
    GridGeometry(0.1, 60, 45),
]
ROUNDING = 1e-4
"""Float32 rounding allowed between one and two cores (log-odds of a few units summed over
a few hundred updates at most); the smallest increment in these batches is far larger."""


def start_grid(geometry: GridGeometry, seed: int, clamp: float) -> OccupancyGrid:
    grid = OccupancyGrid(geometry, clamp_min=clamp, clamp_max=1 - clamp)
    lmin, lmax = grid.clamp_log_odds
    rng = np.random.default_rng(seed)
    grid.log_odds[...] = rng.uniform(0.8 * lmin, 0.8 * lmax, geometry.shape).astype(np.float32)
    grid.observed[...] = rng.uniform(size=geometry.shape) < 0.2
    return grid


def assert_same_updates(one: OccupancyGrid, two: OccupancyGrid, n_one: int, n_two: int):
    assert n_two == n_one
    np.testing.assert_array_equal(two.observed, one.observed)
    np.testing.assert_allclose(two.log_odds, one.log_odds, rtol=0, atol=ROUNDING)


RANDOM_BATCHES = given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(RASTERIZERS),
    st.sampled_from([0.3, 0.55]),
    st.booleans(),
    st.sampled_from([0, 1]),
)
"""A random batch's seed, rasterizer, free probability, shared model and geometry index."""


def run_both(batch, grid, rasterizer, free_p=0.3, repeats=1, threads=2, merge="composed"):
    one, two = grid.copy(), grid.copy()
    n_one = n_two = 0
    for _ in range(repeats):
        kw = dict(rasterizer=rasterizer, rule="bayes", free_probability=free_p)
        n_one += apply_beams(one, batch, threads=1, **kw)
        n_two += apply_beams(two, batch, threads=threads, merge=merge, **kw)
    return one, two, n_one, n_two


def smallest_increment(batch: BeamBatch, free_p: float) -> float:
    """The smallest |log-odds increment| a window cell or a free cell can get from the
    batch: ``logit(0.5 m_c + 0.5 cum_c)`` over every prefix of every pdf (a cell holding
    several bins only gets larger masses) and the free-space increment."""
    smallest = abs(math.log(free_p / (1 - free_p)))
    for b, n in enumerate(batch.n_bins):
        m = batch.masses[b, :n]
        p = np.clip(0.5 * m + 0.5 * np.cumsum(m), 1e-12, 1 - 1e-12)
        smallest = min(smallest, float(np.abs(np.log(p / (1 - p))).min()))
    return smallest


@njit(cache=True)
def _compose_all(values, lmin, lmax):
    cm = np.array([0.0, -np.inf, np.inf])
    for v in values:
        compose_add(cm, 0, v, lmin, lmax)
    return cm


@SETTINGS
@given(
    st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=30),
    st.floats(-6.0, 6.0),
    st.floats(0.2, 4.0),
)
def test_a_composed_map_is_the_clamped_additions_in_order(values, start, half_width):
    # the algebra the mode rests on: min(max(x + D, A), B) equals the clamped sums for any x
    lmin, lmax = -half_width, half_width
    d, a, b = _compose_all(np.array(values), lmin, lmax)
    for x in (start, lmin, lmax, 0.0):
        x = min(max(x, lmin), lmax)
        expect = x
        for v in values:
            expect = min(max(expect + v, lmin), lmax)
        assert min(max(x + d, a), b) == pytest.approx(expect, abs=1e-9)


@SETTINGS
@RANDOM_BATCHES
def test_random_batches_equal_one_core_unclamped(seed, rasterizer, free_p, shared, geo):
    # clamps far outside what the updates reach (1e-12): no update lost against one core
    geometry = GEOMETRIES[geo]
    batch = random_batch(seed, 40, geometry=geometry, shared_model=shared)
    grid = start_grid(geometry, seed, 1e-12)
    grid.log_odds[...] = np.random.default_rng(seed).uniform(-3, 3, geometry.shape)
    one, two, n1, n2 = run_both(batch, grid, rasterizer, free_p)
    assert_same_updates(one, two, n1, n2)


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
def test_random_batches_equal_one_core_with_clamps_binding(rasterizer):
    # narrow clamps and the same batch three times: many updates hit the limits, and the
    # result depends on each cell's order of updates, which the composed maps keep
    for seed in range(12):
        geometry = GEOMETRIES[seed % 2]
        batch = random_batch(100 + seed, 60, geometry=geometry, shared_model=seed % 3 == 0)
        grid = start_grid(geometry, seed, 0.2)
        one, two, n1, n2 = run_both(batch, grid, rasterizer, repeats=3)
        lmin, lmax = grid.clamp_log_odds
        assert (one.log_odds == np.float32(lmin)).any() or (one.log_odds == np.float32(lmax)).any()
        assert_same_updates(one, two, n1, n2)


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


def test_a_lost_update_would_show_far_above_the_rounding():
    # the tolerance can tell: the batch without its last beam differs by far more
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 4, seed=2)
    assert smallest_increment(batch, 0.3) > 20 * ROUNDING
    one, two, n1, n2 = run_both(batch, start_grid(geometry, 3, 0.1), "center_point")
    assert_same_updates(one, two, n1, n2)
    fields = ("origins_m", "angles_rad", "window_start_m", "masses", "n_bins")
    short = dataclasses.replace(batch, **{f: getattr(batch, f)[:-1] for f in fields})
    lost = start_grid(geometry, 3, 0.1)
    apply_beams(lost, short, threads=2)
    assert np.abs(lost.log_odds - one.log_odds).max() > 20 * ROUNDING


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
def test_every_split_gives_the_one_core_grid(rasterizer):
    # the split and the box on their own: each beam index of a small batch as the split
    geometry = GridGeometry(0.1, 31, 23)
    batch = random_batch(7, 30, geometry=geometry)  # origins inside and outside the grid
    grid = start_grid(geometry, 1, 0.15)
    one = grid.copy()
    n_one = apply_beams(one, batch, rasterizer=rasterizer, threads=1)
    for split in range(1, len(batch)):
        plan = bu.ThreadPlan(2, split, (0.0, 0.0), bu._box(batch, geometry, split))
        two = grid.copy()
        n_two = bu._apply_two_cores(_args(two, batch, rasterizer), batch, geometry, plan)
        assert_same_updates(one, two, n_one, n_two)
        cm, _ = bu._composed_maps(geometry.shape)
        # the box held every composed cell: the merge reset all of them to the identity
        assert (cm[..., 0] == 0).all() and (cm[..., 1] == -np.inf).all()
        assert (cm[..., 2] == np.inf).all()


def _args(grid: OccupancyGrid, batch: BeamBatch, rasterizer: str = "center_point") -> tuple:
    """``apply_beams``'s kernel arguments for ``bayes`` with ``rasterizer``, free p 0.3."""
    g = grid.geometry
    lo, hi = grid.clamp_log_odds
    r_code, u_code = bu._codes(rasterizer, "bayes")
    return (grid.log_odds, grid.observed, batch.origins_m, batch.angles_rad,
            batch.window_start_m, batch.masses, batch.n_bins, float(g.origin_x_m),
            float(g.origin_y_m), float(g.resolution_m), batch.bin_width_m,
            math.log(0.3 / 0.7), float(grid.clamp_min), float(grid.clamp_max), float(lo),
            float(hi), r_code, u_code)  # fmt: skip


def test_auto_keeps_small_batches_on_one_core_and_splits_large_ones():
    geometry = GridGeometry(0.1, 250, 200)
    small = scans(geometry, 1, seed=5, range_m=5.0)
    assert plan_threads(geometry, small, "bayes", "auto").threads == 1
    large = scans(geometry, 40, seed=5, range_m=5.0)
    plan = plan_threads(geometry, large, "bayes", "auto")
    assert plan.threads == (2 if bu._usable_cpus() >= 2 else 1)
    first, second = plan.cost
    assert abs(first - bu.COMPOSE_COST * second) < 0.05 * (first + second)
    assert plan_threads(geometry, large, "thesis", "auto").threads == 1
    one, two, n1, n2 = run_both(large, OccupancyGrid(geometry), "center_point")
    assert_same_updates(one, two, n1, n2)
    one, three, n1, n3 = run_both(large, OccupancyGrid(geometry), "center_point", threads="auto")
    assert_same_updates(one, three, n1, n3)


def test_thesis_on_two_cores_is_refused_and_threads_checked():
    grid = OccupancyGrid(GEOMETRIES[0])
    with pytest.raises(ValueError, match="threads=2 needs rule 'bayes'"):
        apply_beams(grid, random_batch(0, 3), rule="thesis", threads=2)
    with pytest.raises(ValueError, match="threads"):
        apply_beams(grid, random_batch(0, 3), threads=3)  # type: ignore[arg-type]


def test_one_beam_and_one_column_grid():
    geometry = GridGeometry(0.1, 1, 30)
    batch = BeamBatch([[0.05, 0.05]], [math.pi / 2], [1.0], [[0.5, 0.5]], [2], 0.1)
    one, two, n1, n2 = run_both(batch, OccupancyGrid(geometry), "center_point")
    assert_same_updates(one, two, n1, n2)
    assert n1 > 0


def test_a_fusion_config_refuses_two_cores_with_the_thesis_rule():
    from pydantic import ValidationError

    from framework.fusion.base import FusionConfig

    assert FusionConfig(rule="bayes", threads=2).threads == 2
    assert FusionConfig(rule="thesis", threads="auto").threads == "auto"
    with pytest.raises(ValidationError, match="threads: 2 needs rule: bayes"):
        FusionConfig(rule="thesis", threads=2)


def interrupt(monkeypatch, grid: OccupancyGrid, batch: BeamBatch, merge: str = "composed"):
    """Run ``batch`` on two cores with this thread's part failing at its start (as a
    KeyboardInterrupt would; composed: the second core's part done meanwhile; increments:
    the second core, waiting for this thread's first claim, claims nothing); the failure
    is undone afterwards."""
    import threading

    scratch = bu._scratch

    def failing(*a):
        if threading.current_thread() is threading.main_thread():
            raise KeyboardInterrupt
        return scratch(*a)

    monkeypatch.setattr(bu, "_scratch", failing)
    with pytest.raises(KeyboardInterrupt):
        apply_beams(grid, batch, threads=2, merge=merge)
    monkeypatch.setattr(bu, "_scratch", scratch)


def test_an_interrupted_two_core_batch_leaves_no_half_composed_maps(monkeypatch):
    # the next batch must not merge the maps the second core composed for the failed one
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 2, seed=9)
    interrupt(monkeypatch, OccupancyGrid(geometry), batch)
    one, two, n1, n2 = run_both(batch, OccupancyGrid(geometry), "center_point")
    assert_same_updates(one, two, n1, n2)


def test_warm_up_prepares_the_second_cores_kernels():
    # a run with threads 2 or auto pays the composed kernels' compile or cache load at
    # start-up (runner.startup_s), not in its first large batch; in a fresh interpreter, so
    # that no other test has loaded them before
    import subprocess
    import sys

    code = (
        "import framework.beam_update as bu\n"
        "from framework.kernels import _beam_update as k, _two_core as tc\n"
        "composed = lambda: any(s[0].ndim == 3 for s in k.apply_beams_kernel.signatures)\n"
        "bu.warm_up('center_point', 'bayes')\n"
        "assert not composed() and not tc.merge_composed.signatures\n"
        "bu.warm_up('center_point', 'bayes', threads='auto')\n"
        "assert composed() and tc.merge_composed.signatures\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("merge", ["composed", "increments"])
def test_a_finite_but_huge_window_start_runs_on_two_cores(merge):
    # a window start of 1e308 m is finite (BeamBatch accepts it) and such a beam updates
    # every free cell it crosses; the merge box of its reach must not overflow
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 3, seed=2)
    starts = batch.window_start_m.copy()
    starts[-1] = 1e308
    batch = dataclasses.replace(batch, window_start_m=starts)
    one, two, n1, n2 = run_both(batch, OccupancyGrid(geometry), "center_point", merge=merge)
    assert n1 == n2
    np.testing.assert_array_equal(one.observed, two.observed)


@pytest.mark.parametrize("merge", ["composed", "increments"])
def test_coordinates_near_float_precision_leave_no_private_cell_behind(merge):
    # 600 beams from x = 3.9e15 m (an ulp there is half a metre, five cells): the merge box
    # must cover every cell the second core wrote, or its update is lost (increments: the
    # observed marks and count differ from one core's) or a stale private map or sum
    # reaches a later batch
    from tests.kernels.test_two_core_increments import FixedSplit

    geometry = GridGeometry(0.1, 60, 45)
    x, k = 3929838092493515.0, 600
    far = BeamBatch(np.tile([[x, 2.2]], (k, 1)), np.full(k, math.pi),
                    np.full(k, x - 0.9026275350053211), np.ones((k, 1)), np.ones(k, np.int32),
                    0.1)  # fmt: skip
    assert bu._box(far, geometry, 0) == (0, geometry.height, 0, geometry.width)
    two = OccupancyGrid(geometry)
    if merge == "increments":
        one = OccupancyGrid(geometry)
        n1 = apply_beams(one, far, threads=1)
        n2 = bu._apply_two_cores_balanced(_args(two, far), far, geometry, FixedSplit(k, 1))
        assert n1 == n2 and one.observed.any()
        np.testing.assert_array_equal(one.observed, two.observed)
    else:
        bu._apply_two_cores(_args(two, far), far, geometry, bu.ThreadPlan(2, 1, (0, 0), None))
    later = scans(geometry, 2, seed=5)  # on a grid whose clamps never bind
    fresh = OccupancyGrid(geometry, clamp_min=1e-12, clamp_max=1 - 1e-12)
    one, again, n1, n2 = run_both(later, fresh, "center_point", merge=merge)
    assert_same_updates(one, again, n1, n2)
