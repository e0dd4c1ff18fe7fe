"""Pose uncertainty as a blur (3.3.3 d): kernels, conservation, second moments, identity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.fusion.blur import (
    blur_covariance_parts,
    blur_log_odds,
    blur_log_odds_near,
    gaussian_kernel_1d,
    position_passes,
)

RES = 0.05


def _probability(lo: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.asarray(lo, dtype=np.float64)))


def _moments(w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Total, mean (x, y) and covariance (cells^2) of a non-negative image ``[iy, ix]``."""
    iy, ix = np.mgrid[0 : w.shape[0], 0 : w.shape[1]].astype(np.float64)
    total = w.sum()
    mx, my = (w * ix).sum() / total, (w * iy).sum() / total
    dx, dy = ix - mx, iy - my
    cov = np.array(
        [[(w * dx * dx).sum(), (w * dx * dy).sum()], [(w * dx * dy).sum(), (w * dy * dy).sum()]]
    )
    return float(total), np.array([mx, my]), cov / total


@pytest.mark.parametrize("variance", [1e-9, 1e-3, 0.05, 0.3, 1.0, 2.5, 17.0, 400.0])
def test_kernel_has_exactly_the_requested_variance(variance):
    k = gaussian_kernel_1d(variance)
    r = (len(k) - 1) // 2
    taps = np.arange(-r, r + 1)
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(k >= 0) and np.allclose(k, k[::-1])
    assert float(k @ taps**2) == pytest.approx(variance, rel=1e-9, abs=1e-15)


def test_kernel_of_zero_variance_is_the_identity():
    assert gaussian_kernel_1d(0.0).tolist() == [1.0]


def _delta_blur(cov_cells2: np.ndarray, n: int = 121) -> tuple[float, np.ndarray, np.ndarray]:
    lo = np.zeros((n, n))
    lo[n // 2, n // 2] = math.log(0.9 / 0.1)
    out = blur_log_odds(lo, 0.0, np.asarray(cov_cells2) * RES**2, 0.0, RES)
    assert np.isfinite(out).all()
    excess = _probability(out) - 0.5
    assert excess.min() >= -1e-15
    return _moments(excess)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.0, 6.0).map(lambda v: round(v, 3)),
    st.floats(0.0, 6.0).map(lambda v: round(v, 3)),
    st.floats(-0.999, 0.999),
)
def test_position_blur_has_the_exact_covariance(sx, sy, rho):
    cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
    total, mean, got = _delta_blur(cov)
    assert total == pytest.approx(0.4, rel=1e-9)
    assert np.allclose(mean, [60.0, 60.0], atol=1e-9)
    major = max(sx, sy) ** 2
    det = sx * sx * sy * sy * (1.0 - rho * rho)
    if major == 0 or det / major >= 0.25:
        assert np.allclose(got, cov, rtol=1e-6, atol=1e-9)
    else:  # nearly singular along an oblique line: at most the split's 0.25 cells^2 wider
        extra = got - cov
        assert np.all(np.linalg.eigvalsh(extra) >= -1e-9) and np.trace(extra) <= 0.25 + 1e-9


def test_position_passes_shear_along_the_major_axis():
    passes = position_passes(np.array([[16.0, 6.0], [6.0, 8.0]]))
    line, across = passes
    assert {dx for _, dx, _ in line} == set(range(-17, 18))  # one tap per column along x
    assert all(dx == 0 for _, dx, _ in across)  # the rest along y
    assert (
        sum(w for *_, w in line) == pytest.approx(1.0) and position_passes(np.zeros((2, 2))) == []
    )


def test_zero_covariance_is_the_identity():
    rng = np.random.default_rng(1)
    lo = rng.normal(0, 3, (30, 40)).astype(np.float32)
    out = blur_log_odds(lo, 0.0, np.zeros((2, 2)), 0.0, RES, rotation_center_m=(1.0, 0.5))
    assert np.array_equal(out, lo.astype(np.float64))


