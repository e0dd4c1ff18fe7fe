"""Exact 2-D grid traversal of a beam and the free-cell walk, numba kernels (thesis 3.4.5).

Everything here works in continuous cell coordinates: a point ``(cx, cy)`` lies in cell
``(floor(cx), floor(cy))``, the grid box is ``[0, width] x [0, height]`` and the ray is
``c + t * d`` with a unit direction ``d``, so the parameter ``t`` is a distance in cells.
Grids are flat (``log_odds.reshape(-1)``): cell ``(ix, iy)`` is entry ``iy * width + ix``.

Two walkers produce the same cells, in order:

* Amanatides & Woo (1987): the ray's constants ``ray = (cx, cy, dx, dy, sx, sy, x_off,
  y_off, inv_dx, inv_dy)`` and a state ``(te, ix, iy, tmx, tmy)``: the current cell, the
  parameter it was entered at, and those at which the ray leaves it through its next
  vertical (``tmx``) and horizontal (``tmy``) border, recomputed from the cell index at each
  step so errors do not accumulate. General, but on a slanted ray its step branches
  mispredict every other cell.
* Column stepping, for the bulk of a long free segment: one iteration per column of the
  major axis, the minor coordinate at the column's far border kept in 64-bit fixed point (an
  integer-error DDA); a column holds one or two cells. No float chain, no data-dependent
  branch: two to three times the rate of the first.

Cells whose chord (length of the segment inside them) is at most ``CHORD_EPS`` are not
reported: a ray through a grid vertex only touches the two diagonal cells in a point.

A free-cell walk works on a ``target = (lo, obs, mode, value, lmin, lmax, out_ix, out_iy,
width, height)``: flat log-odds and observed arrays and what to do with each cell (record
it into ``out_ix/out_iy``, add ``value`` to it, or set it to ``value``; clamped to
``[lmin, lmax]``). In ``MODE_COMPOSE`` ``lo`` holds three float32 per cell, the clamped
additions composed into one map (:func:`compose_add`), for the second core's share of a
batch (:mod:`framework.beam_update`); in ``MODE_SUM`` one float32 per cell, the sum of the
increments, unclamped and with no ``observed`` mark (the sums start at ``-0.0``, which any
addition of a value other than ``-0.0`` leaves, so the sum's bits tell a cell updated).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

CHORD_EPS = 1e-10
"""Chords of at most this many cells are treated as touching points, not crossings."""

COLUMN_MARGIN = 1e-6
"""Columns ending closer than this (cells) to the grid exit are left to the checked walker."""

COLUMN_MIN_MINOR = 1e-6
"""Rays whose minor direction component is smaller stay with the walker: their rows barely
change, so its branches predict well, and the fixed-point snapping needs the row to move by
more than twice its tolerance per column (a ray running along a grid line would otherwise
flip rows)."""

MODE_RECORD = 0
MODE_ADD = 1
MODE_SET = 2
MODE_COMPOSE = 3
MODE_SUM = 4


@njit(cache=True, nogil=True, inline="always")
def clamp(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True, nogil=True, inline="always")
def compose_add(cm, f, value, lmin, lmax):
    """Compose ``L -> clamp(L + value, lmin, lmax)`` after cell ``f``'s map in ``cm``.

    A cell's map is ``L -> min(max(L + D, A), B)``, stored as ``cm[3f : 3f + 3] = (D, A,
    B)``; the identity is ``(0, -inf, inf)``, and after an update ``A >= lmin``, which marks
    the cell as updated (composing writes no ``observed`` mark). The family is closed under
    composition with a clamped addition: ``clamp(min(max(L + D, A), B) + v) = min(max(L + D
    + v, max(A + v, lmin)), min(max(B + v, lmin), lmax))``, as ``max`` distributes over
    ``min``. So a batch applied to these maps and then to the grid
    (:func:`framework.kernels._two_core.merge_composed`) gives every cell the clamps the
    one-core pass gives it, in the same order, only the sums rounded in another order."""
    i = 3 * f
    cm[i] = cm[i] + value
    cm[i + 1] = max(cm[i + 1] + value, lmin)
    cm[i + 2] = min(max(cm[i + 2] + value, lmin), lmax)


@njit(cache=True, nogil=True, inline="always")
def _slab(c, inv, size, t0, t1):
    """Clip ``[t0, t1]`` to ``0 <= c + t d < size`` on one axis (``inv = 1 / d``, 0 when
    ``d == 0``). Borders are ``(border - c) * inv``, the walker's own expression, so the
    clipped end and the walker's last border crossing agree exactly."""
    if inv != 0.0:
        ta = (0.0 - c) * inv
        tb = (size - c) * inv
        return max(t0, min(ta, tb)), min(t1, max(ta, tb))
    if c < 0.0 or c >= size:
        return t0, t0
    return t0, t1


