"""Update rules (3.19 in log-odds; Appendix C computePostDistr) on whole beam batches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from framework.beam_update import RASTERIZERS, UPDATE_RULES, BeamBatch, apply_beams
from framework.grid import GridGeometry, OccupancyGrid
from tests.kernels import reference as ref

SETTINGS = settings(
    max_examples=60, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
GEOMETRY = GridGeometry(0.25, 17, 13, origin_x_m=-1.3, origin_y_m=0.7)
# free cells are updated in float32 (the grid's precision), the reference in float64: they
# may differ by an ulp per update; window cells agree to ~1e-15
ATOL = 1e-4


def pdf(rng: np.random.Generator, n: int) -> np.ndarray:
    kind = rng.integers(3)
    if kind == 0:  # a bin of exactly 1, the rest exactly 0
        m = np.zeros(n)
        m[rng.integers(n)] = 1.0
        return m
    m = rng.uniform(0.0, 1.0, n) * (rng.uniform(size=n) > 0.3 * (kind == 1))
    return m / m.sum() if m.sum() > 0 else np.full(n, 1.0 / n)


def random_batch(
    seed: int, n_beams: int, geometry: GridGeometry = GEOMETRY, shared_model: bool = False
) -> BeamBatch:
    """Beams from inside and outside the grid (crossing each other, so order matters)."""
    rng = np.random.default_rng(seed)
    w, h = geometry.extent_m
    max_bins = 9
    n_bins = rng.integers(1, max_bins + 1, n_beams).astype(np.int32)
    q = geometry.resolution_m * rng.choice([1.0, 0.5, 1.3])
    masses = np.zeros((n_beams, max_bins))
    shared = pdf(rng, max_bins)
    for b in range(n_beams):
        if shared_model:
            n_bins[b] = max_bins
            masses[b] = shared
        else:
            masses[b, : n_bins[b]] = pdf(rng, int(n_bins[b]))
    origins = np.column_stack(
        [
            geometry.origin_x_m + rng.uniform(-0.2 * w, 1.2 * w, n_beams),
            geometry.origin_y_m + rng.uniform(-0.2 * h, 1.2 * h, n_beams),
        ]
    )
    angles = rng.uniform(-math.pi, math.pi, n_beams)
    angles[: n_beams // 4] = rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2], n_beams // 4)
    starts = rng.uniform(0.0, 0.8 * max(w, h), n_beams)
    return BeamBatch(origins, angles, starts, masses, n_bins, float(q))


def both(
    batch: BeamBatch,
    rasterizer: str,
    rule: str,
    free_probability: float,
    grid: OccupancyGrid | None = None,
    repeats: int = 1,
):
    """(kernel grid, kernel count, reference grid, reference count) from the same start."""
    grid = grid if grid is not None else OccupancyGrid(GEOMETRY)
    mine, theirs = grid.copy(), grid.copy()
    n_mine = n_ref = 0
    for _ in range(repeats):
        n_mine += apply_beams(
            mine, batch, rasterizer=rasterizer, rule=rule, free_probability=free_probability
        )
        n_ref += ref.apply_beams(theirs, batch, rasterizer, rule, free_probability)
    return mine, n_mine, theirs, n_ref


def assert_same(mine, n_mine, theirs, n_ref):
    np.testing.assert_allclose(mine.log_odds, theirs.log_odds, rtol=0, atol=ATOL)
    np.testing.assert_array_equal(mine.observed, theirs.observed)
    assert n_mine == n_ref


@SETTINGS
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(RASTERIZERS),
    st.sampled_from(UPDATE_RULES),
    st.sampled_from([0.0, 0.3, 1.0, 0.55]),
    st.booleans(),
)
def test_batches_match_the_reference(seed, rasterizer, rule, free_probability, shared):
    batch = random_batch(seed, 12, shared_model=shared)
    assert_same(*both(batch, rasterizer, rule, free_probability))


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
def test_bayes_sequence_of_updates_matches_the_reference(rasterizer):
    # the same scan five times over a non-uniform starting map: increments accumulate
    grid = OccupancyGrid(GEOMETRY, prior=0.5, clamp_min=0.01, clamp_max=0.99)
    grid.log_odds[...] = np.random.default_rng(7).uniform(-2, 2, GEOMETRY.shape)
    batch = random_batch(11, 25, shared_model=True)
    assert_same(*both(batch, rasterizer, "bayes", 0.3, grid=grid, repeats=5))


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
def test_thesis_rule_matches_the_reference(rasterizer):
    grid = OccupancyGrid(GEOMETRY)
    grid.log_odds[...] = np.random.default_rng(3).uniform(-4, 4, GEOMETRY.shape)
    batch = random_batch(5, 30)
    assert_same(*both(batch, rasterizer, "thesis", 0.0, grid=grid, repeats=3))


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
def test_thesis_rule_with_priors_far_below_40_log_odds_matches_the_reference(rasterizer):
    # Appendix C's free cells at P = 0 are written to the clamp; with a small clamp their
    # log-odds lie far below -40 (to -46 here), and a later window over them must weigh
    # those priors against each other exactly (the posterior is normalised)
    grid = OccupancyGrid(GEOMETRY, clamp_min=1e-20, clamp_max=0.999)
    lmin = float(grid.clamp_log_odds[0])
    assert lmin < -45
    rng = np.random.default_rng(13)
    grid.log_odds[...] = rng.uniform(lmin, 0.5 * lmin, GEOMETRY.shape).astype(np.float32)
    batch = random_batch(17, 30)
    mine, n_mine, theirs, n_ref = both(batch, rasterizer, "thesis", 0.0, grid=grid, repeats=2)
    assert (theirs.log_odds[theirs.observed] < -40).any()
    assert_same(mine, n_mine, theirs, n_ref)


def test_thesis_rule_honours_a_clamp_whose_odds_are_subnormal():
    # bins without mass give odds 0, clipped to those of clamp_min = 1e-310 (subnormal): the
    # cells get logit(1e-310) = -713.8, not the log of the smallest normal odds
    g = GridGeometry(0.1, 40, 10)
    beam = BeamBatch([[0.05, 0.55]], [0.0], [1.0], [[0.0, 0.0, 1.0]], [3], 0.1)
    mine, n_mine, theirs, n_ref = both(
        beam, "center_point", "thesis", 0.3, grid=OccupancyGrid(g, clamp_min=1e-310)
    )
    assert_same(mine, n_mine, theirs, n_ref)
    # bin centres at 1.05, 1.15, 1.25 m from x = 0.05: cells 11, 12, 13
    assert mine.log_odds[5, 11] == pytest.approx(math.log(1e-310), abs=1e-3)


def test_models_alternating_within_a_scan_match_the_reference():
    # the bayes/center_point path memoises increments per pdf; alternate two pdfs so the
    # memo must be rebuilt, and share cells between beams
    g = GridGeometry(0.1, 40, 40)
    n = 60
    a = np.array([0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01])
    b = np.array([0.5, 0.3, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    masses = np.array([a if i % 3 else b for i in range(n)])
    n_bins = np.array([9 if i % 3 else 3 for i in range(n)], np.int32)
    angles = np.linspace(0, 2 * math.pi, n, endpoint=False)
    batch = BeamBatch(np.tile([2.03, 1.98], (n, 1)), angles, np.full(n, 1.2), masses, n_bins, 0.1)
    assert_same(*both(batch, "center_point", "bayes", 0.3, grid=OccupancyGrid(g), repeats=2))


def test_consecutive_calls_with_other_clamp_ranges_match_the_reference():
    # nothing computed for one grid's clamp range may leak into the next call
    batch = random_batch(8, 20, shared_model=True)
    for clamp in (0.2, 0.001, 0.2):
        grid = OccupancyGrid(GEOMETRY, clamp_min=clamp, clamp_max=1 - clamp)
        assert_same(*both(batch, "center_point", "bayes", 0.3, grid=grid))


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
@pytest.mark.parametrize("rule", UPDATE_RULES)
def test_a_batch_equals_its_beams_one_at_a_time(rasterizer, rule):
    batch = random_batch(21, 40)
    together = OccupancyGrid(GEOMETRY)
    n_together = apply_beams(together, batch, rasterizer=rasterizer, rule=rule)
    alone = OccupancyGrid(GEOMETRY)
    n_alone = 0
    for i in range(len(batch)):
        one = BeamBatch(
            batch.origins_m[i : i + 1],
            batch.angles_rad[i : i + 1],
            batch.window_start_m[i : i + 1],
            batch.masses[i : i + 1],
            batch.n_bins[i : i + 1],
            batch.bin_width_m,
        )
        n_alone += apply_beams(alone, one, rasterizer=rasterizer, rule=rule)
    np.testing.assert_array_equal(together.log_odds, alone.log_odds)
    np.testing.assert_array_equal(together.observed, alone.observed)
    assert n_together == n_alone


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
@pytest.mark.parametrize("rule", UPDATE_RULES)
@pytest.mark.parametrize("free_probability", [0.0, 1.0])
def test_extreme_inputs_stay_finite_and_clamped(rasterizer, rule, free_probability):
    grid = OccupancyGrid(GEOMETRY, clamp_min=0.001, clamp_max=0.999)
    lmin, lmax = grid.clamp_log_odds
    for seed in range(6):
        batch = random_batch(seed, 30)
        # pdfs of 0/1 bins only: log(0) and log(inf) wherever clipping were missing
        one_hot = np.zeros_like(batch.masses)
        for b in range(len(batch)):
            one_hot[b, seed % int(batch.n_bins[b])] = 1.0
        batch = BeamBatch(
            batch.origins_m,
            batch.angles_rad,
            batch.window_start_m,
            one_hot,
            batch.n_bins,
            batch.bin_width_m,
        )
        apply_beams(
            grid, batch, rasterizer=rasterizer, rule=rule, free_probability=free_probability
        )
        assert np.isfinite(grid.log_odds).all()
        assert grid.log_odds.min() >= lmin and grid.log_odds.max() <= lmax
    assert grid.observed.any()


def test_free_cells_added_under_bayes_and_set_under_thesis():
    g = GridGeometry(0.1, 20, 3)
    batch = BeamBatch([[0.0, 0.15]], [0.0], [0.5], [[0.0, 1.0]], [2], 0.1)
    grid = OccupancyGrid(g)
    grid.log_odds[1, :5] = 1.5
    added = grid.copy()
    n = apply_beams(added, batch, rule="bayes", free_probability=0.3)
    assert n == 5 + 2
    np.testing.assert_allclose(added.log_odds[1, :5], 1.5 + math.log(0.3 / 0.7), atol=1e-6)
    written = grid.copy()
    apply_beams(written, batch, rule="thesis", free_probability=0.3)
    np.testing.assert_allclose(written.log_odds[1, :5], math.log(0.3 / 0.7), atol=1e-6)
    # the observed mask is exactly the updated cells: five free, two in the window
    expected = np.zeros(g.shape, bool)
    expected[1, :7] = True
    np.testing.assert_array_equal(added.observed, expected)
    np.testing.assert_array_equal(written.observed, expected)


def test_window_occupancy_transform_on_a_fresh_map():
    # bayes on a prior-0.5 map: L_c = logit(0.5 m_c + 0.5 cum_c) (Appendix A)
    g = GridGeometry(0.1, 20, 3)
    model = [0.12, 0.2, 0.35, 0.25, 0.08]
    grid = OccupancyGrid(g)
    apply_beams(grid, BeamBatch([[0.05, 0.15]], [0.0], [0.45], [model], [5], 0.1))
    cum = np.cumsum(model)
    p = 0.5 * np.array(model) + 0.5 * cum
    np.testing.assert_allclose(grid.log_odds[1, 5:10], np.log(p / (1 - p)), atol=1e-6)


def test_thesis_rule_guard_for_vanishing_evidence():
    # priors at the clamp floor times a pdf: the normaliser falls under 1e-4 and is held
    g = GridGeometry(0.1, 20, 3)
    grid = OccupancyGrid(g, clamp_min=1e-6, clamp_max=1 - 1e-6)
    grid.log_odds[...] = grid.clamp_log_odds[0]
    batch = BeamBatch([[0.05, 0.15]], [0.0], [0.45], [[0.5, 0.5]], [2], 0.1)
    mine, n_mine, theirs, n_ref = both(batch, "center_point", "thesis", 0.3, grid=grid)
    assert_same(mine, n_mine, theirs, n_ref)
    post = 1e-6 * 0.5 / 1e-4
    assert abs(float(mine.log_odds[1, 5]) - math.log(post / (1 - post))) < 1e-3


def test_empty_batch_and_type_checks():
    grid = OccupancyGrid(GEOMETRY)
    empty = BeamBatch(
        np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int32), 0.1
    )
    assert apply_beams(grid, empty) == 0
    with pytest.raises(TypeError):
        apply_beams(grid, "beams")  # type: ignore[arg-type]
    grid.log_odds = grid.log_odds.astype(np.float64)
    with pytest.raises(ValueError, match="float32"):
        apply_beams(grid, random_batch(0, 2))


def test_the_thesis_rules_vectorised_sigmoid_and_log_are_accurate():
    # the thesis rule's own exp and log (plain arithmetic, so that its loops vectorise)
    from framework.kernels._beam_update import _logs, _scaled_sigmoids

    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-40.0, 40.0, 4000), [-40.0, 0.0, 40.0, -1e-9]])
    m = rng.uniform(0.0, 1.0, x.shape[0])
    got = x.copy()
    _scaled_sigmoids(got, m, x.shape[0])
    exact = m / (1.0 + np.exp(-x))
    np.testing.assert_allclose(got, exact, rtol=2e-7, atol=0)  # relative: it is normalised
    y = np.exp(rng.uniform(-690.0, 690.0, 4000))
    y[:4] = [1.0, 2.0, np.sqrt(2.0), 1e-300]
    got = y.copy()
    _logs(got, np.empty_like(y), y.shape[0])
    np.testing.assert_allclose(got, np.log(y), rtol=0, atol=1e-12)