@pytest.mark.parametrize(
    "cov_m2",
    [
        [[0.01, 0.0], [0.0, 0.01]],  # isotropic, sigma 2 cells
        [[0.04, 0.015], [0.015, 0.02]],  # correlated: 16, 6, 8 cells^2
        [[0.0004, 0.0], [0.0, 0.0]],  # a sub-cell blur along x only (0.16 cells^2)
        [[0.02, -0.019], [-0.019, 0.02]],  # strongly anti-correlated
    ],
)
def test_a_delta_spreads_to_the_given_covariance(cov_m2):
    lo = np.zeros((121, 121))
    lo[60, 60] = math.log(0.9 / 0.1)
    out = blur_log_odds(lo, 0.0, np.array(cov_m2), 0.0, RES)
    excess = _probability(out) - 0.5
    assert np.isfinite(out).all() and excess.min() >= -1e-15
    total, mean, cov = _moments(excess)
    expected = np.array(cov_m2) / RES**2
    print(f"delta blur: covariance {cov.round(4).tolist()} cells^2, expected {expected.tolist()}")
    assert total == pytest.approx(0.4, rel=1e-9)  # the mass 0.9 - 0.5 is conserved
    assert np.allclose(mean, [60.0, 60.0], atol=1e-9)
    assert np.allclose(cov, expected, rtol=1e-6, atol=1e-9)


def test_blur_conserves_the_sum_of_probabilities_and_keeps_the_prior():
    rng = np.random.default_rng(2)
    prior = math.log(0.3 / 0.7)
    lo = np.full((80, 90), prior)
    lo[25:55, 30:60] = rng.normal(prior, 4.0, (30, 30))
    cov = np.array([[0.006, 0.002], [0.002, 0.01]])  # sigma ~1.5-2 cells, kernel radius < 25
    out = blur_log_odds(lo, prior, cov, 0.0, RES)
    assert _probability(out).sum() == pytest.approx(_probability(lo).sum(), rel=1e-12)
    flat = blur_log_odds(np.full((20, 20), prior), prior, cov, 0.0, RES)
    assert np.allclose(flat, prior, atol=1e-12)  # the prior is a fixed point
    # the blur averages: no cell leaves the input's range, and the extremes come in
    assert out.max() < lo.max() and out.min() > lo.min()


def test_heading_blur_spreads_a_point_along_its_arc():
    lo = np.zeros((101, 101))
    lo[50, 80] = math.log(0.9 / 0.1)  # 30 cells east of the centre cell (50, 50)
    center_m = ((50 + 0.5) * RES, (50 + 0.5) * RES)
    sigma_th = math.radians(8.0)  # arc sigma = 30 * 0.14 = 4.2 cells
    out = blur_log_odds(lo, 0.0, np.zeros((2, 2)), sigma_th**2, RES, center_m)
    excess = _probability(out) - 0.5
    total, _, cov = _moments(excess)
    expected = (30 * sigma_th) ** 2
    print(f"heading blur: arc variance {cov[1, 1]:.3f} cells^2, expected {expected:.3f}")
    assert total == pytest.approx(0.4, rel=0.02)  # the polar resampling's error (module doc)
    assert cov[1, 1] == pytest.approx(expected, rel=0.05)  # tangential: along y here
    assert cov[0, 0] < 0.1 * expected  # radially the spread is the arc's sagitta only


def test_heading_blur_needs_a_centre_and_translation_does_not():
    with pytest.raises(ValueError, match="rotation_center_m"):
        blur_log_odds(np.zeros((4, 4)), 0.0, np.zeros((2, 2)), 0.01, RES)


def test_extreme_log_odds_give_no_nan_or_inf():
    lo = np.zeros((40, 40), dtype=np.float32)
    lo[10:20, 10:20] = 1e4  # probability exactly 1 in float64
    lo[20:30, 20:30] = -1e4  # exactly 0
    lo[15, 25] = 80.0
    cov = np.array([[0.003, 0.001], [0.001, 0.002]])
    out = blur_log_odds(lo, 0.0, cov, 0.02, RES, (1.0, 1.0))
    assert np.isfinite(out).all()
    assert out.max() <= 1e4 and out.min() >= -1e4
    assert out[15, 15] > 5.0  # inside the certain block it stays nearly certain


def test_blur_covariance_parts_scale_the_standard_deviations():
    cov3 = np.diag([0.04, 0.01, 0.09])
    cov3[0, 1] = cov3[1, 0] = 0.005
    xy, hv = blur_covariance_parts(cov3, 2.0)
    assert np.allclose(xy, [[0.16, 0.02], [0.02, 0.04]])
    assert hv == pytest.approx(0.36)