@njit(cache=True, nogil=True, inline="always")
def _axis_start(c, d, inv, t0, size):
    """Cell index, step, border offset and first border parameter on one axis, for the ray
    entering at parameter ``t0``."""
    p = c + t0 * d
    i = int(math.floor(p))
    if d < 0.0 and p == math.floor(p):
        i -= 1  # exactly on a border and moving down: the cell below
    # the entry point of a clipped ray lies on the box; rounding may push it just outside
    i = min(max(i, 0), size - 1)
    if d > 0.0:
        return i, 1, 1.0, (i + 1.0 - c) * inv
    if d < 0.0:
        return i, -1, 0.0, (i - c) * inv
    return i, 0, 0.0, math.inf


@njit(cache=True, nogil=True, inline="always")
def ray_start(cx, cy, dx, dy, t_lo, t_hi, width, height):
    """Clip ``[t_lo, t_hi]`` to the grid box (slab test) and locate the first cell.

    Returns ``(t1, ray, state)``; the segment is empty when ``state[0] >= t1``. A ray
    parallel to an axis is inside only if its constant coordinate floors to a valid
    row/column.
    """
    inv_dx = 1.0 / dx if dx != 0.0 else 0.0
    inv_dy = 1.0 / dy if dy != 0.0 else 0.0
    t0, t1 = _slab(cx, inv_dx, width, t_lo, t_hi)
    t0, t1 = _slab(cy, inv_dy, height, t0, t1)
    ix, sx, x_off, tmx = _axis_start(cx, dx, inv_dx, t0, width)
    iy, sy, y_off, tmy = _axis_start(cy, dy, inv_dy, t0, height)
    ray = (cx, cy, dx, dy, sx, sy, x_off, y_off, inv_dx, inv_dy)
    return t1, ray, (t0, ix, iy, tmx, tmy)


@njit(cache=True, nogil=True, inline="always")
def ray_advance(ray, tx, ix, iy, tmx, tmy):
    """Step out of the current cell, whose exit parameter is ``tx = min(tmx, tmy)``.

    Both axes step when the ray leaves through a vertex. Returns ``(ix, iy, tmx, tmy)``.
    """
    cx, cy, _, _, sx, sy, x_off, y_off, inv_dx, inv_dy = ray
    if tmx <= tx:
        ix += sx
        tmx = (ix + x_off - cx) * inv_dx
    if tmy <= tx:
        iy += sy
        tmy = (iy + y_off - cy) * inv_dy
    return ix, iy, tmx, tmy


@njit(cache=True, nogil=True)
def traverse_segment(cx, cy, dx, dy, t_lo, t_hi, width, height, out_ix, out_iy, out_te, out_tx):
    """Every cell the segment ``[t_lo, t_hi]`` crosses inside the grid, in order, with the
    entry/exit parameters of its chord (clipped to the segment and the grid); buffers of
    ``width + height`` entries suffice. Returns the number of cells."""
    t1, ray, (te, ix, iy, tmx, tmy) = ray_start(cx, cy, dx, dy, t_lo, t_hi, width, height)
    n = 0
    while te < t1:
        tx = min(tmx, tmy)
        tc = min(tx, t1)
        if tc - te > CHORD_EPS and n < out_ix.shape[0]:
            out_ix[n] = ix
            out_iy[n] = iy
            out_te[n] = te
            out_tx[n] = tc
            n += 1
        ix, iy, tmx, tmy = ray_advance(ray, tx, ix, iy, tmx, tmy)
        te = tx
        if ix < 0 or iy < 0 or ix >= width or iy >= height:
            break
    return n


