"""Batched beam updates of a log-odds occupancy grid (thesis 3.3.2, 3.4.5, Appendix C).

Private numba kernels behind :mod:`framework.beam_update`, which checks every argument.
Grids are flat (``log_odds.reshape(-1)``, cell ``(ix, iy)`` at ``iy * width + ix``). Per
beam, in continuous cell coordinates (distances ``t`` in cells along the beam):

1. free cells, whose whole chord lies before the window start ``uw`` (:mod:`._traverse`);
2. window cells and their surface masses ``m_c`` from a rasterizer: ``exhaustive``
   integrates the piecewise-constant pdf over each chord, ``center_point`` gives each bin's
   whole mass to the cell holding its centre;
3. an update rule on the window cells: ``bayes`` adds ``logit(p_c)`` of the occupancy
   transform ``p_c = 0.5 m_c + 0.5 cum_c``, ``thesis`` is Appendix C's ``computePostDistr``.

Beams are applied in batch order, each seeing the updates of the previous ones. The batch
kernel is compiled without the numba runtime (``_nrt=False``): with it, the reference counts
of the arrays handed to the inlined walkers cost a quarter of the time in atomic increments.
Scratch buffers therefore come from the caller. Window cells live in ``win = (cell, m,
last)``: flat cell indices, surface masses and (centre point) the last bin of each cell.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit

from framework.kernels import _traverse, _two_core
from framework.kernels._traverse import (
    CHORD_EPS,
    MODE_ADD,
    MODE_COMPOSE,
    MODE_RECORD,
    MODE_SET,
    MODE_SUM,
    clamp,
    compose_add,
    fixed_point_bits,
    free_cells_all,
    ray_advance,
    ray_start,
)

EXHAUSTIVE = 0
CENTER_POINT = 1
BAYES = 0
THESIS = 1

FREE_TOL = 1e-9
"""A cell is free when its exit lies at most this many cells past the window start."""

THESIS_MIN_EVIDENCE = 1e-4
"""Appendix C's guard against division by zero (``if(sum < 10e-5) sum = 10e-5``)."""


# numba's cache keys a kernel on its own file only; the kernels below inline _traverse (the
# claim loops also call _two_core), so they close over a digest of those sources and
# recompile when one changes.
def _digest(*modules) -> int:
    return int(hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules))
               .hexdigest()[:12], 16)  # fmt: skip


_TRAVERSE_STAMP = _digest(_traverse)
_CLAIMS_STAMP = _digest(_traverse, _two_core)


@njit(cache=True, nogil=True, inline="always")
def _logit_clipped(p, pmin, pmax):
    """Log-odds of ``p`` clipped to ``[pmin, pmax]``: finite even for p = 0 or 1."""
    p = clamp(p, pmin, pmax)
    return math.log(p / (1.0 - p))


@njit(cache=True, nogil=True, inline="always")
def _cdf(s, cum, masses, b, n, qc):
    """Cumulative surface mass ``F(s)`` at ``s`` cells past the window start (beam ``b``)."""
    if s <= 0.0:
        return 0.0
    x = s / qc
    k = int(x)
    if k >= n:
        return cum[n]
    return cum[k] + (x - k) * masses[b, k]


@njit(cache=True, nogil=True, inline="always")
def exhaustive_walk(masses, b, n, qc, uw, cum, win, width, height, ray, state, t1):
    """Thesis exhaustive method (fig. 3.29): continue the walk over the window ``[uw, uw +
    n*qc]`` (``t1`` its end clipped to the grid); each cell gets ``F(exit) - F(entry)``, so
    the masses telescope to the pdf mass inside the grid. Returns the number of cells."""
    out_f, out_m, _ = win
    te, ix, iy, tmx, tmy = state
    cum[0] = 0.0
    for k in range(n):
        cum[k + 1] = cum[k] + masses[b, k]
    t_end = uw + n * qc
    f_prev = _cdf(te - uw, cum, masses, b, n, qc)
    k = 0
    while te < t1:
        tx = min(tmx, tmy)
        tc = min(tx, t1)
        if tc - te > CHORD_EPS and k < out_f.shape[0]:
            f = cum[n] if tc >= t_end else _cdf(tc - uw, cum, masses, b, n, qc)
            out_f[k] = iy * width + ix
            out_m[k] = f - f_prev
            f_prev = f
            k += 1
        ix, iy, tmx, tmy = ray_advance(ray, tx, ix, iy, tmx, tmy)
        te = tx
        if ix < 0 or iy < 0 or ix >= width or iy >= height:
            break
    return k


