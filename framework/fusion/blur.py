"""Pose uncertainty as a blur of an occupancy grid (thesis 3.3.3 d).

"The position uncertainty can be integrated ... as a blurring or convolution operation
performed on the occupancy grid." What is blurred is the *probability*, as Elfes does: if
the map was registered with a pose that is off by a random error ``e``, the probability that
the world cell at ``y`` is occupied is the expectation over ``e`` of the registered map's
probability at the point ``e`` moves to ``y``: a convolution of ``P[occ]`` with the density
of the error. Blurring log-odds (or the evidence ``L - L0``) instead has no such meaning (it
keeps a blurred wall as certain as a sharp one), so it is not done.

Definition. With ``p = P[occ]`` of each cell (and ``q = 1 - p``):

``p_blur = E_e[p(T_e^-1 y)]``, ``T_e(x) = c + R(de_theta)(x - c) + de_xy``

for a pose error with covariance ``cov_xy_m2`` in position (metres^2) and
``heading_var_rad2`` in heading (radians^2) about the rotation centre ``c`` (the robot's
position), position and heading errors taken as independent (the 3x3 cross terms are
ignored). Outside the grid the world is taken to be at the prior, so the blur pulls the
prior in across the grid's border. The result is returned as log-odds
``log(p_blur) - log(q_blur)`` (``p`` and ``q`` are blurred separately so that cells near
certainty keep their precision); it is clipped to the input's range (a convex combination
cannot leave it), so it is finite wherever the input is.

Conservation. The blur is a convex combination with weights summing to 1: the prior is a
fixed point; the sum of probabilities (the expected number of occupied cells) is conserved
exactly by the position blur as long as the evidence lies farther than the kernel radius
from the border (past it, the excess over the prior leaves the grid), and by the heading blur
to within its two resamplings' error (under 1% for a one-cell feature, see the tests).

Position blur. The 2x2 covariance ``[[a, c], [c, b]]`` (cells^2) is a Gaussian along the
axis of larger variance, say ``y`` with variance ``b``, sheared by ``x = (c / b) y``, convolved
with a Gaussian along ``x`` of the remaining variance ``a - c^2 / b``. Both are 1-D discrete
Gaussians whose width is tuned so that their discrete variance is exact (a plain sampled
Gaussian under-spreads below about one cell); the sheared one puts tap ``k`` at row ``k``,
column ``k c / b``, split linearly between the two nearest columns, and the variance that
split adds along ``x`` is taken off the second blur. So a blurred delta has exactly the
covariance ``cov_xy_m2`` (correlated or not), smooth along the major axis; only when the
remaining variance is below the split's (a covariance nearly singular along an oblique
direction, at most 0.25 cells^2 more) does it come out wider.

Heading blur. The map is resampled (bilinearly) onto a polar grid about ``c`` (radial step
and arc step at the farthest cell half a cell, coarser only on grids beyond
:data:`_MAX_POLAR_SAMPLES` samples), convolved along the angle with the wrapped normal of
variance ``heading_var_rad2`` (by FFT, the angle being periodic) and resampled back: a
point at distance ``r`` from ``c`` spreads along its arc with standard deviation
``r * sigma_theta``; the two resamplings add a little smoothing (about a tenth of a cell^2).
Heading first, then position (the order the error model composes in).

Implementation. ``P`` and ``Q`` go through every step together (they share each step's
geometry: sample positions, bilinear weights, taps); the resamplings and the position
convolution are numba loops (no temporary arrays), the angular convolution numpy's FFT.
Cost ``O(cells * taps)`` for the position, ``O(samples log samples)`` for the heading.
The numba loops evaluate the same expressions as the numpy formulation they replace (kept
as the reference in ``tests/framework/test_blur.py``), so they agree to float rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_POLAR_STEP = 0.5  # cells: radial step and arc step at the farthest cell of the polar grid
_MAX_POLAR_SAMPLES = 4_000_000  # beyond this the polar grid coarsens (very large grids)
_MIN_VARIANCE = 1e-12  # cells^2 (or angular steps^2): below this a blur is the identity


# -- kernels ------------------------------------------------------------------------------


def gaussian_kernel_1d(variance: float) -> np.ndarray:
    """A symmetric discrete kernel (odd length, sums to 1) whose variance is ``variance``
    (in squared taps): a sampled Gaussian with its width tuned to that exact variance."""
    v = float(variance)
    if not (v >= 0.0 and math.isfinite(v)):
        raise ValueError(f"variance must be finite and >= 0, got {variance}")
    if v < _MIN_VARIANCE:
        return np.ones(1)
    sd = math.sqrt(v)
    radius = int(math.ceil(4.0 * sd)) + 1
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    k2 = k * k

    s = _tuned_width(k2, v, 1e-2, 2.0 * sd + 1.0)  # variance(lo) ~ 0 < v < variance(hi)
    g = np.exp(-0.5 * k2 / (s * s))
    return g / g.sum()


@njit(cache=True, nogil=True)
def _tuned_width(k2: np.ndarray, v: float, lo: float, hi: float) -> float:
    """The width ``s`` (taps) at which the kernel ``exp(-k^2 / 2 s^2)``, normalised, on the
    squared taps ``k2`` has the variance ``v`` (squared taps): bisection between ``lo`` and
    ``hi`` until they are adjacent floats (at most 100 halvings)."""
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:  # converged: the rest would change nothing
            break
        total = 0.0
        moment = 0.0
        for k in range(len(k2)):
            g = math.exp(-0.5 * k2[k] / (mid * mid))
            total += g
            moment += g * k2[k]
        if moment / total < v:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


Tap = tuple[int, int, float]  # (row shift, column shift, weight)


def position_passes(cov_cells2: np.ndarray) -> list[list[Tap]]:
    """The position blur of a 2x2 covariance (cells^2, x then y) as successive convolutions,
    each a list of ``(dy, dx, weight)`` taps (module doc); ``[]`` for a zero covariance."""
    d = np.asarray(cov_cells2, dtype=np.float64)
    if d.shape != (2, 2) or not np.all(np.isfinite(d)):
        raise ValueError(f"covariance must be a finite 2x2 array, got shape {d.shape}")
    a, b, c = float(d[0, 0]), float(d[1, 1]), 0.5 * float(d[0, 1] + d[1, 0])
    if min(a, b) < -_MIN_VARIANCE or c * c > a * b * (1.0 + 1e-9) + _MIN_VARIANCE:
        raise ValueError(f"covariance must be positive semi-definite, got {d.tolist()}")
    major, minor = (b, a) if b >= a else (a, b)
    if major < _MIN_VARIANCE:
        return []
    slope = c / major
    line: list[Tap] = []
    split_var = 0.0
    kernel = gaussian_kernel_1d(major)
    radius = (len(kernel) - 1) // 2
    for t, w in enumerate(kernel):
        k = t - radius
        off = k * slope
        i0 = math.floor(off)
        f = off - i0
        split_var += w * f * (1.0 - f)
        for shift, weight in ((i0, w * (1.0 - f)), (i0 + 1, w * f)):
            if weight > 0.0:
                line.append((k, shift, weight) if b >= a else (shift, k, weight))
    rest_var = max(minor - c * slope - split_var, 0.0)
    rest = gaussian_kernel_1d(rest_var)
    r = (len(rest) - 1) // 2
    across = [((0, t - r, w) if b >= a else (t - r, 0, w)) for t, w in enumerate(rest)]
    return [line, across] if len(across) > 1 else [line]


# -- the two blurs ------------------------------------------------------------------------


def _taps_arrays(taps: list[Tap]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``taps`` as three arrays (row shifts, column shifts, weights) for :func:`_convolve_pair`."""
    dy = np.array([t[0] for t in taps], dtype=np.int64)
    dx = np.array([t[1] for t in taps], dtype=np.int64)
    wt = np.array([t[2] for t in taps], dtype=np.float64)
    return dy, dx, wt