@njit(cache=True, nogil=True, inline="always")
def free_walk(target, ray, state, n0, t1, t_stop, u_free):
    """Amanatides & Woo over the free cells (exit <= ``u_free``) of ``target`` from
    ``state``, stopping at a cell entered at or after ``t_stop`` (recorded cells go to
    entries ``n0...``). Returns ``(n_free, inside, state)``; ``inside`` is False once the
    ray has left the grid or reached ``t1``."""
    lo, obs, mode, value, lmin, lmax, out_ix, out_iy, width, height = target
    te, ix, iy, tmx, tmy = state
    n = 0
    while te < t1:
        tx = min(tmx, tmy)
        if te >= t_stop or tx > u_free:
            return n, True, (te, ix, iy, tmx, tmy)
        if min(tx, t1) - te > CHORD_EPS:
            f = iy * width + ix
            if mode == MODE_ADD:
                lo[f] = clamp(lo[f] + value, lmin, lmax)
                obs[f] = True
            elif mode == MODE_SUM:
                lo[f] = lo[f] + value
            elif mode == MODE_COMPOSE:
                compose_add(lo, f, value, lmin, lmax)
            elif mode == MODE_SET:
                lo[f] = value
                obs[f] = True
            else:
                out_ix[n0 + n] = ix
                out_iy[n0 + n] = iy
            n += 1
        ix, iy, tmx, tmy = ray_advance(ray, tx, ix, iy, tmx, tmy)
        te = tx
        if ix < 0 or iy < 0 or ix >= width or iy >= height:
            return n, False, (te, ix, iy, tmx, tmy)
    return n, False, (te, ix, iy, tmx, tmy)


@njit(cache=True, nogil=True, inline="always")
def fixed_point_bits(width, height):
    """Fraction bits of the column walker's fixed-point minor coordinate: as many as keep
    ``|y| * 2**bits`` (with ``|y| <= max(width, height) + 2``) below ``2**61``."""
    bits = 0
    while (1 << bits) < max(width, height) + 2:
        bits += 1
    return 61 - bits


@njit(cache=True, nogil=True, inline="always")
def column_count(maj, s_maj, off_maj, c_maj, inv_maj, d_maj, t_lim, size_maj):
    """How many columns from ``maj`` on (stepping ``s_maj``, staying in the grid) end at or
    before ``t_lim``. A column's far border lies at ``(maj + off_maj - c_maj) * inv_maj``,
    the value the Amanatides & Woo walker computes. The estimate from the direction
    component ``d_maj`` (a column is ``1 / |d_maj|`` long) is only a start: the loops
    settle the count on those borders, without a division."""
    room = size_maj - maj if s_maj > 0 else maj + 1
    first = (maj + off_maj - c_maj) * inv_maj
    k = int(max(0.0, min(float(room), (t_lim - first) * abs(d_maj) + 1.0)))
    while k > 0 and (maj + (k - 1) * s_maj + off_maj - c_maj) * inv_maj > t_lim:
        k -= 1
    while k < room and (maj + k * s_maj + off_maj - c_maj) * inv_maj <= t_lim:
        k += 1
    return k