@njit(cache=True, nogil=True, inline="always")
def center_point_cells(n, qc, uw, ray, win, width, height):
    """Thesis centre-point method (fig. 3.31): bin ``j``'s whole mass goes to the cell holding
    its centre ``uw + (j + 0.5) * qc``; consecutive bins in one cell form one entry, cells
    outside the grid are skipped. Fills ``win``'s cells and last bins (masses come from
    :func:`group_masses`). Returns ``(k, first)``: the number of cells and the first bin
    inside the grid. The merge is integer-only: a float select compiles to a branch, and
    whether a bin opens a new cell is unpredictable."""
    cx, cy, dx, dy = ray[0], ray[1], ray[2], ray[3]
    out_f, _, out_last = win
    k = -1  # the entry being filled
    prev = -1
    first = n
    for j in range(n):
        u = uw + (j + 0.5) * qc
        ix = int(math.floor(cx + u * dx))
        iy = int(math.floor(cy + u * dy))
        if ix < 0 or iy < 0 or ix >= width or iy >= height:
            prev = -1
            continue
        f = iy * width + ix
        first = min(first, j)
        k += int(f != prev)
        out_f[k] = f
        out_last[k] = j
        prev = f
    return k + 1, first


@njit(cache=True, nogil=True, inline="always")
def centres_inside(n, qc, uw, ray, width, height):
    """Whether every bin centre of the beam lies in the grid: the cell coordinates
    ``c + u d`` are monotone in ``u`` (rounding is), so the first and the last decide."""
    cx, cy, dx, dy = ray[0], ray[1], ray[2], ray[3]
    u0 = uw + 0.5 * qc
    u1 = uw + (n - 1 + 0.5) * qc
    x0, y0 = math.floor(cx + u0 * dx), math.floor(cy + u0 * dy)
    x1, y1 = math.floor(cx + u1 * dx), math.floor(cy + u1 * dy)
    return (min(x0, x1) >= 0 and min(y0, y1) >= 0 and max(x0, x1) < width
            and max(y0, y1) < height)  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def center_point_cells_inside(n, qc, uw, ray, win, width):
    """:func:`center_point_cells` for a beam whose bin centres all lie in the grid
    (:func:`centres_inside`): no bounds checks, unsigned entry indices. Returns the number
    of cells."""
    cx, cy, dx, dy = ray[0], ray[1], ray[2], ray[3]
    out_f, _, out_last = win
    k = 0  # entries so far; the one being filled is k - 1
    prev = -1
    for j in range(n):
        u = uw + (j + 0.5) * qc
        f = int(math.floor(cy + u * dy)) * width + int(math.floor(cx + u * dx))
        k += int(f != prev)
        out_f[np.uint64(k - 1)] = f
        out_last[np.uint64(k - 1)] = j
        prev = f
    return k


@njit(cache=True, nogil=True, inline="always")
def group_masses(masses, b, first, k, win):
    """``win``'s masses: the summed mass (in bin order) of the bins of each centre cell."""
    _, out_m, out_last = win
    a = first
    for c in range(k):
        e = out_last[c]
        m = 0.0
        for j in range(a, e + 1):
            m += masses[b, j]
        out_m[c] = m
        a = e + 1


@njit(cache=True, nogil=True, _nrt=False)
def _bayes_increments(masses, k, pmin, pmax, inc):
    """``inc[c] = logit(clip(0.5 m_c + 0.5 cum_c))`` with ``cum_c`` the running sum of the
    ``k`` window masses. Out of line: each ``log`` call clobbers every vector register, so
    inside the big beam loop it spilled the whole beam state."""
    cum = 0.0
    for c in range(k):
        m = masses[c]
        cum += m
        inc[c] = _logit_clipped(0.5 * m + 0.5 * cum, pmin, pmax)


