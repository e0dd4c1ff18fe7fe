"""Two-core beam updates by spatial tiles, race-free and bit-identical to one core.

The grid is cut at a column border ``split``: tile 0 owns the cells with ``ix < split``,
tile 1 the others. Each tile's worker goes through *every* beam of the batch in batch
order and applies only the updates of the cells it owns. Every cell therefore receives
exactly the updates the one-core kernel gives it, in the same order, computed by the same
arithmetic: the grid is bit-identical to one core's, clamped or not, for ``bayes`` (a
cell's increment depends on its beam only). No cell is written by both workers, so there
is no race and no merge.

A beam whose conservative column range (``ranges``, :func:`plan_split`) lies inside one
tile runs the one-core body (:func:`._beam_update.beam_body`) unchanged on that tile's
worker and is skipped by the other. A beam crossing the cut runs on both, each with writes
restricted to its own cells; the walk is the one-core walk, cell for cell:

* the Amanatides & Woo parts are walked in full, writing only owned cells;
* the column stepper's state at column ``j`` is integer arithmetic (``Y0 + j dY``), so a
  worker jumps to the first column of its tile and stops at the last without walking the
  others, and still leaves the columns in exactly the state one core does;
* window cells are computed in full (a few cells) and written where owned; a worker whose
  tile the window's conservative range misses skips the window.

``thesis`` couples the window cells of a beam (the posterior is normalised over them, from
their priors), so a beam whose window may straddle the cut is a *barrier*: the caller runs
the beams before it on both tiles, then the barrier beam on one core, then goes on. That
keeps every cell's updates in batch order, so ``thesis`` is bit-identical too.

Tile 1 works on a private copy of its part of the grid (its bounding box, copied in and
back by the caller): the two tiles' cells share a cache line in every row at the cut (64
cells of ``observed``, 16 of ``log_odds``), and writing those lines from two cores cost
more than a third of the two-core CPU time (measured: 9.4 ms against 6.8 ms).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from numba import njit

from framework.kernels import _beam_update, _traverse
from framework.kernels._beam_update import (
    BAYES,
    CENTER_POINT,
    THESIS,
    _bayes_increments,
    _beam_window,
    _logit_clipped,
    _memo_for_row,
    _split_scratch,
    _thesis_rule,
    beam_body,
    center_point_cells,
    center_point_cells_inside,
    centres_inside,
    exhaustive_walk,
    group_masses,
)
from framework.kernels._traverse import (
    CHORD_EPS,
    COLUMN_MARGIN,
    COLUMN_MIN_MINOR,
    MODE_ADD,
    MODE_SET,
    _axes,
    _columns_add,
    _columns_set,
    clamp,
    column_count,
    column_setup,
    fixed_point_bits,
    ray_advance,
)
from framework.kernels._traverse import ray_start as _ray_start

# numba's cache keys a kernel on its own file only; these inline both kernel modules
_STAMP = int(
    hashlib.sha256(
        Path(_traverse.__file__).read_bytes() + Path(_beam_update.__file__).read_bytes()
    ).hexdigest()[:12],
    16,
)


RANGE_TOL = 1e-6
"""Cells a beam's column range is widened by: the walkers put a point at most about
``1e-10`` cells (rounding, ``CHORD_EPS`` snapping) from where ``c + t d`` puts it."""


@njit(cache=True, nogil=True, inline="always")
def _touch(lo, obs, mode, value, lmin, lmax, f):
    """One free-cell update, as the one-core walkers do it."""
    if mode == MODE_ADD:
        lo[f] = clamp(lo[f] + value, lmin, lmax)
    else:
        lo[f] = value
    obs[f] = True


@njit(cache=True, nogil=True, inline="always")
def _free_walk_owned(target, ray, state, t1, t_stop, u_free, x_lo, x_hi):
    """:func:`._traverse.free_walk` (add or set modes) writing and counting only the cells
    with ``x_lo <= ix < x_hi``; the walk itself, and the state returned, are the same."""
    lo, obs, mode, value, lmin, lmax, _, _, width, height = target
    te, ix, iy, tmx, tmy = state
    n = 0
    while te < t1:
        tx = min(tmx, tmy)
        if te >= t_stop or tx > u_free:
            return n, True, (te, ix, iy, tmx, tmy)
        if min(tx, t1) - te > CHORD_EPS and x_lo <= ix < x_hi:
            _touch(lo, obs, mode, value, lmin, lmax, iy * width + ix)
            n += 1
        ix, iy, tmx, tmy = ray_advance(ray, tx, ix, iy, tmx, tmy)
        te = tx
        if ix < 0 or iy < 0 or ix >= width or iy >= height:
            return n, False, (te, ix, iy, tmx, tmy)
    return n, False, (te, ix, iy, tmx, tmy)


@njit(cache=True, nogil=True, inline="always")
def _minor_range(big_y, d_y, k, bits, x_lo, x_hi):
    """Columns ``[j0, j1)`` of a y-major run (rows are ``ix`` here) that may hold a cell with
    ``x_lo <= ix < x_hi``: the minor coordinate at column ``j``'s far border is ``(Y0 + j
    dY) / 2**bits`` and a column's cells are within a row of it and of the previous border;
    two rows and two columns of margin, the exact test is per cell."""
    if d_y == 0:
        return 0, k
    scale = float(1 << bits)
    ja = ((x_lo - 2) * scale - big_y) / d_y
    jb = ((x_hi + 2) * scale - big_y) / d_y
    lo_j = min(ja, jb) - 2.0
    hi_j = max(ja, jb) + 3.0
    j0 = int(max(0.0, min(float(k), lo_j)))
    j1 = int(max(0.0, min(float(k), hi_j)))
    return j0, j1


@njit(cache=True, nogil=True, inline="always")
def _columns_minor_owned(target, j0, j1, walk, base, step, r_in0, x_lo, x_hi):
    """The columns ``j0 <= j < j1`` of a y-major run, cells written where ``x_lo <= ix <
    x_hi``: the cells of :func:`._traverse._columns_add` (entry row, then exit row if it
    differs), recomputed from the integer state of each column."""
    lo, obs, mode, value, lmin, lmax, _, _, _, _ = target
    big_y, d_y, out_add, next_add, bits = walk
    n = 0
    for j in range(j0, j1):
        y = big_y + j * d_y
        r_in = r_in0 if j == 0 else (y - d_y + next_add) >> bits
        r_out = (y + out_add) >> bits
        col = base + j * step
        if x_lo <= r_in < x_hi:
            _touch(lo, obs, mode, value, lmin, lmax, col + r_in)
            n += 1
        if r_out != r_in and x_lo <= r_out < x_hi:
            _touch(lo, obs, mode, value, lmin, lmax, col + r_out)
            n += 1
    return n


@njit(cache=True, nogil=True, inline="always")
def _free_columns_owned(target, ray, state, bits, t_lim, x_lo, x_hi):
    """:func:`._traverse.free_columns` restricted to the owned cells: the same columns and
    end state, but only the owned columns are stepped through."""
    lo, obs, mode, value, lmin, lmax, _, _, width, height = target
    cx, cy, _, _, sx, sy, xo, yo, idx, idy = ray
    te = state[0]
    (x_major, maj, r_in, s_maj, off, c_maj, c_min, inv_maj, d_min, size_maj, size_min, st_maj,
     st_min, tm_min) = _axes(ray, state, width, height)  # fmt: skip
    if abs(d_min) < COLUMN_MIN_MINOR:
        return 0, state
    if tm_min - te <= CHORD_EPS:
        r_in += 1 if d_min > 0.0 else -1
    k = column_count(maj, s_maj, off, c_maj, inv_maj, ray[2] if x_major else ray[3], t_lim,
                     size_maj)  # fmt: skip
    if k == 0:
        return 0, state
    t_first = (maj + off - c_maj) * inv_maj
    big_y, d_y, out_add, next_add = column_setup(c_min + t_first * d_min, d_min, inv_maj, bits)
    y_last = big_y + (k - 1) * d_y
    lowest = (min(big_y, y_last) + min(out_add, next_add)) >> bits
    highest = (max(big_y, y_last) + max(out_add, next_add)) >> bits
    if lowest < 0 or highest >= size_min or r_in < 0 or r_in >= size_min:
        return 0, state
    walk = (big_y, d_y, out_add, next_add, bits)
    base, step = maj * st_maj, s_maj * st_maj
    n = 0
    if x_major:
        # column j is ix = maj + j s_maj: whole columns are owned or not
        if s_maj > 0:
            j0, j1 = max(0, x_lo - maj), min(k, x_hi - maj)
        else:
            j0, j1 = max(0, maj - x_hi + 1), min(k, maj - x_lo + 1)
        if j0 < j1:
            r0 = r_in if j0 == 0 else (big_y + (j0 - 1) * d_y + next_add) >> bits
            sub = (big_y + j0 * d_y, d_y, out_add, next_add, bits)
            b0 = base + j0 * step
            if mode == MODE_ADD:
                n, _ = _columns_add(lo, obs, j1 - j0, sub, b0, step, r0, st_min, value, lmin,
                                    lmax)  # fmt: skip
            else:
                n, _ = _columns_set(lo, obs, j1 - j0, sub, b0, step, r0, st_min, value)
    else:
        j0, j1 = _minor_range(big_y, d_y, k, bits, x_lo, x_hi)
        n = _columns_minor_owned(target, j0, j1, walk, base, step, r_in, x_lo, x_hi)
    # the state after the last column, as the one-core stepper leaves it
    r_in = (y_last + next_add) >> bits
    maj += k * s_maj
    te = (maj - s_maj + off - c_maj) * inv_maj
    ix, iy = (maj, r_in) if x_major else (r_in, maj)
    tmx = (ix + xo - cx) * idx if sx != 0 else math.inf
    tmy = (iy + yo - cy) * idy if sy != 0 else math.inf
    return n, (te, ix, iy, tmx, tmy)


@njit(cache=True, nogil=True, inline="always")
def _free_cells_owned(target, ray, state, t1, bits, u_free, x_lo, x_hi):
    """:func:`._traverse.free_cells_all` with the owned walkers."""
    t0, _, _, tmx, tmy = state
    dx, dy = ray[2], ray[3]
    t_first = tmx if abs(dx) >= abs(dy) else tmy
    nf = 0
    if not (t0 == 0.0 and t_first > CHORD_EPS):
        t_stop = t_first if t_first > t0 else math.inf
        nf, inside, state = _free_walk_owned(target, ray, state, t1, t_stop, u_free, x_lo, x_hi)
        if not (inside and state[0] >= t_stop):
            return nf, inside, state
    n, state = _free_columns_owned(target, ray, state, bits, min(u_free, t1 - COLUMN_MARGIN),
                                   x_lo, x_hi)  # fmt: skip
    nf += n
    n, inside, state = _free_walk_owned(target, ray, state, t1, math.inf, u_free, x_lo, x_hi)
    return nf + n, inside, state


@njit(cache=True, nogil=True, inline="always")
def _bayes_memo_owned(lo, obs, width, win, k, masses, b, n, pmin, pmax, lmin, lmax, memo, x_lo,
                      x_hi):  # fmt: skip
    """:func:`._beam_update._bayes_center_memo` written where ``x_lo <= ix < x_hi``;
    returns the owned window cells."""
    _memo_for_row(masses, b, n, memo)
    memo_inc, memo_valid, memo_row, memo_cum, _ = memo
    out_f, _, out_last = win
    stride = memo_row.shape[0]
    a = 0
    owned = 0
    for c in range(k):
        e = out_last[c]
        key = a * stride + e
        if memo_valid[key] == 0:
            m = 0.0
            for j in range(a, e + 1):
                m += masses[b, j]
            memo_inc[key] = _logit_clipped(0.5 * m + 0.5 * memo_cum[e + 1], pmin, pmax)
            memo_valid[key] = 1
        f = out_f[c]
        if x_lo <= f % width < x_hi:
            lo[f] = clamp(lo[f] + memo_inc[key], lmin, lmax)
            obs[f] = True
            owned += 1
        a = e + 1
    return owned


@njit(cache=True, nogil=True, inline="always")
def _bayes_direct_owned(lo, obs, width, win, k, pmin, pmax, lmin, lmax, inc, x_lo, x_hi):
    """:func:`._beam_update._bayes_direct` written where ``x_lo <= ix < x_hi``; returns the
    owned window cells."""
    out_f, out_m, _ = win
    _bayes_increments(out_m, k, pmin, pmax, inc)
    owned = 0
    for c in range(k):
        f = out_f[c]
        if x_lo <= f % width < x_hi:
            lo[f] = clamp(lo[f] + inc[c], lmin, lmax)
            obs[f] = True
            owned += 1
    return owned


@njit(cache=True, nogil=True, inline="always")
def beam_owned(target, win, post, cum, memo, bits, masses, b, n, cx, cy, dx, dy, uw, qc,
               u_free, t_hi, pmin, pmax, lmin, lmax, rasterizer, rule, x_lo, x_hi, wa,
               wb):  # fmt: skip
    """:func:`._beam_update.beam_body` for a beam crossing the cut: the updates of the cells
    with ``x_lo <= ix < x_hi`` only (``[wa, wb]`` the window's conservative column range).
    Returns their number."""
    lo, obs, _, _, _, _, _, _, width, height = target
    total = 0
    t1, ray, state = _ray_start(cx, cy, dx, dy, 0.0, t_hi, width, height)
    inside = state[0] < t1
    if inside:
        nf, inside, state = _free_cells_owned(target, ray, state, t1, bits, u_free, x_lo, x_hi)
        total += nf
    if wb < x_lo or wa >= x_hi:
        return total  # no window cell of this tile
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
    if rule == THESIS:
        # not a barrier, so the whole window is in this tile
        _thesis_rule(lo, obs, width, win, k, pmin, pmax, lmin, lmax, post)
        return total + k
    if rasterizer == CENTER_POINT and first == 0:
        return total + _bayes_memo_owned(lo, obs, width, win, k, masses, b, n, pmin, pmax,
                                         lmin, lmax, memo, x_lo, x_hi)  # fmt: skip
    return total + _bayes_direct_owned(lo, obs, width, win, k, pmin, pmax, lmin, lmax, post,
                                       x_lo, x_hi)  # fmt: skip


@njit(cache=True, nogil=True, _nrt=False, error_model="numpy")
def plan_split(origins, angles, window_start, n_bins, ox, oy, res, bin_width, width, height,
               fixed_cells, ranges, density, box):  # fmt: skip
    """Where to cut the grid for two tiles, from a cost model of the beams.

    Fills ``ranges[b] = (xa, xb, wa, wb)``: conservative column ranges of beam ``b`` (origin
    to window end) and of its window, widened by :data:`RANGE_TOL`. A beam costs
    ``fixed_cells`` plus its length in cells, spread evenly over its columns (``density``,
    ``width + 1`` entries, scratch). The cut is the column border with half the cost on
    each side. Returns ``(split, cost_left, cost_right, crossing)``: cost in cells,
    ``crossing`` the number of beams crossing the cut (they cost both workers their set-up).
    """
    density[:] = 0.0
    qc = bin_width / res
    for b in range(angles.shape[0]):
        cx = (origins[b, 0] - ox) / res
        dx = math.cos(angles[b])
        uw = window_start[b] / res
        t_end = uw + n_bins[b] * qc
        x0, x1 = cx, cx + t_end * dx
        w0 = cx + uw * dx
        lim = float(width + 1)
        xa = int(math.floor(max(-2.0, min(lim, min(x0, x1) - RANGE_TOL))))
        xb = int(math.floor(max(-2.0, min(lim, max(x0, x1) + RANGE_TOL))))
        wa = int(math.floor(max(-2.0, min(lim, min(w0, x1) - RANGE_TOL))))
        wb = int(math.floor(max(-2.0, min(lim, max(w0, x1) + RANGE_TOL))))
        ranges[b, 0], ranges[b, 1], ranges[b, 2], ranges[b, 3] = xa, xb, wa, wb
        a, e = max(xa, 0), min(xb, width - 1)
        if a > e:
            continue
        cells = fixed_cells + t_end * (abs(dx) + abs(math.sin(angles[b])))
        d = cells / (e - a + 1)
        density[a] += d
        density[e + 1] -= d
    total = 0.0
    rate = 0.0
    for x in range(width):
        rate += density[x]
        total += rate
    split = 1
    acc = 0.0
    rate = 0.0
    for x in range(width - 1):
        rate += density[x]
        acc += rate
        split = x + 1
        if acc >= 0.5 * total:
            break
    left = 0.0
    rate = 0.0
    for x in range(split):
        rate += density[x]
        left += rate
    crossing = 0
    r0, r1, c1 = height, 0, split
    for b in range(angles.shape[0]):
        if ranges[b, 0] < split <= ranges[b, 1]:
            crossing += 1
        if ranges[b, 1] >= split:
            # rows of tile 1's part: the beam's row range, like its column range
            cy = (origins[b, 1] - oy) / res
            t_end = window_start[b] / res + n_bins[b] * qc
            y0, y1 = cy, cy + t_end * math.sin(angles[b])
            lim = float(height + 1)
            r0 = min(r0, int(math.floor(max(-2.0, min(lim, min(y0, y1) - RANGE_TOL)))))
            r1 = max(r1, int(math.floor(max(-2.0, min(lim, max(y0, y1) + RANGE_TOL)))) + 1)
            c1 = max(c1, ranges[b, 1] + 1)
    box[0], box[1] = max(r0, 0), min(r1, height)
    box[2], box[3] = split, min(c1, width)
    return split, left, total - left, crossing


@njit(cache=True, nogil=True, _nrt=False)
def mark_barriers(ranges, split, barrier):
    """``thesis``: flag the beams whose window may straddle the cut; returns their number."""
    n = 0
    for b in range(ranges.shape[0]):
        x = ranges[b, 2] < split <= ranges[b, 3]
        barrier[b] = x
        n += x
    return n


def _make_tile_kernel(stamp):
    @njit(cache=True, nogil=True, _nrt=False, error_model="numpy")
    def tile_kernel(log_odds, observed, origins, angles, window_start, masses, n_bins, ox, oy,
                    res, bin_width, free_value, pmin, pmax, lmin, lmax, rasterizer, rule, fs,
                    ks, ranges, x_lo, x_hi, b0, b1):  # fmt: skip
        """The one-core batch kernel over beams ``b0 <= b < b1``, applying only the updates of
        the cells with ``x_lo <= ix < x_hi`` (``ranges`` from :func:`plan_split`). Returns
        the number of those updates."""
        if stamp < 0:
            return -1
        height, width = log_odds.shape
        lo = log_odds.reshape(width * height)
        obs = observed.reshape(width * height)
        win, post, cum, memo = _split_scratch(fs, ks, masses.shape[1])
        memo[4][0] = -1
        bits = fixed_point_bits(width, height)
        mode = MODE_ADD if rule == BAYES else MODE_SET
        value = np.float32(free_value if rule == BAYES else clamp(free_value, lmin, lmax))
        target = (lo, obs, mode, value, np.float32(lmin), np.float32(lmax), ks[:0], ks[:0],
                  width, height)  # fmt: skip
        total = 0
        qc = bin_width / res
        last_x = last_y = last_cx = last_cy = math.nan
        for b in range(b0, b1):
            xa, xb = ranges[b, 0], ranges[b, 1]
            if xb < x_lo or xa >= x_hi:
                continue
            n = n_bins[b]
            x, y = origins[b, 0], origins[b, 1]
            if x != last_x or y != last_y:
                last_x, last_y = x, y
                last_cx, last_cy = (x - ox) / res, (y - oy) / res
            dx, dy, uw, u_free, t_hi = _beam_window(qc, angles[b], window_start[b] / res, n,
                                                    rasterizer)  # fmt: skip
            cx, cy = last_cx, last_cy
            if x_lo <= xa and xb < x_hi:
                total += beam_body(target, win, post, cum, memo, bits, masses, b, n, cx, cy,
                                   dx, dy, uw, qc, u_free, t_hi, pmin, pmax, lmin, lmax,
                                   rasterizer, rule)  # fmt: skip
            else:
                total += beam_owned(target, win, post, cum, memo, bits, masses, b, n, cx, cy,
                                    dx, dy, uw, qc, u_free, t_hi, pmin, pmax, lmin, lmax,
                                    rasterizer, rule, x_lo, x_hi, ranges[b, 2],
                                    ranges[b, 3])  # fmt: skip
        return total

    return tile_kernel


tile_kernel = _make_tile_kernel(_STAMP)