@njit(cache=True, nogil=True, inline="always")
def column_setup(y, d_min, inv_maj, frac_bits):
    """Fixed-point walk of the minor coordinate over whole columns.

    ``y`` is the minor coordinate at the far border of the first column. Returns ``(Y, dY,
    out_add, next_add)``: ``Y = y * 2**frac_bits`` grows by ``dY`` per column (integer adds,
    exactly monotone); the row the ray leaves a column from is ``(Y + out_add) >>
    frac_bits``, the row it enters the next one in ``(Y + next_add) >> frac_bits``. The
    offsets snap crossings within ``CHORD_EPS`` (in ``t``) of the border onto it, so a cell
    with a chord of at most ``CHORD_EPS`` is stepped over diagonally, as the walker does.
    """
    scale = 2.0**frac_bits
    big_y = np.int64(math.floor(y * scale + 0.5))
    d_y = np.int64(math.floor(d_min * abs(inv_maj) * scale + 0.5))
    tol = np.int64(math.floor(CHORD_EPS * abs(d_min) * scale)) + 1
    if d_min > 0.0:
        # leaving upwards: ceil(y - tol) - 1; entering the next column: floor(y + tol)
        return big_y, d_y, -tol - 1, tol
    return big_y, d_y, tol, -tol - 1


@njit(cache=True, nogil=True, inline="always")
def _columns_add(lo, obs, k, walk, base, step, r_in, st_min, value, lmin, lmax):
    """The hot loop: ``k`` whole columns, each cell ``L = clamp(L + value)``. A column's
    cells are ``a`` (entry row) and ``c`` (exit row, ``== a`` in a one-cell column): both
    are loaded before either is stored, so when they coincide the second store repeats the
    first, without a branch. Unsigned indices skip numba's negative-index fix-up. A column
    holds two cells when its exit row differs from its entry row, by one row in the
    ray's minor direction (:data:`COLUMN_MIN_MINOR`), so the cells are ``k`` plus the
    rows moved inside columns, summed once at the end.
    ``walk = (Y, dY, out_add, next_add, bits)``. Returns ``(n_cells, r_in)``."""
    big_y, d_y, out_add, next_add, bits = walk
    rows = 0  # rows moved inside columns: the two-cell columns, counted with a sign
    for _ in range(k):
        r_out = (big_y + out_add) >> bits
        r_next = (big_y + next_add) >> bits
        a = np.uint64(base + r_in * st_min)
        c = np.uint64(base + r_out * st_min)
        la = lo[a]
        lc = lo[c]
        lo[a] = clamp(la + value, lmin, lmax)
        lo[c] = clamp(lc + value, lmin, lmax)
        obs[a] = True
        obs[c] = True
        rows += r_out - r_in
        r_in = r_next
        big_y += d_y
        base += step
    return k + abs(rows), r_in


@njit(cache=True, nogil=True, inline="always")
def _columns_sum(lo, k, walk, base, step, r_in, st_min, value):
    """:func:`_columns_add` into summed increments (``MODE_SUM``): no clamp, no
    ``observed`` mark, so two stores a column, not four."""
    big_y, d_y, out_add, next_add, bits = walk
    rows = 0
    for _ in range(k):
        r_out = (big_y + out_add) >> bits
        r_next = (big_y + next_add) >> bits
        a = np.uint64(base + r_in * st_min)
        c = np.uint64(base + r_out * st_min)
        la = lo[a]
        lc = lo[c]
        lo[a] = la + value
        lo[c] = lc + value
        rows += r_out - r_in
        r_in = r_next
        big_y += d_y
        base += step
    return k + abs(rows), r_in


@njit(cache=True, nogil=True, inline="always")
def _columns_compose(cm, k, walk, base, step, r_in, st_min, value, lmin, lmax):
    """:func:`_columns_add` on composed maps (:func:`compose_add`): both cells' maps are
    loaded before either is stored, so a one-cell column composes its update once. No
    ``observed`` marks: a composed cell is one whose ``A`` is no longer ``-inf``."""
    big_y, d_y, out_add, next_add, bits = walk
    rows = 0
    for _ in range(k):
        r_out = (big_y + out_add) >> bits
        r_next = (big_y + next_add) >> bits
        fa = base + r_in * st_min
        fc = base + r_out * st_min
        a0, a1, a2 = np.uint64(3 * fa), np.uint64(3 * fa + 1), np.uint64(3 * fa + 2)
        c0, c1, c2 = np.uint64(3 * fc), np.uint64(3 * fc + 1), np.uint64(3 * fc + 2)
        da, aa, ba = cm[a0], cm[a1], cm[a2]
        dc, ac, bc = cm[c0], cm[c1], cm[c2]
        cm[a0] = da + value
        cm[a1] = max(aa + value, lmin)
        cm[a2] = min(max(ba + value, lmin), lmax)
        cm[c0] = dc + value
        cm[c1] = max(ac + value, lmin)
        cm[c2] = min(max(bc + value, lmin), lmax)
        rows += r_out - r_in
        r_in = r_next
        big_y += d_y
        base += step
    return k + abs(rows), r_in