@njit(cache=True, nogil=True, inline="always")
def _add_clamped(lo, obs, f, x, lmin, lmax, mode):
    """``L_f = clamp(L_f + x)``, or composed into cell ``f``'s map (``MODE_COMPOSE``), or
    added to its sum (``MODE_SUM``: ``+ 0.0`` turns a ``-0.0`` increment into ``+0.0``, so
    an updated cell's sum never keeps the ``-0.0`` that marks it untouched)."""
    if mode == MODE_SUM:
        lo[f] = lo[f] + (x + 0.0)
    elif mode == MODE_COMPOSE:
        compose_add(lo, f, x, lmin, lmax)
    else:
        lo[f] = clamp(lo[f] + x, lmin, lmax)
        obs[f] = True


@njit(cache=True, nogil=True, inline="always")
def _bayes_direct(lo, obs, width, win, k, pmin, pmax, lmin, lmax, inc, mode):
    """Cell-wise binary Bayes (3.19) in log-odds: ``L_c += logit(p_c)``, clamped."""
    out_f, out_m, _ = win
    _bayes_increments(out_m, k, pmin, pmax, inc)
    for c in range(k):
        _add_clamped(lo, obs, out_f[c], inc[c], lmin, lmax, mode)


@njit(cache=True, nogil=True, inline="always")
def _memo_for_row(masses, b, n, memo):
    """Make the increment memo describe beam ``b``'s pdf: a no-op when it equals the last
    one (a scan usually shares one sensor model), else reset it."""
    _, valid, row, cum, memo_n = memo
    same = memo_n[0] == n
    j = 0
    while same and j < n:
        same = masses[b, j] == row[j]
        j += 1
    if same:
        return
    cum[0] = 0.0
    for j in range(n):
        row[j] = masses[b, j]
        cum[j + 1] = cum[j] + masses[b, j]
    valid[:] = 0
    memo_n[0] = n


@njit(cache=True, nogil=True, inline="always")
def _bayes_center_memo(lo, obs, width, win, k, masses, b, n, pmin, pmax, lmin, lmax, memo,
                       mode):  # fmt: skip
    """``bayes`` after ``center_point`` when no bin was cut off before the grid: cell ``c``
    holds bins ``a..e``, so ``m_c`` (their sum in bin order) and ``cum_c`` (the prefix sum of
    the bins up to ``e``) and therefore its increment depend on ``(a, e)`` and the pdf only.
    Increments are memoised per ``(a, e)``: a scan pays a few logarithms, not one per cell.
    ``memo = (inc, valid, row, cum, n)``, keyed ``a * len(row) + e``."""
    _memo_for_row(masses, b, n, memo)
    memo_inc, memo_valid, memo_row, memo_cum, _ = memo
    out_f, _, out_last = win
    stride = memo_row.shape[0]
    a = 0
    for c in range(k):
        e = out_last[c]
        key = a * stride + e
        if memo_valid[key] == 0:
            m = 0.0
            for j in range(a, e + 1):
                m += masses[b, j]
            memo_inc[key] = _logit_clipped(0.5 * m + 0.5 * memo_cum[e + 1], pmin, pmax)
            memo_valid[key] = 1
        _add_clamped(lo, obs, out_f[c], memo_inc[key], lmin, lmax, mode)
        a = e + 1


_LN2 = math.log(2.0)
_SQRT2_BITS = 0x3FF6A09E667F3BCD
"""The float64 bit pattern of sqrt(2): mantissas above it are halved (exponent + 1)."""
_SMALLEST_ODDS = 1e-300
"""Odds from here up are normal floats: :func:`_logs` reads their logarithm from the bits."""


@njit(cache=True, nogil=True, inline="always", fastmath=True)
def _exp_bounded(x):
    """``e^x`` for ``|x| <= 40``: ``e^(x/64)`` by its Taylor series to degree 9 (``|x/64| <=
    0.625``), squared six times; relative error below 2e-7. Plain arithmetic, so the loops
    calling it vectorise (libm's ``exp`` does not)."""
    y = x * (1.0 / 64.0)
    p = 1.0 + y * (1.0 + y * (1.0 / 2.0 + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y * (
        1.0 / 120.0 + y * (1.0 / 720.0 + y * (1.0 / 5040.0 + y * (1.0 / 40320.0 + y * (
            1.0 / 362880.0)))))))))  # fmt: skip
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    return p * p


