"""Traversal and rasterizers (thesis 3.4.5, fig. 3.28-3.33) against the slow references."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from framework.beam_update import (
    RASTERIZERS,
    UPDATE_RULES,
    BeamBatch,
    apply_beams,
    free_cells,
    rasterize_beam,
)
from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels._traverse import segment_cells
from tests.kernels import reference as ref

SETTINGS = settings(
    max_examples=120, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
GEOMETRIES = [
    GridGeometry(0.1, 30, 20),
    GridGeometry(0.25, 17, 23, origin_x_m=-1.3, origin_y_m=0.7),
]
SPECIAL_ANGLES = [
    0.0,
    math.pi / 2,
    math.pi,
    -math.pi / 2,
    math.pi / 4,
    -3 * math.pi / 4,
    math.atan2(1, 2),
    -math.pi,
]
THESIS_MODEL = [0.12, 0.2, 0.35, 0.25, 0.08]


def cells_of(chords: list[ref.Chord]) -> list[tuple[int, int]]:
    return [(c.ix, c.iy) for c in chords]


def as_list(cells: np.ndarray) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in cells]


angles = st.one_of(st.sampled_from(SPECIAL_ANGLES), st.floats(-math.pi, math.pi, allow_nan=False))
offsets = st.one_of(
    st.sampled_from([0.0, 0.5, 0.25, 1e-12, 1 - 1e-12, 2e-10, 1 - 2e-10]),
    st.floats(0.0, 1.0, allow_nan=False, exclude_max=True),
)


@st.composite
def beams(draw, inside: bool = True):
    """A geometry and one beam: origin a cell plus an offset inside it (outside the grid too
    when ``inside`` is False), heading, window start, bin width and a pdf."""
    g = draw(st.sampled_from(GEOMETRIES))
    if inside:
        ix, iy = draw(st.integers(0, g.width - 1)), draw(st.integers(0, g.height - 1))
    else:
        ix, iy = draw(st.integers(-8, g.width + 8)), draw(st.integers(-8, g.height + 8))
    ox, oy = draw(offsets), draw(offsets)
    origin = (g.origin_x_m + (ix + ox) * g.resolution_m, g.origin_y_m + (iy + oy) * g.resolution_m)
    angle = draw(angles)
    start = draw(st.one_of(st.just(0.0), st.floats(0.0, 30 * g.resolution_m)))
    q = g.resolution_m * draw(st.sampled_from([1.0, 0.5, 0.37, 1.7, 2.0]))
    masses = draw(models())
    return g, origin, angle, start, q, masses


@st.composite
def models(draw):
    """Surface pdfs of 1-9 bins: one-hot (a bin of exactly 1), or random with exact zeros."""
    n = draw(st.integers(1, 9))
    if draw(st.booleans()):
        m = [0.0] * n
        m[draw(st.integers(0, n - 1))] = 1.0
        return m
    raw = draw(st.lists(st.one_of(st.just(0.0), st.floats(0.01, 1.0)), min_size=n, max_size=n))
    total = sum(raw)
    return [r / total for r in raw] if total > 0 else [1.0 / n] * n


# --- traversal -------------------------------------------------------------------------


@SETTINGS
@given(beams(inside=False), st.floats(0.0, 60.0))
def test_traversal_visits_every_crossed_cell_in_order(beam, length):
    g, origin, angle, _, _, _ = beam
    f = ref.frame(g, origin, angle, 0.0, g.resolution_m)
    cells, chords = segment_cells(f.cx, f.cy, f.dx, f.dy, 0.0, length, g.width, g.height)
    expected = ref.crossed(f, 0.0, length, g.width, g.height)
    assert as_list(cells) == cells_of(expected)
    want = np.array([[float(c.t_enter), float(c.t_exit)] for c in expected]).reshape(-1, 2)
    np.testing.assert_allclose(chords, want, atol=1e-9)


@SETTINGS
@given(beams(inside=False))
def test_free_cells_match_reference(beam):
    g, origin, angle, start, _, _ = beam
    f = ref.frame(g, origin, angle, start, g.resolution_m)
    got = as_list(free_cells(g, origin, angle, start))
    assert got == cells_of(ref.free_chords(f, g.width, g.height))


@SETTINGS
@given(beams(inside=False))
def test_center_point_free_cells_end_at_the_first_bin_centre(beam):
    g, origin, angle, start, q, _ = beam
    f = ref.frame(g, origin, angle, start, q)
    got = as_list(free_cells(g, origin, angle, start, "center_point", q))
    assert got == cells_of(ref.free_chords(f, g.width, g.height, "center_point"))
    # a superset of the exhaustive free cells: at most the cells up to bin 0's centre
    plain = as_list(free_cells(g, origin, angle, start))
    assert got[: len(plain)] == plain


def test_free_cells_long_diagonal_uses_whole_grid():
    # long free segments run through the column walker; check one against the reference
    g = GridGeometry(0.1, 250, 200)
    for angle in (0.3, 1.2, 2.0, -2.9, math.pi / 4, 1e-7, math.pi / 2 + 1e-9):
        origin = (12.34, 9.87)
        f = ref.frame(g, origin, angle, 8.0, 0.1)
        assert as_list(free_cells(g, origin, angle, 8.0)) == cells_of(
            ref.free_chords(f, g.width, g.height)
        ), angle


@pytest.mark.parametrize("angle", [0.5, 2.6, -0.4, -2.2, 1.1, 2.0, -1.3, math.pi / 4])
@pytest.mark.parametrize("nudge", [-1e-12, 0.0, 1e-12, -5e-11, 3e-10, -3e-10])
def test_free_cells_with_origins_hugging_a_border(angle, nudge):
    # a chord of at most CHORD_EPS right at the origin (or at a crossing near a vertex) is a
    # touch, not a crossing: the walkers must skip it exactly like the reference
    g = GridGeometry(0.1, 60, 60)
    for origin in (
        (2.05, 3.0 + nudge * 0.1),
        (3.0 + nudge * 0.1, 2.05),
        (3.0 + nudge * 0.1, 3.0 - nudge * 0.1),
    ):
        f = ref.frame(g, origin, angle, 2.5, 0.1)
        assert as_list(free_cells(g, origin, angle, 2.5)) == cells_of(
            ref.free_chords(f, g.width, g.height)
        ), origin


@pytest.mark.parametrize(
    "angle",
    [0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, 1e-9, math.pi - 1e-7, -math.pi / 2 + 1e-8],
)
def test_free_cells_of_rays_along_grid_lines(angle):
    # rays (nearly) parallel to an axis running exactly on a grid line: the row must not
    # change, however little the minor coordinate moves per column
    g = GridGeometry(0.1, 60, 60)
    for origin in ((3.0, 3.0), (3.05, 3.0), (3.0, 3.05), (0.0, 0.0), (6.0, 6.0)):
        f = ref.frame(g, origin, angle, 4.9, 0.1)
        assert as_list(free_cells(g, origin, angle, 4.9)) == cells_of(
            ref.free_chords(f, g.width, g.height)
        ), origin


@pytest.mark.parametrize(
    ("origin", "angle", "expected"),
    [
        ((0.05, 0.05), 0.0, [(0, 0), (1, 0), (2, 0), (3, 0)]),  # along a row
        ((0.0, 0.0), 0.0, [(0, 0), (1, 0), (2, 0), (3, 0)]),  # on the lower border
        ((0.4, 0.05), math.pi, [(3, 0), (2, 0), (1, 0), (0, 0)]),  # start on a border, left
        ((0.05, 0.4), -math.pi / 2, [(0, 3), (0, 2), (0, 1), (0, 0)]),  # start on a border, down
        ((0.0, 0.0), math.pi / 4, [(0, 0), (1, 1), (2, 2)]),  # through the vertices
    ],
)
def test_free_cells_fixed_cases(origin, angle, expected):
    g = GridGeometry(0.1, 10, 10)
    assert as_list(free_cells(g, origin, angle, 0.4 if angle != math.pi / 4 else 0.43)) == (
        expected
    )


def test_free_cells_from_outside_the_grid():
    g = GridGeometry(0.1, 10, 10)
    # enters through the left side at x = 0, y = 0.25: cells 0..4 of row 2, then stops
    assert as_list(free_cells(g, (-0.3, 0.25), 0.0, 0.8)) == [(i, 2) for i in range(5)]
    assert as_list(free_cells(g, (-0.3, 0.25), math.pi, 0.8)) == []  # pointing away
    assert as_list(free_cells(g, (-0.3, 1.5), 0.0, 5.0)) == []  # passes above


# --- exhaustive ------------------------------------------------------------------------


@SETTINGS
@given(beams(inside=False))
def test_exhaustive_matches_reference(beam):
    g, origin, angle, start, q, masses = beam
    cells, mass = rasterize_beam(g, origin, angle, start, masses, q, "exhaustive")
    expected = ref.exhaustive(ref.frame(g, origin, angle, start, q), masses, g.width, g.height)
    assert as_list(cells) == [(ix, iy) for ix, iy, _ in expected]
    np.testing.assert_allclose(mass, [m for _, _, m in expected], atol=1e-12)


@SETTINGS
@given(beams(inside=True))
def test_exhaustive_conserves_mass_inside_the_grid(beam):
    g, origin, angle, start, q, masses = beam
    f = ref.frame(g, origin, angle, start, q)
    end = f.uw + len(masses) * f.qc
    x_end, y_end = f.cx + end * f.dx, f.cy + end * f.dy
    if not (0 <= x_end < g.width and 0 <= y_end < g.height):
        return  # the window leaves the grid: mass is lost, by design
    _, mass = rasterize_beam(g, origin, angle, start, masses, q, "exhaustive")
    # 1e-11: a beam passing within 1e-13 m of a cell corner (hypothesis 6.177 found one at
    # 45 deg) loses a sliver of 1.4e-12 to the corner's rounding
    assert abs(mass.sum() - sum(masses)) < 1e-11
    assert (mass >= -1e-15).all()


@pytest.mark.parametrize("angle", [0.3, 1.0, 2.5, -0.7, math.pi / 4])
@pytest.mark.parametrize("q_cells", [1.0, 0.6, 1.7])
def test_exhaustive_matches_numerical_integration(angle, q_cells):
    g = GridGeometry(0.1, 40, 40)
    origin, start, q = (1.234, 1.987), 0.55, 0.1 * q_cells
    model = [0.01, 0.04, 0.1, 0.2, 0.3, 0.2, 0.1, 0.04, 0.01]
    cells, mass = rasterize_beam(g, origin, angle, start, model, q, "exhaustive")
    numeric = ref.exhaustive_numeric(
        ref.frame(g, origin, angle, start, q), model, g.width, g.height, samples=20000
    )
    assert set(numeric) <= set(as_list(cells))
    for cell, m in zip(as_list(cells), mass, strict=True):
        assert abs(m - numeric.get(cell, 0.0)) < 1e-3, cell


@settings(max_examples=40)
@given(beams(inside=True))
def test_exhaustive_matches_numerical_integration_on_random_beams(beam):
    """Property form: random geometry, origin offset, angle, window start, bin width and
    model (incl. one-hot bins); 20000-point midpoint integration as the reference."""
    g, origin, angle, start, q, masses = beam
    cells, mass = rasterize_beam(g, origin, angle, start, masses, q, "exhaustive")
    numeric = ref.exhaustive_numeric(
        ref.frame(g, origin, angle, start, q), masses, g.width, g.height, samples=20000
    )
    got = dict(zip(as_list(cells), mass, strict=True))
    # midpoint rule: a sample of width len/20000 is misassigned at each cell border it
    # straddles, so the error per cell is below 2 samples' mass at the densest bin
    n = len(masses)
    tol = 2 * max(masses) / q * (n * q / 20000) + 1e-9
    for cell in set(got) | set(numeric):  # a ray along a grid line may touch a neighbour
        assert abs(got.get(cell, 0.0) - numeric.get(cell, 0.0)) <= tol, cell


# --- centre point ----------------------------------------------------------------------


@SETTINGS
@given(beams(inside=False))
def test_center_point_matches_reference(beam):
    g, origin, angle, start, q, masses = beam
    cells, mass = rasterize_beam(g, origin, angle, start, masses, q, "center_point")
    expected = ref.center_point(ref.frame(g, origin, angle, start, q), masses, g.width, g.height)
    assert as_list(cells) == [(ix, iy) for ix, iy, _ in expected]
    np.testing.assert_allclose(mass, [m for _, _, m in expected], rtol=1e-15, atol=1e-15)


def test_thesis_model_axis_aligned_one_bin_per_cell():
    # fig. 3.28: q equal to the grid step, beam along a row: bin k lands in its own cell,
    # and with the window on a cell border the exhaustive method agrees exactly
    g = GridGeometry(0.1, 20, 5)
    cells, mass = rasterize_beam(g, (0.05, 0.25), 0.0, 0.45, THESIS_MODEL, 0.1, "center_point")
    assert as_list(cells) == [(k, 2) for k in range(5, 10)]
    np.testing.assert_allclose(mass, THESIS_MODEL)
    cells_e, mass_e = rasterize_beam(g, (0.05, 0.25), 0.0, 0.45, THESIS_MODEL, 0.1, "exhaustive")
    assert as_list(cells_e) == as_list(cells)
    np.testing.assert_allclose(mass_e, THESIS_MODEL, atol=1e-12)


def test_thesis_model_two_centres_share_a_cell():
    # q = half the grid step: the centres of bins (0, 1) and (2, 3) share cells, summed
    g = GridGeometry(0.1, 20, 5)
    cells, mass = rasterize_beam(g, (0.05, 0.25), 0.0, 0.45, THESIS_MODEL, 0.05, "center_point")
    assert as_list(cells) == [(5, 2), (6, 2), (7, 2)]
    np.testing.assert_allclose(mass, [0.32, 0.60, 0.08])


def test_thesis_model_slanted_beam_merges_and_skips():
    # fig. 3.29-3.33 in spirit: a slanted beam whose window crosses six cells (exhaustive)
    # while the centre-point method fills four: bins 0 and 1 share a cell (.32), the first
    # and the last crossed cells get no centre and are left alone
    g = GridGeometry(0.1, 40, 40)
    args = (
        (1.0676073528741052, 1.0263380660021824),
        1.4336954328365168,
        0.4282223764867037,
        THESIS_MODEL,
        0.1,
    )
    cells_e, mass_e = rasterize_beam(g, *args, "exhaustive")
    cells_c, mass_c = rasterize_beam(g, *args, "center_point")
    assert len(cells_e) == 6
    assert as_list(cells_c) == as_list(cells_e)[1:5]
    np.testing.assert_allclose(mass_c, [0.32, 0.35, 0.25, 0.08])
    assert abs(mass_e.sum() - 1.0) < 1e-12


# --- the thesis's error bound for the centre point method (3.4.5) -----------------------


def misplaced_fractions(g, origin, angle, start, q, n_bins):
    """Per bin: (chord of the cell holding its centre, fraction of the bin's mass that the
    centre-point method puts in that cell but the exhaustive method would not)."""
    f = ref.frame(g, origin, angle, start, q)
    chords = ref.exact_chords(f, 0.0, f.uw + n_bins * f.qc + 2.0, g.width, g.height)
    uw, qc = Fraction(f.uw), Fraction(f.qc)
    out = []
    for k in range(n_bins):
        u = f.uw + (k + 0.5) * f.qc
        cell = (math.floor(f.cx + u * f.dx), math.floor(f.cy + u * f.dy))
        mine = [c for c in chords if (c.ix, c.iy) == cell]
        if len(mine) != 1:
            continue  # centre outside the grid
        c = mine[0]
        a, b = uw + k * qc, uw + (k + 1) * qc
        overlap = max(Fraction(0), min(b, c.t_exit) - max(a, c.t_enter))
        out.append((float(c.length / qc), 1.0 - float(overlap / qc)))
    return out


@SETTINGS
@given(beams(inside=True))
def test_center_point_error_at_most_half_a_bin_when_the_chord_holds_a_bin(beam):
    g, origin, angle, start, q, masses = beam
    for chord_in_bins, misplaced in misplaced_fractions(g, origin, angle, start, q, len(masses)):
        if chord_in_bins >= 1.0:
            assert misplaced <= 0.5 + 1e-12


def test_center_point_bound_fails_where_the_chord_is_shorter_than_a_bin():
    # the thesis's "at most half a bin" needs the centre cell's chord to hold a whole bin;
    # where the beam clips a cell corner the chord is short and the error grows towards 1
    rng = np.random.default_rng(1994)
    g = GridGeometry(0.1, 60, 60)
    worst, cases = 0.0, 0
    for _ in range(1500):
        origin = (1.0 + rng.uniform(0, 0.1), 1.0 + rng.uniform(0, 0.1))
        angle = rng.uniform(0.0, math.pi / 2)
        q = 0.1 * rng.choice([0.5, 1.0, 1.5])
        for chord_in_bins, misplaced in misplaced_fractions(g, origin, angle, 0.3, q, 9):
            if chord_in_bins < 1.0:
                cases += 1
                worst = max(worst, misplaced)
    print(
        f"centre-point bound without the chord condition: worst misplaced fraction "
        f"{worst:.4f} of a bin over {cases} short-chord bins"
    )
    assert cases > 100
    assert 0.5 < worst <= 1.0


# --- API checks -------------------------------------------------------------------------


def test_outputs_have_the_documented_types():
    g = GEOMETRIES[0]
    cells, mass = rasterize_beam(g, (0.5, 0.5), 0.3, 0.4, THESIS_MODEL, 0.1, "exhaustive")
    assert cells.dtype == np.int64 and cells.ndim == 2 and cells.shape[1] == 2
    assert mass.dtype == np.float64 and mass.shape == (cells.shape[0],)
    free = free_cells(g, (0.5, 0.5), 0.3, 0.4)
    assert free.dtype == np.int64 and free.shape[1] == 2


def test_unknown_names_list_the_valid_choices():
    g = GEOMETRIES[0]
    with pytest.raises(ValueError, match="center_point"):
        rasterize_beam(g, (0.5, 0.5), 0.3, 0.4, THESIS_MODEL, 0.1, "bresenham")
    grid = OccupancyGrid(g)
    batch = BeamBatch(
        np.array([[0.5, 0.5]]),
        np.array([0.3]),
        np.array([0.4]),
        np.array([THESIS_MODEL]),
        np.array([5]),
        0.1,
    )
    with pytest.raises(ValueError, match="exhaustive"):
        apply_beams(grid, batch, rasterizer="nope")
    with pytest.raises(ValueError, match="thesis"):
        apply_beams(grid, batch, rule="nope")
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="free_probability"):
            apply_beams(grid, batch, free_probability=bad)
    assert RASTERIZERS == ("exhaustive", "center_point")
    assert UPDATE_RULES == ("bayes", "thesis")


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("origins_m", np.zeros((2, 3)), "origins_m"),
        ("angles_rad", np.array([0.0, np.nan]), "finite"),
        ("window_start_m", np.array([0.1, -0.1]), "window_start_m"),
        ("masses", np.array([[0.5, -0.5], [1.0, 0.0]]), ">= 0"),
        ("masses", np.zeros((2, 0)), "masses"),
        ("n_bins", np.array([0, 1]), "n_bins"),
        ("n_bins", np.array([1, 3]), "n_bins"),
        ("n_bins", np.array([1.0, 2.0]), "n_bins"),
        ("bin_width_m", 0.0, "bin_width_m"),
        ("bin_width_m", float("inf"), "bin_width_m"),
    ],
)
def test_beam_batch_validation(field, value, match):
    good = {
        "origins_m": np.zeros((2, 2)),
        "angles_rad": np.zeros(2),
        "window_start_m": np.zeros(2),
        "masses": np.array([[1.0, 0.0], [0.5, 0.5]]),
        "n_bins": np.array([1, 2]),
        "bin_width_m": 0.1,
    }
    BeamBatch(**good)
    with pytest.raises(ValueError, match=match):
        BeamBatch(**{**good, field: value})


def test_beam_batch_converts_dtypes():
    b = BeamBatch([[0, 0]], [0], [0], [[1]], [1], 0.1)
    assert b.origins_m.dtype == np.float64 and b.masses.dtype == np.float64
    assert b.n_bins.dtype == np.int32 and b.origins_m.flags.c_contiguous