@njit(cache=True, nogil=True, inline="always")
def _columns_set(lo, obs, k, walk, base, step, r_in, st_min, value):
    """:func:`_columns_add` for the ``thesis`` rule, which sets free cells to ``value``."""
    big_y, d_y, out_add, next_add, bits = walk
    rows = 0  # rows moved inside columns: the two-cell columns, counted with a sign
    for _ in range(k):
        r_out = (big_y + out_add) >> bits
        r_next = (big_y + next_add) >> bits
        a = np.uint64(base + r_in * st_min)
        c = np.uint64(base + r_out * st_min)
        lo[a] = value
        lo[c] = value
        obs[a] = True
        obs[c] = True
        rows += r_out - r_in
        r_in = r_next
        big_y += d_y
        base += step
    return k + abs(rows), r_in


@njit(cache=True, nogil=True, inline="always")
def _columns_record(out_ix, out_iy, n0, k, walk, base, step, r_in, st_min, width):
    """:func:`_columns_add` for inspection: the cells go to ``out_ix/out_iy`` from ``n0``."""
    big_y, d_y, out_add, next_add, bits = walk
    n = n0
    for _ in range(k):
        r_out = (big_y + out_add) >> bits
        r_next = (big_y + next_add) >> bits
        a = base + r_in * st_min
        c = base + r_out * st_min
        out_ix[n] = a % width
        out_iy[n] = a // width
        n += 1
        if c != a:
            out_ix[n] = c % width
            out_iy[n] = c // width
            n += 1
        r_in = r_next
        big_y += d_y
        base += step
    return n - n0, r_in


@njit(cache=True, nogil=True, inline="always")
def _axes(ray, state, width, height):
    """The ray seen along its major axis: ``(x_major, maj, r_in, s_maj, off, c_maj, c_min,
    inv_maj, d_min, size_maj, size_min, st_maj, st_min, tm_min)``."""
    cx, cy, dx, dy, sx, sy, xo, yo, idx, idy = ray
    _, ix, iy, tmx, tmy = state
    if abs(dx) >= abs(dy):
        return True, ix, iy, sx, xo, cx, cy, idx, dy, width, height, 1, width, tmy
    return False, iy, ix, sy, yo, cy, cx, idy, dx, height, width, width, 1, tmx