@njit(cache=True, nogil=True, _nrt=False, fastmath=True, error_model="numpy")
def _scaled_sigmoids(x, m, k):
    """``x[c] = m[c] * sigmoid(x[c])`` for ``c < k`` and ``|x[c]| <= 40`` (the caller takes
    libm's ``exp`` for a window with a log-odds beyond): the posterior ``P_c m_c`` from the
    prior's log-odds, to a relative 2e-7."""
    for c in range(k):
        x[c] = m[c] / (1.0 + _exp_bounded(-x[c]))


@njit(cache=True, nogil=True, _nrt=False, fastmath=True, error_model="numpy")
def _logs(x, scratch, k):
    """``x[c] = log(x[c])`` for positive normal ``x[c]``, ``c < k`` (``scratch``: ``k``
    float64): exponent and mantissa from the bits (mantissa in ``[sqrt(1/2), sqrt(2))``),
    ``log`` of the mantissa by the ``atanh`` series to degree 15 (error below 1e-12)."""
    bits = x.view(np.int64)
    for c in range(k):
        b = bits[c]
        mant = (b & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000
        big = mant > _SQRT2_BITS
        bits[c] = mant - (np.int64(1) << 52) * big
        scratch[c] = ((b >> 52) & 0x7FF) - 1023 + big
    for c in range(k):
        m = x[c]
        t = (m - 1.0) / (m + 1.0)
        t2 = t * t
        x[c] = scratch[c] * _LN2 + t * (2.0 + t2 * (2.0 / 3.0 + t2 * (2.0 / 5.0 + t2 * (
            2.0 / 7.0 + t2 * (2.0 / 9.0 + t2 * (2.0 / 11.0 + t2 * (2.0 / 13.0 + t2 * (
                2.0 / 15.0))))))))  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _thesis_rule(lo, obs, width, win, k, pmin, pmax, lmin, lmax, post, scratch):
    """Appendix C ``computePostDistr``: posterior ``P_c m_c`` of the window cells (every prior
    read before any write, as ``setPriorDistr`` does), normalised with the ``1e-4`` guard,
    occupancy transform of the posterior, written over the cells.

    With ``Q_c = P_c m_c``, its running sum ``C_c`` and the guarded total ``S``, the
    transformed posterior is ``p_c = (Q_c + C_c) / 2S`` and its odds ``(Q_c + C_c) / (2S -
    Q_c - C_c)``: one division per cell, no normalisation pass; the odds are clipped to
    those of ``[pmin, pmax]`` (a zero denominator, all the mass in the last cell, gives
    ``inf``: ``pmax``). The sigmoids and logarithms are computed in vectorised passes over
    the window (:func:`_scaled_sigmoids`, :func:`_logs`); a window with a prior beyond +-40
    log-odds, or a clamp whose odds can go subnormal (below 1e-300), takes libm's ``exp`` or
    ``log`` instead (the posterior is normalised, so the sigmoid of a tiny prior matters
    relative to its neighbours'). The sums stay in order, outside ``fastmath``. Inlined into
    the batch kernel (libm is called only on those rare windows' paths): out of line it cost
    5 % of the ``thesis`` runs and, by the kernel's layout, of ``bayes`` ones too (390 ->
    372 and 280 -> 266 ns a beam, medians of five processes); the two vectorised passes stay
    out of line, as inlined they lose ``fastmath`` (404 ns). ``post`` and ``scratch``: ``k``
    float64 each."""
    out_f, out_m, _ = win
    beyond = False  # a prior past +-40 log-odds: its sigmoid needs libm's exp
    for c in range(k):
        v = lo[out_f[c]]
        post[c] = v
        beyond |= abs(v) > 40.0
    if beyond:
        for c in range(k):
            post[c] = out_m[c] / (1.0 + math.exp(-post[c]))
    else:
        _scaled_sigmoids(post, out_m, k)
    s = 0.0
    for c in range(k):
        s += post[c]
    two_s = 2.0 * max(s, THESIS_MIN_EVIDENCE)
    odds_min = pmin / (1.0 - pmin)
    odds_max = pmax / (1.0 - pmax)
    cum = 0.0
    for c in range(k):
        q = post[c]
        cum += q
        post[c] = clamp((q + cum) / (two_s - q - cum), odds_min, odds_max)
    if odds_min >= _SMALLEST_ODDS:
        _logs(post, scratch, k)
    else:  # the clamp lets odds go subnormal, where the exponent bits do not give the log
        for c in range(k):
            post[c] = math.log(post[c])
    for c in range(k):
        f = out_f[c]
        lo[f] = clamp(post[c], lmin, lmax)
        obs[f] = True


def window_capacity(max_bins: int, qc: float, width: int, height: int) -> int:
    """Upper bound on the window cells of one beam: a segment of ``L`` cells crosses at most
    ``L (|dx| + |dy|) + 3 <= 1.5 L + 3`` cells, never more than ``width + height``."""
    bound = min(float(width + height), 1.5 * max_bins * qc + 3.0)
    return max(max_bins, int(bound)) + 1


@njit(cache=True, nogil=True, inline="always")
def _beam_frame(ox, oy, res, bin_width, x, y, angle, window_start, n, rasterizer):
    """Beam in cell coordinates: ``(cx, cy, dx, dy, uw, qc, u_free, t_hi)``; the walk goes to
    the window end (``exhaustive``) or just past the free limit (``center_point``). Free
    cells end at the window start (``exhaustive``) or at the first bin centre
    (``center_point``: a cell the beam leaves before bin 0's centre holds no centre, gets no
    mass, and is free space in front of the surface, as Appendix C's sampling makes it)."""
    qc = bin_width / res
    dx, dy, uw, u_free, t_hi = _beam_window(qc, angle, window_start / res, n, rasterizer)
    return (x - ox) / res, (y - oy) / res, dx, dy, uw, qc, u_free, t_hi


@njit(cache=True, nogil=True, inline="always")
def _beam_window(qc, angle, uw, n, rasterizer):
    """The part of :func:`_beam_frame` that is not the origin: ``(dx, dy, uw, u_free,
    t_hi)``."""
    u_free = uw + FREE_TOL if rasterizer == EXHAUSTIVE else uw + 0.5 * qc + FREE_TOL
    t_hi = uw + n * qc if rasterizer == EXHAUSTIVE else u_free
    return math.cos(angle), math.sin(angle), uw, u_free, t_hi


@njit(cache=True, nogil=True, inline="always")
def _split_scratch(fs, ks, max_bins):
    """Views of the caller's scratch: ``(win, post, cum, memo)``. Layout, with ``cap =
    window_capacity(...)`` and ``mb = max_bins + 1``: ``fs`` float64 ``[m, post, cum: cap
    each | memo inc: mb^2 | memo row, memo cum: mb each]``, ``ks`` int64 ``[cell, (unused),
    last: cap each | memo valid: mb^2 | memo n: 1]``."""
    mb = max_bins + 1
    cap = (fs.shape[0] - mb * mb - 2 * mb) // 3
    fm = 3 * cap + mb * mb
    km = 3 * cap + mb * mb
    win = (ks[:cap], fs[:cap], ks[2 * cap : 3 * cap])
    memo = (fs[3 * cap : fm], ks[3 * cap : km], fs[fm : fm + mb], fs[fm + mb :], ks[km:])
    return win, fs[cap : 2 * cap], fs[2 * cap : 3 * cap], memo


@njit(cache=True, nogil=True, inline="always")
def beam_body(target, win, post, cum, memo, bits, masses, b, n, cx, cy, dx, dy, uw, qc, u_free,
              t_hi, pmin, pmax, lmin, lmax, rasterizer, rule):  # fmt: skip
    """One beam of the batch kernel (its frame from :func:`_beam_window`, cell coordinates):
    free cells, window cells, rule. Returns its cell updates. The second core runs it
    unchanged on its share of a batch, with composed maps as the grid (``MODE_COMPOSE``)."""
    lo, obs, mode, _, _, _, _, _, width, height = target
    total = 0
    t1, ray, state = ray_start(cx, cy, dx, dy, 0.0, t_hi, width, height)
    inside = state[0] < t1
    if inside:
        nf, inside, state = free_cells_all(target, ray, state, t1, bits, u_free)
        total += nf
    k = 0
    first = 0
    if rasterizer == CENTER_POINT:
        if centres_inside(n, qc, uw, ray, width, height):
            k = center_point_cells_inside(n, qc, uw, ray, win, width)
        else:
            k, first = center_point_cells(n, qc, uw, ray, win, width, height)
        if rule == THESIS or first > 0:
            group_masses(masses, b, first, k, win)
    elif inside:
        k = exhaustive_walk(masses, b, n, qc, uw, cum, win, width, height, ray, state, t1)
    total += k
    if rule == THESIS:
        _thesis_rule(lo, obs, width, win, k, pmin, pmax, lmin, lmax, post, cum)
    elif rasterizer == CENTER_POINT and first == 0:
        _bayes_center_memo(lo, obs, width, win, k, masses, b, n, pmin, pmax, lmin, lmax, memo,
                           mode)  # fmt: skip
    else:
        _bayes_direct(lo, obs, width, win, k, pmin, pmax, lmin, lmax, post, mode)
    return total


def _make_batch_kernel(stamp, sums):
    """The batch kernel onto a grid (``sums`` False) or into summed increments (True): one
    body, two functions (``sums`` is a constant of each, and enters its cache key as
    ``stamp`` does). numba prunes the ``if sums`` branches; the walkers' ``mode ==
    MODE_SUM`` arms stay in its code, for LLVM to fold (``mode`` is one of two other
    constants there): the one-core kernel ran as fast as before this mode existed, where a
    runtime flag cost it 3 %, and reading the grid's shape from ``log_odds`` instead of
    ``observed`` 18 % (by what LLVM made of it; not understood)."""

    # error_model="numpy": no zero-division branch per division; every divisor is checked
    # non-zero before the call (resolution > 0, 1 - p with p clipped below 1, s >= 1e-4)
    @njit(cache=True, nogil=True, _nrt=False, error_model="numpy")
    def apply_beams_kernel(log_odds, observed, origins, angles, window_start, masses, n_bins,
                           ox, oy, res, bin_width, free_value, pmin, pmax, lmin, lmax,
                           rasterizer, rule, fs, ks):  # fmt: skip
        """Apply every beam in order to the grid ``log_odds``/``observed`` (2-D, C order);
        returns the number of cell updates. ``free_value`` is
        ``logit(clip(free_probability))``; ``fs``/``ks`` are scratch (:func:`_split_scratch`).
        A 3-D ``log_odds`` (height, width, 3) holds composed maps (``bayes`` only, see
        :func:`._traverse.compose_add`): the beams are composed into them, to be applied to
        a grid by :func:`._two_core.merge_composed`. The ``sums`` kernel
        (:data:`sum_beams_kernel`) adds the beams' increments to the 2-D ``log_odds`` of
        summed increments instead (``bayes`` only, ``MODE_SUM``, started at ``-0.0``;
        unclamped: ``lmin``/``lmax`` are not used), to be added to a grid by
        :func:`._two_core.merge_increments`; its ``observed`` is not used (pass an empty
        one). Returns -1 (nothing done) for sums with ``thesis``."""
        if stamp < 0:
            return -1
        if sums:
            if rule != BAYES:
                return -1
            height, width = log_odds.shape
            obs = observed
        else:
            height, width = observed.shape
            obs = observed.reshape(width * height)
        lo = log_odds.reshape(log_odds.size)
        win, post, cum, memo = _split_scratch(fs, ks, masses.shape[1])
        memo[4][0] = -1
        bits = fixed_point_bits(width, height)
        # free cells in float32, the grid's own precision: the column loop needs no
        # conversions (two float32 summed and rounded once give the float64 sum rounded)
        mode = MODE_ADD if rule == BAYES else MODE_SET
        if log_odds.ndim == 3:
            mode = MODE_COMPOSE
        elif sums:
            mode = MODE_SUM
        value = np.float32(free_value if rule == BAYES else clamp(free_value, lmin, lmax))
        if sums:
            value += np.float32(0.0)  # -0.0 -> +0.0: MODE_SUM's untouched cells hold -0.0
        target = (lo, obs, mode, value, np.float32(lmin), np.float32(lmax), ks[:0], ks[:0],
                  width, height)  # fmt: skip
        total = 0
        qc = bin_width / res
        last_x = last_y = last_cx = last_cy = math.nan
        for b in range(angles.shape[0]):
            n = n_bins[b]
            x, y = origins[b, 0], origins[b, 1]
            if x != last_x or y != last_y:
                # the beams of a scan share their origin: divide once per origin
                last_x, last_y = x, y
                last_cx, last_cy = (x - ox) / res, (y - oy) / res
            dx, dy, uw, u_free, t_hi = _beam_window(qc, angles[b], window_start[b] / res, n,
                                                    rasterizer)  # fmt: skip
            cx, cy = last_cx, last_cy
            total += beam_body(target, win, post, cum, memo, bits, masses, b, n, cx, cy, dx,
                               dy, uw, qc, u_free, t_hi, pmin, pmax, lmin, lmax, rasterizer,
                               rule)  # fmt: skip
        return total

    return apply_beams_kernel


def _make_kernels(stamp):
    """Build the batch kernels; ``stamp`` only enters their cache key (see above)."""

    @njit(cache=True, nogil=True, _nrt=False)
    def rasterize_one(ox, oy, res, width, height, x, y, angle, window_start, masses, n,
                      bin_width, rasterizer, want_window, out_ix, out_iy, out_f, out_m,
                      out_last, cum, dummy_lo, dummy_obs):  # fmt: skip
        """One beam (``masses`` of shape ``(1, >= n)``), no grid written: the window cells
        and masses (``want_window``) or the free cells, from the walkers of the batch kernel.
        ``out_*`` need ``width + height + n + 2`` entries, ``cum`` ``n + 1``."""
        if stamp < 0:
            return -1
        cx, cy, dx, dy, uw, qc, u_free, t_hi = _beam_frame(
            ox, oy, res, bin_width, x, y, angle, window_start, n, rasterizer)  # fmt: skip
        t1, ray, state = ray_start(cx, cy, dx, dy, 0.0, t_hi, width, height)
        win = (out_f, out_m, out_last)
        nf = 0
        inside = state[0] < t1
        if inside:
            zero = np.float32(0.0)
            target = (dummy_lo, dummy_obs, MODE_RECORD, zero, zero, zero, out_ix, out_iy,
                      width, height)  # fmt: skip
            nf, inside, state = free_cells_all(
                target, ray, state, t1, fixed_point_bits(width, height), u_free)  # fmt: skip
        if not want_window:
            return nf
        k = 0
        if rasterizer == CENTER_POINT:
            k, first = center_point_cells(n, qc, uw, ray, win, width, height)
            group_masses(masses, 0, first, k, win)
        elif inside:
            k = exhaustive_walk(masses, 0, n, qc, uw, cum, win, width, height, ray, state, t1)
        for c in range(k):
            out_ix[c] = out_f[c] % width
            out_iy[c] = out_f[c] // width
        return k

    return _make_batch_kernel(stamp, False), _make_batch_kernel(stamp, True), rasterize_one


def _make_claim_loop(stamp, sums):
    """A core's side of a balanced two-core batch as one call (:func:`._two_core.claim`): the
    batch kernel onto the grid (``sums`` False) or into summed increments (True) on each
    claim, then the end of the batch up to the second core's half of the merge. The kernels
    are this module's globals, not closure values: numba's cache key pickles those, and a
    dispatcher pickles with an identity new in every process (never a cache hit)."""

    @njit(cache=True, nogil=True, _nrt=False, error_model="numpy")
    def claim_loop(sync, side, max_waits, log_odds, observed, origins, angles, window_start,
                   masses, n_bins, ox, oy, res, bin_width, free_value, pmin, pmax, lmin, lmax,
                   rasterizer, rule, fs, ks, inc, exact_cells):  # fmt: skip
        """Core ``side``'s whole part of a balanced batch, the GIL released throughout:
        claim beams and apply them with the batch kernel (same arguments after
        ``max_waits``; counts summed into ``sync``) until none is left, then arrive (the
        second core having published its split) and meet the other core
        (:func:`._two_core.meet`); the caller (side 0) then merges its half of the box
        (``inc``: the private sums; ``exact_cells``: :func:`._two_core.merge_box`) and waits
        for the second core's half, which that core merges on return. Returns a status:
        ``FINISH_DONE``; ``FINISH_CLOSED`` (the caller: the second core never started);
        ``FINISH_ABORTED``; ``FINISH_WAITING`` after ``max_waits`` claims or reads of a flag
        found it had to wait, and ``CLAIM_AGAIN`` after each claim when the cores take
        turns: call again, it carries on from the phase reached. As Python, each core spent
        8-15 us between claims (the claim's lock, the slices, the kernel's dispatch), about
        six times a batch, and 60 us from its last beam to the next kernel of the end."""
        if stamp < 0:
            return _two_core.FINISH_ABORTED
        if sync[_two_core.SYNC_PHASE + side] == 0:
            count = _two_core.SYNC_CALLER_COUNT if side == 0 else _two_core.SYNC_COUNT
            waits = 0
            while True:
                b0, b1 = _two_core.claim(sync, side)
                if b0 == _two_core.CLAIM_NONE:
                    break
                if b0 == _two_core.CLAIM_WAIT:
                    waits += 1
                    if waits >= max_waits:
                        return _two_core.FINISH_WAITING
                    continue
                if sums:
                    sync[count] += sum_beams_kernel(
                        log_odds, observed, origins[b0:b1], angles[b0:b1], window_start[b0:b1],
                        masses[b0:b1], n_bins[b0:b1], ox, oy, res, bin_width, free_value,
                        pmin, pmax, lmin, lmax, rasterizer, rule, fs, ks)  # fmt: skip
                else:
                    sync[count] += apply_beams_kernel(
                        log_odds, observed, origins[b0:b1], angles[b0:b1], window_start[b0:b1],
                        masses[b0:b1], n_bins[b0:b1], ox, oy, res, bin_width, free_value,
                        pmin, pmax, lmin, lmax, rasterizer, rule, fs, ks)  # fmt: skip
                if sync[_two_core.SYNC_TURN] >= 0:
                    return _two_core.CLAIM_AGAIN
            if side == 0:
                if _two_core.close_unless_started(sync):
                    return _two_core.FINISH_CLOSED
            else:  # final once this core's claims are; published by meet's release store
                sync[_two_core.SYNC_SPLIT] = _two_core.unpack_claims(
                    _two_core.load_acquire(sync, _two_core.SYNC_CLAIMS))[1]  # fmt: skip
        if side == 1:
            return _two_core.meet(sync, 1, max_waits)
        height, width = log_odds.shape
        flat = inc.reshape(inc.size)
        return _two_core.finish_increments(
            sync, origins, window_start, n_bins, bin_width, ox, oy, res, exact_cells,
            log_odds.reshape(log_odds.size), observed.reshape(observed.size).view(np.uint8),
            flat, flat.view(np.uint32), width, height, np.float32(lmin), np.float32(lmax),
            max_waits)  # fmt: skip

    return claim_loop


apply_beams_kernel, sum_beams_kernel, rasterize_one = _make_kernels(_TRAVERSE_STAMP)
grid_claim_loop = _make_claim_loop(_CLAIMS_STAMP, False)
sums_claim_loop = _make_claim_loop(_CLAIMS_STAMP, True)


SPLIT_SAMPLES = 1024
"""Beams :func:`split_by_cost` looks at in a larger batch (every ``n // 1024``-th)."""


@njit(cache=True, nogil=True, inline="always")
def _beam_work(window_start, n_bins, bin_width, fixed, per_m, b):
    """Estimated work of beam ``b`` in cell updates: ``fixed`` plus ``per_m`` cells per
    metre up to its window's end."""
    return fixed + per_m * max(window_start[b] + n_bins[b] * bin_width, 0.0)


@njit(cache=True, nogil=True)
def split_by_cost(window_start, n_bins, bin_width, res, fixed, per_cell, share):
    """Split a batch by its beams' estimated work (:func:`_beam_work`, ``per_cell`` cells
    per cell of ``res`` metres): returns ``(split, work of beams 0:split, total work)``,
    ``split`` the first beam at which the running work passes ``share`` of the total (``n``
    if none). A batch of more than :data:`SPLIT_SAMPLES` beams is estimated from every ``s
    = n // SPLIT_SAMPLES``-th beam (each standing for ``s``), so the split falls on a
    multiple of ``s``: about 2 us for 18 000 beams, where summing every beam took 20 us
    and numpy's temporaries 100 us."""
    n = window_start.shape[0]
    s = max(1, n // SPLIT_SAMPLES)
    per_m = per_cell / res
    total = 0.0
    for b in range(0, n, s):
        total += min(s, n - b) * _beam_work(window_start, n_bins, bin_width, fixed, per_m, b)
    target = share * total
    acc = 0.0
    for b in range(0, n, s):
        w = min(s, n - b) * _beam_work(window_start, n_bins, bin_width, fixed, per_m, b)
        if acc + w > target:
            return b, acc, total
        acc += w
    return n, acc, total