@pytest.mark.parametrize("heading_var", [0.0, math.radians(3.0) ** 2])
def test_blur_near_the_evidence_equals_the_whole_grids_blur(heading_var):
    rng = np.random.default_rng(5)
    prior = math.log(0.4 / 0.6)
    lo = np.full((150, 200), prior)
    patch = rng.normal(0.0, 2.0, (25, 30))
    lo[60:85, 120:150] = prior + patch
    evidence = lo != prior
    cov = np.array([[0.01, 0.004], [0.004, 0.02]])
    centre = (7.0, 1.5)  # metres: the patch is 1.5-2.8 m away from it
    args = (prior, cov, heading_var, RES, centre)
    whole = blur_log_odds(lo, *args, origin_m=(0.5, 0.0))
    near = blur_log_odds_near(lo, evidence, *args, origin_m=(0.5, 0.0))
    dp = np.abs(_probability(near) - _probability(whole))
    print(f"heading var {heading_var:.2e}: max |dP| near vs whole {dp.max():.2e}")
    # position only: the same up to the kernel mass beyond 4 sigma; with a heading blur, up
    # to the resampling of a polar grid fitted to the box instead of the whole grid
    assert dp.max() < (1e-4 if heading_var == 0 else 2e-3)
    far = np.ones(lo.shape, dtype=bool)
    far[25:120, 85:185] = False
    assert np.all(near[far] == prior)  # beyond the reach, exactly the prior
    assert np.abs(near - prior).max() > 0.1  # and the evidence is there


def test_blur_near_no_evidence_is_the_prior_and_the_mask_is_checked():
    lo = np.zeros((10, 10))
    out = blur_log_odds_near(lo, lo != 0, 0.0, np.eye(2) * 0.01, 0.0, RES)
    assert np.all(out == 0.0)
    with pytest.raises(ValueError, match="shape"):
        blur_log_odds_near(lo, np.zeros((3, 3), bool), 0.0, np.eye(2) * 0.01, 0.0, RES)


# -- the numba loops against the numpy formulation they replaced ----------------------------


def _reference_convolve(x, taps, fill):
    """The position pass in numpy (one shifted slice per tap), the blur's first form."""
    h, w = x.shape
    acc = np.zeros_like(x)
    off = np.zeros_like(x)
    rows, cols = np.arange(h), np.arange(w)
    for dy, dx, weight in taps:
        if abs(dy) >= h or abs(dx) >= w:
            off += weight
            continue
        out_r = slice(max(dy, 0), h + min(dy, 0))
        out_c = slice(max(dx, 0), w + min(dx, 0))
        in_r = slice(max(-dy, 0), h + min(-dy, 0))
        in_c = slice(max(-dx, 0), w + min(-dx, 0))
        acc[out_r, out_c] += weight * x[in_r, in_c]
        off_r = (rows - dy < 0) | (rows - dy >= h)
        off_c = (cols - dx < 0) | (cols - dx >= w)
        off += weight * (off_r[:, None] | off_c[None, :])
    return acc + off * fill


def _reference_sample_bilinear(x, u, v, fill):
    h, w = x.shape
    pad = np.pad(x, 1, constant_values=fill)
    u0, v0 = np.floor(u), np.floor(v)
    fu, fv = u - u0, v - v0
    c0 = np.clip(u0.astype(np.int64), -1, w) + 1
    r0 = np.clip(v0.astype(np.int64), -1, h) + 1
    c1 = np.clip(u0.astype(np.int64) + 1, -1, w) + 1
    r1 = np.clip(v0.astype(np.int64) + 1, -1, h) + 1
    return (1 - fv) * ((1 - fu) * pad[r0, c0] + fu * pad[r0, c1]) + fv * (
        (1 - fu) * pad[r1, c0] + fu * pad[r1, c1]
    )