@njit(cache=True, nogil=True, inline="always")
def free_columns(target, ray, state, n0, bits, t_lim):
    """Column stepping over the whole columns that end at or before ``t_lim``; same cells
    and order as :func:`free_walk`. ``state`` is at a column entry or at the origin (then
    the origin's column is walked from the origin on). Returns ``(n_free, state)`` after
    the last whole column (unchanged for a ray nearly parallel to an axis, or one whose rows
    would leave the grid)."""
    lo, obs, mode, value, lmin, lmax, out_ix, out_iy, width, height = target
    cx, cy, _, _, sx, sy, xo, yo, idx, idy = ray
    te = state[0]
    (x_major, maj, r_in, s_maj, off, c_maj, c_min, inv_maj, d_min, size_maj, size_min, st_maj,
     st_min, tm_min) = _axes(ray, state, width, height)  # fmt: skip
    if abs(d_min) < COLUMN_MIN_MINOR:
        return 0, state
    if tm_min - te <= CHORD_EPS:
        # the ray leaves the current row at once: that cell's chord is a point, skip it
        r_in += 1 if d_min > 0.0 else -1
    k = column_count(maj, s_maj, off, c_maj, inv_maj, ray[2] if x_major else ray[3], t_lim,
                     size_maj)  # fmt: skip
    if k == 0:
        return 0, state
    t_first = (maj + off - c_maj) * inv_maj
    big_y, d_y, out_add, next_add = column_setup(c_min + t_first * d_min, d_min, inv_maj, bits)
    # rows are monotone in the column index, so checking both ends keeps every write inside
    y_last = big_y + (k - 1) * d_y
    lowest = (min(big_y, y_last) + min(out_add, next_add)) >> bits
    highest = (max(big_y, y_last) + max(out_add, next_add)) >> bits
    if lowest < 0 or highest >= size_min or r_in < 0 or r_in >= size_min:
        return 0, state
    walk = (big_y, d_y, out_add, next_add, bits)
    base, step = maj * st_maj, s_maj * st_maj
    if mode == MODE_ADD:
        n, r_in = _columns_add(lo, obs, k, walk, base, step, r_in, st_min, value, lmin, lmax)
    elif mode == MODE_SUM:
        n, r_in = _columns_sum(lo, k, walk, base, step, r_in, st_min, value)
    elif mode == MODE_COMPOSE:
        n, r_in = _columns_compose(lo, k, walk, base, step, r_in, st_min, value, lmin, lmax)
    elif mode == MODE_SET:
        n, r_in = _columns_set(lo, obs, k, walk, base, step, r_in, st_min, value)
    else:
        n, r_in = _columns_record(out_ix, out_iy, n0, k, walk, base, step, r_in, st_min, width)
    maj += k * s_maj
    te = (maj - s_maj + off - c_maj) * inv_maj
    ix, iy = (maj, r_in) if x_major else (r_in, maj)
    tmx = (ix + xo - cx) * idx if sx != 0 else math.inf
    tmy = (iy + yo - cy) * idy if sy != 0 else math.inf
    return n, (te, ix, iy, tmx, tmy)


@njit(cache=True, nogil=True, inline="always")
def free_cells_all(target, ray, state, t1, bits, u_free):
    """All free cells of a beam from its :func:`ray_start` state: whole columns from the
    origin (for a ray entering the grid from outside, the walker first takes it to a column
    border), then the walker for the rest. Returns ``(n_free, inside, state)``, the state
    the window walk continues from."""
    t0, _, _, tmx, tmy = state
    dx, dy = ray[2], ray[3]
    t_first = tmx if abs(dx) >= abs(dy) else tmy
    nf = 0
    if not (t0 == 0.0 and t_first > CHORD_EPS):
        # clipped entry (or origin on a border): walk to the first column border, or walk
        # everything if rounding put the entry past it
        t_stop = t_first if t_first > t0 else math.inf
        nf, inside, state = free_walk(target, ray, state, 0, t1, t_stop, u_free)
        if not (inside and state[0] >= t_stop):
            return nf, inside, state
    n, state = free_columns(target, ray, state, nf, bits, min(u_free, t1 - COLUMN_MARGIN))
    nf += n
    n, inside, state = free_walk(target, ray, state, nf, t1, math.inf, u_free)
    return nf + n, inside, state


def segment_cells(
    cx: float, cy: float, dx: float, dy: float, t_lo: float, t_hi: float, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`traverse_segment` for Python callers: ``(cells (k, 2) int64 as (ix, iy),
    chords (k, 2) float64 as (t_enter, t_exit))``."""
    cap = width + height + 2
    ix = np.empty(cap, np.int64)
    iy = np.empty(cap, np.int64)
    te = np.empty(cap, np.float64)
    tx = np.empty(cap, np.float64)
    n = traverse_segment(
        float(cx),
        float(cy),
        float(dx),
        float(dy),
        float(t_lo),
        float(t_hi),
        int(width),
        int(height),
        ix,
        iy,
        te,
        tx,
    )
    return np.stack([ix[:n], iy[:n]], axis=1), np.stack([te[:n], tx[:n]], axis=1)