@njit(cache=True, nogil=True)
def _convolve_pair(
    p: np.ndarray,
    q: np.ndarray,
    dy: np.ndarray,
    dx: np.ndarray,
    wt: np.ndarray,
    fill_p: float,
    fill_q: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``out[y] = sum_k wt[k] x[y - (dy[k], dx[k])]`` for ``x = p`` and ``x = q`` (cells,
    ``[iy, ix]``), a cell off the grid taken as ``fill_p`` / ``fill_q``.

    Per cell the taps are summed in their order; the weight of the taps that fall off the
    grid is summed apart and times the fill added last (exact where the blur meets the
    border; precision near 0)."""
    h, w = p.shape
    out_p = np.empty((h, w))
    out_q = np.empty((h, w))
    for iy in range(h):
        for ix in range(w):
            acc_p = 0.0
            acc_q = 0.0
            off = 0.0
            for k in range(len(wt)):
                sy = iy - dy[k]
                sx = ix - dx[k]
                if 0 <= sy < h and 0 <= sx < w:
                    acc_p += wt[k] * p[sy, sx]
                    acc_q += wt[k] * q[sy, sx]
                else:
                    off += wt[k]
            out_p[iy, ix] = acc_p + off * fill_p
            out_q[iy, ix] = acc_q + off * fill_q
    return out_p, out_q


def _padded(channels: np.ndarray, fills: np.ndarray, wrap: bool = False) -> np.ndarray:
    """``channels`` (``(n, h, w)``) with a border of one cell at each channel's fill, for
    :func:`_sample_bilinear`; ``wrap``: column 0 repeated after the last one first (a polar
    grid, whose angle is periodic)."""
    n, h, w = channels.shape
    w_in = w + 1 if wrap else w
    out = np.empty((n, h + 2, w_in + 2))
    out[...] = fills[:, None, None]
    out[:, 1 : h + 1, 1 : w + 1] = channels
    if wrap:
        out[:, 1 : h + 1, w + 1] = channels[:, :, 0]
    return out


@njit(cache=True, nogil=True)
def _sample_bilinear(padded: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Each channel of the grids ``padded`` (``(n, h + 2, w + 2)``: ``h x w`` grids inside a
    border of one cell at their fill, :func:`_padded`) sampled bilinearly at the continuous
    index coordinates (column ``u``, row ``v``, of the unpadded grid; equal shapes): cell
    ``(r, c)`` is the value at the point ``(c, r)``, and beyond the grid by more than a cell
    the value is the fill (indices clamped into the border). Returns ``(n,) + u.shape``.

    All channels share each point's four corners and weights, so ``P`` and ``Q`` cost one
    pass."""
    n_ch, hp, wp = padded.shape
    out = np.empty((n_ch, u.size))
    uf = u.ravel()
    vf = v.ravel()
    for n in range(uf.size):
        u0 = math.floor(uf[n])
        v0 = math.floor(vf[n])
        fu = uf[n] - u0
        fv = vf[n] - v0
        c0 = min(max(int(u0), -1), wp - 2) + 1
        r0 = min(max(int(v0), -1), hp - 2) + 1
        c1 = min(max(int(u0) + 1, -1), wp - 2) + 1
        r1 = min(max(int(v0) + 1, -1), hp - 2) + 1
        for k in range(n_ch):
            x = padded[k]
            out[k, n] = (1 - fv) * ((1 - fu) * x[r0, c0] + fu * x[r0, c1]) + fv * (
                (1 - fu) * x[r1, c0] + fu * x[r1, c1]
            )
    return out.reshape((n_ch,) + u.shape)


def _smooth_length(n: int) -> int:
    """The least ``m >= n`` with no prime factor above 5 (a fast FFT length)."""
    m = n
    while True:
        k = m
        for f in (2, 3, 5):
            while k % f == 0:
                k //= f
        if k == 1:
            return m
        m += 1


def _angular_blur(polar: np.ndarray, var_rad2: float, d_th: float) -> np.ndarray:
    """The polar grids ``polar`` (``(n, n_r, n_th)``: channels, radii, angle steps of
    ``d_th`` rad, periodic) convolved along the angle, circularly, with the wrapped normal of
    variance ``var_rad2`` (rad^2), defined as the product of each row's DFT with
    ``exp(-var_rad2 f^2 / 2)`` (``f`` = 0 .. n_th/2); in place.

    Rows of equal values are fixed points: only the radii from the first to the last with a
    varying row (in any channel) are convolved (the centre and the radii beyond the evidence
    hold one value). When the kernel is at least 3 angle steps wide (its multiplier is then
    below 1e-19 at the Nyquist frequency, so its circular kernel ``k`` is smooth and falls
    below 1e-20 of its peak beyond 10 standard deviations) and ``n_th`` has a prime factor
    above 5 (which numpy's pocketfft takes by Bluestein's algorithm, at 3-6 times the cost),
    the same circular convolution is done as a linear one of each row wrapped by ``K`` = 10
    standard deviations (+ 1) at both ends with ``k`` cut at ``|m| <= K``, through FFTs of a
    fast length ``>= n_th + 2K``: equal to float rounding."""
    n_th = polar.shape[-1]
    varying = np.flatnonzero((polar != polar[..., :1]).any(axis=(0, 2)))
    if len(varying) == 0:
        return polar
    lo, hi = int(varying[0]), int(varying[-1]) + 1
    x = polar[:, lo:hi]
    freq = np.arange(n_th // 2 + 1)
    gain = np.exp(-0.5 * var_rad2 * freq * freq)
    sigma_steps = math.sqrt(var_rad2) / d_th
    reach = int(math.ceil(10.0 * sigma_steps)) + 1
    if sigma_steps < 3.0 or 2 * reach >= n_th or _smooth_length(n_th) == n_th:
        x[...] = np.fft.irfft(np.fft.rfft(x, axis=-1) * gain, n=n_th, axis=-1)
        return polar
    m = _smooth_length(n_th + 2 * reach)
    kernel = np.fft.irfft(gain, n=n_th)  # k[j], j = 0 .. n_th - 1 (k[-j] = k[n_th - j])
    cut = np.zeros(m)
    cut[: reach + 1] = kernel[: reach + 1]
    cut[m - reach :] = kernel[n_th - reach :]
    wrapped = np.concatenate([x[..., n_th - reach :], x, x[..., :reach]], axis=-1)
    full = np.fft.irfft(np.fft.rfft(wrapped, n=m, axis=-1) * np.fft.rfft(cut), n=m, axis=-1)
    x[...] = full[..., reach : reach + n_th]
    return polar


def _rotation_blur(
    x: np.ndarray, var_rad2: float, center: tuple[float, float], fills: np.ndarray
) -> np.ndarray:
    """The grids ``x`` (``(n, h, w)``, ``[k, iy, ix]``; off the grid channel ``k`` is
    ``fills[k]``) averaged over rotations about ``center`` (continuous cell coordinates,
    x then y) with normal angles of variance ``var_rad2`` (rad^2): resampled onto a polar
    grid about the centre, convolved along the angle with a wrapped normal (by FFT: the angle
    is periodic), and resampled back (module doc)."""
    _, h, w = x.shape
    cx, cy = center
    r_max = max(math.hypot(a - cx, b - cy) for a in (0, w) for b in (0, h))
    step = max(_POLAR_STEP, r_max * math.sqrt(2.0 * math.pi / _MAX_POLAR_SAMPLES))
    n_r = int(math.ceil(r_max / step)) + 2
    n_th = 2 * max(16, int(math.ceil(math.pi * r_max / step)))
    d_th = 2.0 * math.pi / n_th
    radii = np.arange(n_r)[:, None] * step
    th = np.arange(n_th)[None, :] * d_th
    u = cx + radii * np.cos(th) - 0.5
    v = cy + radii * np.sin(th) - 0.5
    polar = _sample_bilinear(_padded(x, fills), u, v)  # (n, n_r, n_th)
    polar = _angular_blur(polar, var_rad2, d_th)
    gx, gy = np.meshgrid(np.arange(w) + 0.5 - cx, np.arange(h) + 0.5 - cy)
    u = np.mod(np.arctan2(gy, gx), 2.0 * math.pi) / d_th
    v = np.hypot(gx, gy) / step
    return _sample_bilinear(_padded(polar, fills, wrap=True), u, v)


def _blur_probabilities(
    p: np.ndarray,
    q: np.ndarray,
    fill_p: float,
    fill_q: float,
    passes: list[list[Tap]],
    heading_var: float,
    center: tuple[float, float] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """``P`` and ``Q`` (float64, ``[iy, ix]``) blurred: heading first, then each position
    pass; off the grid they are ``fill_p`` and ``fill_q`` (the prior's)."""
    if heading_var > 0 and center is not None:
        p, q = _rotation_blur(np.stack([p, q]), heading_var, center, np.array([fill_p, fill_q]))
    for taps in passes:
        p, q = _convolve_pair(p, q, *_taps_arrays(taps), fill_p, fill_q)
    return p, q


def blur_log_odds(
    log_odds: np.ndarray,
    prior_log_odds: float,
    cov_xy_m2: np.ndarray,
    heading_var_rad2: float,
    resolution_m: float,
    rotation_center_m: tuple[float, float] | np.ndarray | None = None,
    *,
    origin_m: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """The grid ``log_odds`` (``[iy, ix]``) blurred by a pose uncertainty (module doc), float64.

    ``cov_xy_m2``: 2x2 position covariance, m^2. ``heading_var_rad2``: heading variance,
    rad^2, a rotation about ``rotation_center_m`` (world metres; required when the heading
    variance is not 0). ``origin_m``: world coordinates of the grid's lower-left corner.
    ``prior_log_odds``: the world beyond the grid. A zero covariance returns the input.
    """
    lo = np.asarray(log_odds, dtype=np.float64)
    if lo.ndim != 2:
        raise ValueError(f"log_odds must be 2-D, got shape {lo.shape}")
    if np.isnan(lo).any():
        raise ValueError("log_odds contains NaN")
    res = float(resolution_m)
    if not (res > 0 and math.isfinite(res)):
        raise ValueError(f"resolution_m must be positive and finite, got {resolution_m}")
    hv = float(heading_var_rad2)
    if not (hv >= 0 and math.isfinite(hv)):
        raise ValueError(f"heading_var_rad2 must be finite and >= 0, got {heading_var_rad2}")
    passes = position_passes(np.asarray(cov_xy_m2, dtype=np.float64) / (res * res))
    center = None
    if rotation_center_m is not None:
        cxy = np.asarray(rotation_center_m, dtype=np.float64).reshape(2)
        center = ((cxy[0] - origin_m[0]) / res, (cxy[1] - origin_m[1]) / res)
    elif hv > 0:
        raise ValueError("a heading variance needs rotation_center_m")
    if hv > 0 and _rotation_is_identity(lo.shape, hv, center):
        hv = 0.0
    if not passes and hv == 0:
        return lo.copy()
    l0 = float(prior_log_odds)
    p0, q0 = 1.0 / (1.0 + math.exp(-l0)), 1.0 / (1.0 + math.exp(l0))
    p, q = _blur_probabilities(_expit(lo), _expit(-lo), p0, q0, passes, hv, center)
    # the FFT of the heading blur may leave -1e-17 where the truth is 0
    p, q = np.maximum(p, 0.0), np.maximum(q, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(p) - np.log(q)
    return np.clip(out, min(lo.min(), l0), max(lo.max(), l0))


def blur_log_odds_near(
    log_odds: np.ndarray,
    evidence: np.ndarray,
    prior_log_odds: float,
    cov_xy_m2: np.ndarray,
    heading_var_rad2: float,
    resolution_m: float,
    rotation_center_m: tuple[float, float] | np.ndarray | None = None,
    *,
    origin_m: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """:func:`blur_log_odds` computed only around the cells that carry evidence.

    ``evidence`` (bool, the grid's shape) marks every cell whose log-odds may differ from
    ``prior_log_odds``; all others must hold the prior, which the blur keeps (a fixed point).
    The blur is taken over the evidence's bounding box grown by the blur's reach (4 standard
    deviations of the position error, plus 4 of the heading error's arc at the farthest
    evidence cell, plus 2 cells) and the rest of the grid is the prior. Equal to blurring the
    whole grid up to the heading blur's resampling (its polar grid is fitted to the box) and
    to the mass a whole-grid kernel would carry beyond 4 standard deviations; a robot view of
    a few metres in a 25 x 20 m map costs a fraction of the whole grid.
    """
    lo = np.asarray(log_odds, dtype=np.float64)
    mask = np.asarray(evidence, dtype=np.bool_)
    if mask.shape != lo.shape:
        raise ValueError(f"evidence mask {mask.shape} and log_odds {lo.shape} differ in shape")
    out = np.full(lo.shape, float(prior_log_odds))
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return out
    res = float(resolution_m)
    sig_xy = math.sqrt(max(float(np.linalg.eigvalsh(np.asarray(cov_xy_m2, float)).max()), 0.0))
    far = 0.0
    if rotation_center_m is not None:
        c = np.asarray(rotation_center_m, dtype=np.float64).reshape(2)
        cx, cy = (c[0] - origin_m[0]) / res, (c[1] - origin_m[1]) / res
        far = max(
            math.hypot(a - cx, b - cy)
            for a in (cols.min(), cols.max() + 1)
            for b in (rows.min(), rows.max() + 1)
        )
    reach = 4.0 * sig_xy / res + 4.0 * math.sqrt(max(float(heading_var_rad2), 0.0)) * far + 2.0
    pad = int(math.ceil(min(reach, max(lo.shape))))
    h, w = lo.shape
    r0, r1 = max(rows.min() - pad, 0), min(rows.max() + 1 + pad, h)
    c0, c1 = max(cols.min() - pad, 0), min(cols.max() + 1 + pad, w)
    out[r0:r1, c0:c1] = blur_log_odds(
        lo[r0:r1, c0:c1],
        prior_log_odds,
        cov_xy_m2,
        heading_var_rad2,
        res,
        rotation_center_m,
        origin_m=(origin_m[0] + c0 * res, origin_m[1] + r0 * res),
    )
    return out


def _rotation_is_identity(
    shape: tuple[int, int], hv: float, center: tuple[float, float] | None
) -> bool:
    """Whether the farthest cell's arc standard deviation is below a thousandth of a cell."""
    if center is None:
        return True
    h, w = shape
    far = max(math.hypot(a - center[0], b - center[1]) for a in (0, w) for b in (0, h))
    return far * math.sqrt(hv) < 1e-3


def _expit(x: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(-x))`` without overflow warnings (underflows to 0 quietly)."""
    return np.exp(-np.logaddexp(0.0, -x))


def blur_covariance_parts(cov3: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, float]:
    """``(cov_xy_m2, heading_var_rad2)`` of a 3x3 pose covariance (x, y, theta), the standard
    deviations multiplied by ``scale``; the cross terms are dropped (module doc)."""
    c = np.asarray(cov3, dtype=np.float64)
    if c.shape != (3, 3) or not np.all(np.isfinite(c)):
        raise ValueError(f"pose covariance must be a finite 3x3 array, got shape {c.shape}")
    s2 = float(scale) ** 2
    xy = 0.5 * (c[:2, :2] + c[:2, :2].T) * s2
    return xy, max(float(c[2, 2]) * s2, 0.0)


def warm_up_blur() -> None:
    """Compile (or load from numba's cache) the blur's kernels: a heading and a correlated
    position blur of a 6 x 6 grid (0.1 m cells)."""
    lo = np.zeros((6, 6))
    lo[2, 3] = 1.0
    blur_log_odds(lo, 0.0, np.array([[0.01, 0.002], [0.002, 0.02]]), 1e-3, 0.1, (0.3, 0.3))