def _reference_rotation_blur(x, var_rad2, center, fill):
    h, w = x.shape
    cx, cy = center
    r_max = max(math.hypot(a - cx, b - cy) for a in (0, w) for b in (0, h))
    step = max(0.5, r_max * math.sqrt(2.0 * math.pi / 4_000_000))
    n_r = int(math.ceil(r_max / step)) + 2
    n_th = 2 * max(16, int(math.ceil(math.pi * r_max / step)))
    d_th = 2.0 * math.pi / n_th
    radii = np.arange(n_r)[:, None] * step
    th = np.arange(n_th)[None, :] * d_th
    polar = _reference_sample_bilinear(
        x, cx + radii * np.cos(th) - 0.5, cy + radii * np.sin(th) - 0.5, fill
    )
    freq = np.arange(n_th // 2 + 1)
    spectrum = np.fft.rfft(polar, axis=1) * np.exp(-0.5 * var_rad2 * freq * freq)
    polar = np.fft.irfft(spectrum, n=n_th, axis=1)
    gx, gy = np.meshgrid(np.arange(w) + 0.5 - cx, np.arange(h) + 0.5 - cy)
    u = np.mod(np.arctan2(gy, gx), 2.0 * math.pi) / d_th
    v = np.hypot(gx, gy) / step
    wrapped = np.concatenate([polar, polar[:, :1]], axis=1)
    return _reference_sample_bilinear(wrapped, u, v, fill)


def _reference_blur_log_odds(lo, l0, cov_xy_m2, hv, res, center_m, origin_m=(0.0, 0.0)):
    """:func:`blur_log_odds` as first written, in numpy only: ``P`` and ``Q`` blurred apart."""
    lo = np.asarray(lo, dtype=np.float64)
    passes = position_passes(np.asarray(cov_xy_m2) / (res * res))
    center = ((center_m[0] - origin_m[0]) / res, (center_m[1] - origin_m[1]) / res)
    p0, q0 = 1.0 / (1.0 + math.exp(-l0)), 1.0 / (1.0 + math.exp(l0))

    def blur(x, fill):
        if hv > 0:
            x = _reference_rotation_blur(x, hv, center, fill)
        for taps in passes:
            x = _reference_convolve(x, taps, fill)
        return x

    expit = lambda x: np.exp(-np.logaddexp(0.0, -x))  # noqa: E731
    p = np.maximum(blur(expit(lo), p0), 0.0)
    q = np.maximum(blur(expit(-lo), q0), 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(p) - np.log(q)
    return np.clip(out, min(lo.min(), l0), max(lo.max(), l0))


@pytest.mark.parametrize(
    ("shape", "cov_m2", "heading_var", "centre_m"),
    [
        ((61, 51), [[3.5e-5, 1e-6], [1e-6, 1e-5]], 1.5e-5, (1.8, 1.77)),  # the room's first
        ((64, 71), [[7.6e-5, 2e-5], [2e-5, 5.0e-3]], 1.7e-3, (4.3, 2.2)),  # and last
        ((40, 90), [[0.01, -0.004], [-0.004, 0.006]], math.radians(3.0) ** 2, (-0.3, 5.0)),
        ((33, 33), [[0.0, 0.0], [0.0, 0.0]], math.radians(10.0) ** 2, (0.8, 0.8)),
        ((25, 30), [[0.02, 0.0], [0.0, 0.001]], 0.0, (0.5, 0.5)),
    ],
)
def test_the_numba_blur_equals_the_numpy_reference(shape, cov_m2, heading_var, centre_m):
    rng = np.random.default_rng(11)
    prior = math.log(0.4 / 0.6)
    lo = np.full(shape, prior)
    h, w = shape
    patch = (slice(h // 4, 3 * h // 4), slice(w // 5, 4 * w // 5))
    lo[patch] += rng.normal(0.0, 3.0, lo[patch].shape)
    lo[h // 2, w // 2] = 60.0  # near certainty: P and Q keep their precision
    args = (prior, np.array(cov_m2), heading_var, 0.1, centre_m)
    fast = blur_log_odds(lo, *args, origin_m=(0.2, -0.1))
    slow = _reference_blur_log_odds(lo, *args, origin_m=(0.2, -0.1))
    diff = float(np.abs(fast - slow).max())
    print(f"{shape} heading var {heading_var:.1e}: max |dL| numba vs numpy {diff:.1e}")
    assert diff < 1e-9


@pytest.mark.parametrize("n_th", [926, 768])  # 2 x 463 (Bluestein in pocketfft), 2^8 x 3
@pytest.mark.parametrize("sigma_steps", [0.4, 2.9, 3.0, 4.6, 40.0])
def test_angular_blur_equals_the_plain_dft_product(n_th, sigma_steps):
    from framework.fusion.blur import _angular_blur

    rng = np.random.default_rng(3)
    d_th = 2.0 * math.pi / n_th
    var = (sigma_steps * d_th) ** 2
    polar = np.full((2, 40, n_th), 0.4)
    polar[1] = 0.6
    polar[:, 5:30] = rng.random((2, 25, n_th))  # rows 0-4 and 30-39: one value each
    polar[0, 12] = 0.25
    freq = np.arange(n_th // 2 + 1)
    plain = np.fft.irfft(np.fft.rfft(polar, axis=-1) * np.exp(-0.5 * var * freq**2), n=n_th)
    got = _angular_blur(polar.copy(), var, d_th)
    print(f"n_th {n_th}, sigma {sigma_steps} steps: max diff {np.abs(got - plain).max():.1e}")
    assert np.abs(got - plain).max() < 1e-14
    assert np.all(got[:, :5] == polar[:, :5]) and np.all(got[:, 30:] == polar[:, 30:])
