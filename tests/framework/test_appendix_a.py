"""Appendix A and fig. 3.2 of the thesis: the occupancy transform and repeated Gaussian
measurements. Expected values come from the thesis text, not from this code's output."""

from __future__ import annotations

import numpy as np
import pytest

from framework.sensor_models import (
    gaussian_bins,
    normal_cdf,
    occupancy_transform,
    surface_posterior,
)

# Appendix A: av = 2.5 m, disp = 0.15 m, s = 0.1 m, i = 0..50 (51 cells), x_i = i*s.
EDGES = np.arange(52) * 0.1
D1 = gaussian_bins(EDGES, 2.5, 0.15)


def entropy(p: np.ndarray) -> float:
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def test_ideal_sensor_gives_zero_one_half():
    # Appendix A part 1: grid step 0.2, obstacle at j = 13 (the thesis's y_j)
    y = np.zeros(26)
    y[13] = 1.0
    c = occupancy_transform(y)
    assert np.all(c[:13] == 0.0)
    assert c[13] == 1.0
    assert np.all(c[14:] == 0.5)


def test_gaussian_example_sums_match_thesis():
    assert len(D1) == 51
    assert D1.sum() == pytest.approx(1.0, abs=1e-9)  # "t1 = 1"
    assert occupancy_transform(D1).sum() == pytest.approx(13.75, abs=5e-3)  # "t2 = 13.75"


def test_normal_cdf_matches_known_values():
    assert normal_cdf(0.0) == pytest.approx(0.5)
    assert normal_cdf(1.0) == pytest.approx(0.8413447460685429)
    assert normal_cdf(2.65, 2.5, 0.15) == pytest.approx(0.8413447460685429)


def test_fig_3_2_posterior_is_prior_times_model_normalised():
    prior = np.array([0.1, 0.2, 0.4, 0.2, 0.1])
    model = np.array([0.0, 0.1, 0.3, 0.5, 0.1])
    post = surface_posterior(prior, model)
    num = [0.0, 0.02, 0.12, 0.10, 0.01]
    assert post == pytest.approx(np.array(num) / sum(num))
    assert post.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="no overlap"):
        surface_posterior(np.array([1.0, 0.0]), np.array([0.0, 1.0]))


def test_repeated_gaussian_narrows_every_step_toward_the_ideal_sensor():
    p = np.full(51, 0.5)  # P_{i,0} = 0.5
    peaks, entropies = [], []
    for _ in range(60):
        p = surface_posterior(p, D1)
        peaks.append(p.max())
        entropies.append(entropy(p))
    assert all(b > a for a, b in zip(peaks, peaks[1:], strict=False))
    assert all(b < a for a, b in zip(entropies, entropies[1:], strict=False))
    # 2.5 m lies on the border of bins 24 and 25, so the limit is those two bins at 1/2
    # each: the ideal sensor at this resolution (entropy -> ln 2).
    assert p[24] + p[25] > 0.999
    assert p[24] == pytest.approx(0.5, abs=1e-3)
    assert entropies[-1] == pytest.approx(np.log(2), abs=1e-2)
    occ = occupancy_transform(p)
    assert np.all(occ[:24] < 1e-3) and np.all(np.abs(occ[26:] - 0.5) < 1e-3)


def test_feeding_the_transformed_occupancy_back_does_not_reach_the_ideal_sensor():
    """The thesis claims that using the transformed occupancy (fig. 3.4.b) as the next prior
    also converges to the ideal sensor. It narrows monotonically, but to a fixed point: the
    peak mass stalls near 0.41 (the ideal is 0.5 per border bin, 1 in one cell), and the
    surface estimate moves about 0.13 m *behind* the obstacle, because the transform rises
    through the surface and weights the far side of every later posterior."""
    prior = np.full(51, 0.5)
    centres = EDGES[:-1] + 0.05
    peaks, entropies, means = [], [], []
    for _ in range(1000):
        post = surface_posterior(prior, D1)
        peaks.append(post.max())
        entropies.append(entropy(post))
        means.append(float((post * centres).sum()))
        prior = occupancy_transform(post)
    assert all(b >= a for a, b in zip(peaks, peaks[1:], strict=False))
    assert all(b <= a for a, b in zip(entropies, entropies[1:], strict=False))
    assert abs(peaks[-1] - peaks[-101]) < 1e-4  # settled (it creeps toward ~0.4133)
    assert 0.40 < peaks[-1] < 0.42  # far from the ideal sensor's 0.5 / 1.0
    assert entropies[-1] > 1.15  # the pure repetition reaches ln 2 = 0.69
    assert means[0] == pytest.approx(2.5, abs=1e-6)
    assert 0.10 < means[-1] - 2.5 < 0.16  # biased behind the true surface
