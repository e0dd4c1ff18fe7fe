"""The second core's side of a two-core batch: merging its part, and the end of a balanced
batch (:mod:`framework.beam_update`), numba kernels.

Merges: composed clamp maps (:func:`merge_composed`) or summed increments
(:func:`merge_increments`) applied to the grid over the box the second core's beams may
have written (:func:`merge_box`).

The end of a balanced batch has each core announce that it is done and wait for the other
without returning to Python (:func:`meet`, :func:`merge_half`, :func:`finish_increments`;
then the second core resets its sums, :func:`reset_sums`, or either marks the batch
aborted, :func:`abort`):
there, every hand-over of the GIL between the two threads cost a thread wake-up (30-50 us
on the benchmark machine), three or four of them per batch. A plain array load in a
waiting loop may be hoisted out of it by the compiler, so the flags are read with an
acquire load and written with a release store (LLVM atomics: :func:`load_acquire`,
:func:`store_release`; on x86 plain moves that the compiler keeps). One file, as numba's
cache keys each kernel on its own file only: a kernel here calling one defined elsewhere
would keep a stale copy of it when that file changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


def _item_pointer(context, builder, arrty, arr, idx):
    ary = context.make_array(arrty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, arrty, ary, [idx], wraparound=False)


@intrinsic
def load_acquire(typingctx, arr, idx):
    """``arr[idx]`` read with acquire ordering (``arr``: C-contiguous int64, 1-D)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and arr.ndim == 1):
        return None

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "acquire", 8)

    return types.int64(arr, idx), codegen


@intrinsic
def store_release(typingctx, arr, idx, value):
    """``arr[idx] = value`` written with release ordering (``arr`` as :func:`load_acquire`)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and arr.ndim == 1):
        return None

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        val = context.cast(builder, args[2], sig.args[2], types.int64)
        builder.store_atomic(val, ptr, "release", 8)
        return context.get_dummy_value()

    return types.none(arr, idx, value), codegen


@intrinsic
def compare_swap(typingctx, arr, idx, expected, value):
    """Set ``arr[idx]`` to ``value`` if it holds ``expected`` (sequentially consistent
    compare-and-swap); returns the value it held (``arr`` as :func:`load_acquire`)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and arr.ndim == 1):
        return None

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        old = context.cast(builder, args[2], sig.args[2], types.int64)
        val = context.cast(builder, args[3], sig.args[3], types.int64)
        pair = builder.cmpxchg(ptr, old, val, "seq_cst", "seq_cst")
        return builder.extract_value(pair, 0)

    return types.int64(arr, idx, expected, value), codegen


@njit(cache=True, nogil=True, _nrt=False)
def merge_composed(log_odds, observed, cm, r0, r1, c0, c1):
    """Apply the composed maps ``cm`` (height, width, 3) of rows ``r0:r1``, columns ``c0:c1``
    to the grid (``L -> min(max(L + D, A), B)`` where a cell was updated, ``A > -inf``),
    mark those cells observed, and reset their maps to the identity for the next batch."""
    for iy in range(r0, r1):
        for ix in range(c0, c1):
            a = cm[iy, ix, 1]
            if a != -np.inf:
                x = log_odds[iy, ix] + cm[iy, ix, 0]
                log_odds[iy, ix] = min(max(x, a), cm[iy, ix, 2])
                observed[iy, ix] = True
                cm[iy, ix, 0] = 0.0
                cm[iy, ix, 1] = -np.inf
                cm[iy, ix, 2] = np.inf


UNTOUCHED_SUM = 0x80000000
"""The bits of float32 ``-0.0``: a summed-increments cell no beam updated (``MODE_SUM``)."""


@njit(cache=True, nogil=True, error_model="numpy")
def merge_increments(lo, obs, inc, inc_bits, width, r0, r1, c0, c1, lmin, lmax):
    """Add the second core's summed increments to the grid over rows ``r0:r1``, columns
    ``c0:c1``, clamped once to ``[lmin, lmax]`` (float32), where it updated a cell (its sum
    is no longer ``-0.0``: ``inc_bits``, the same memory as uint32, differs from
    :data:`UNTOUCHED_SUM`; the other cells keep their bits, even outside the clamps); mark
    those cells observed; ``inc`` is only read. Flat arrays (``observed`` as uint8), worked
    through row views: indexing the whole arrays at a computed offset kept numba's
    negative-index fix-up in the loops, which then did not vectorise (four times slower)."""
    for iy in range(r0, r1):
        a, b = iy * width + c0, iy * width + c1
        row_lo, row_inc, row_bits, row_obs = lo[a:b], inc[a:b], inc_bits[a:b], obs[a:b]
        for i in range(b - a):
            t = row_bits[i] != UNTOUCHED_SUM
            x = row_lo[i] + row_inc[i]
            x = lmin if x < lmin else x
            x = lmax if x > lmax else x
            row_lo[i] = x if t else row_lo[i]
            row_obs[i] |= np.uint8(t)


@njit(cache=True, nogil=True, fastmath=True)
def reach_extent(origins, window_start, n_bins, bin_width, b0):
    """``(x_min, x_max, y_min, y_max, reach)`` of beams ``b0:`` (at least one): their
    origins' extent and their longest reach to a window's end (metres). The inputs are
    finite (checked by ``BeamBatch``), so fastmath's min/max vectorise and are exact; the
    reach may differ by an ulp (a fused multiply-add), which the box's cell of slack holds."""
    x_min = x_max = origins[b0, 0]
    y_min = y_max = origins[b0, 1]
    reach = window_start[b0] + n_bins[b0] * bin_width
    for b in range(b0 + 1, window_start.shape[0]):
        x_min = min(x_min, origins[b, 0])
        x_max = max(x_max, origins[b, 0])
        y_min = min(y_min, origins[b, 1])
        y_max = max(y_max, origins[b, 1])
        reach = max(reach, window_start[b] + n_bins[b] * bin_width)
    return x_min, x_max, y_min, y_max, reach


@njit(cache=True, nogil=True, inline="always")
def _box_cells(v, size):
    """A box border in cells, clipped near the grid (a finite window's reach may still
    overflow an int)."""
    return min(max(v, -2.0), size + 2.0)


@njit(cache=True, nogil=True)
def merge_box(origins, window_start, n_bins, bin_width, b0, ox, oy, res, width, height,
              exact_cells):  # fmt: skip
    """Rows and columns ``(r0, r1, c0, c1)`` (half-open, clipped to the grid) that beams
    ``b0:`` may write: their origins widened by their longest reach, and a cell of rounding.
    Past ``exact_cells`` cells from the origin of the coordinates an ulp nears a cell, and
    the kernels' cells (computed in cell coordinates) may lie outside a box computed in
    metres: the whole grid."""
    x_min, x_max, y_min, y_max, reach = reach_extent(origins, window_start, n_bins, bin_width,
                                                     b0)  # fmt: skip
    far = max(max(max(abs(x_min), abs(x_max)), max(abs(y_min), abs(y_max))),
              max(abs(ox), abs(oy))) + reach  # fmt: skip
    if far / res > exact_cells:
        return 0, height, 0, width
    lo_x = _box_cells((x_min - reach - ox) / res, width)
    hi_x = _box_cells((x_max + reach - ox) / res, width)
    lo_y = _box_cells((y_min - reach - oy) / res, height)
    hi_y = _box_cells((y_max + reach - oy) / res, height)
    c0, c1 = max(0, int(math.floor(lo_x)) - 1), min(width, int(math.floor(hi_x)) + 2)
    r0, r1 = max(0, int(math.floor(lo_y)) - 1), min(height, int(math.floor(hi_y)) + 2)
    return r0, max(r0, r1), c0, max(c0, c1)


# The end of a balanced two-core batch (framework.beam_update), on an int64 ``sync`` array
# the two threads share: per core (0 the caller, 1 the second core) whether it has arrived
# (done with its beams), whether it has merged its half of the box, and the phase it has
# reached (0 working, 1 arrived, 2 merged; written by that core only); then an abort flag
# (either core failed or was interrupted: a core that has not met the other yet merges
# nothing, one past that merges its half and stops), and what the second core
# publishes before it arrives: its count of cell updates and the split (the first beam it
# claimed; final once it has claimed its last, read by both after they have met); last the
# merge box, which it records for its reset after the batch.
SYNC_ARRIVED = 0
SYNC_MERGED = 2
SYNC_PHASE = 4
SYNC_ABORT = 6
SYNC_COUNT = 7
SYNC_SPLIT = 8
SYNC_BOX = 9
"""The second core's merge box (r0, r1, c0, c1), recorded by it before it marks its half
merged: the reset after the merge (:func:`reset_sums`) must not read the caller's beams,
which the caller may reuse once the call has returned."""
SYNC_CLAIMS = 13
"""The unclaimed beams ``lo:hi``, packed as ``lo | hi << 32`` (one word, so a claim is one
compare-and-swap): the caller claims from the front, the second core from the back
(:func:`claim`)."""
SYNC_FIRST = 14
"""Set once the caller has made its first claim (or found none, or gave up): the second
core claims nothing before."""
SYNC_STATE = 15
"""``STATE_OPEN``, then ``STATE_STARTED`` (the second core checked in, :func:`check_in`) or
``STATE_CLOSED`` (the caller found every beam claimed before that, or gave up): whichever
comes first."""
SYNC_MIN_BEAMS = 16
SYNC_FIXED_SPLIT = 17
"""``-1``, or a split fixed in advance: the caller claims ``0:split``, the second core
``split:n``, the caller waiting for it to claim (tests)."""
SYNC_TURN = 18
"""``-1``, or the core whose turn it is to claim: the cores claim in turn, each claim its
own call of the claim loop (tests and diagnostics: the same split on every run)."""
SYNC_GAVE_UP = 19
"""Set by the second core's Python when it waited too long for a claim: it claims no more."""
SYNC_CALLER_COUNT = 20
"""The caller's cell updates (the second core's are :data:`SYNC_COUNT`), summed by the claim
loops."""
SYNC_SIZE = 21
FINISH_DONE = 0
FINISH_WAITING = 1
"""Returned after ``max_spins`` reads of a flag (or, by a claim loop, claims found it had to
wait): call again (the phase reached is kept)."""
FINISH_ABORTED = 2
CLAIM_AGAIN = 3
"""A claim loop's return with turns: it has applied one claim; call again."""
FINISH_CLOSED = 4
"""The caller's claim loop: every beam was claimed before the second core checked in; it
never will now, nothing to wait for or merge."""
STATE_OPEN = 0
STATE_STARTED = 1
STATE_CLOSED = 2
CLAIM_NONE = -1
""":func:`claim`'s ``(b0, b1)`` when no beam is left to claim."""
CLAIM_WAIT = -2
"""... when this core must wait: for the caller's first claim, for its turn, or (the caller,
fixed split) for the second core to claim its part."""
_LOW32 = (1 << 32) - 1
MAX_CLAIM_BEAMS = 1 << 31
"""Batches of fewer beams than this (``lo`` and ``hi`` are packed in 32 bits each)."""


def new_sync(n: int, min_beams: int, split: int = -1, turns: bool = False) -> np.ndarray:
    """The ``sync`` array of a balanced batch of ``n`` beams: all beams unclaimed, claims of
    at least ``min_beams``, optionally a fixed split or turns (:data:`SYNC_FIXED_SPLIT`,
    :data:`SYNC_TURN`)."""
    if not 0 <= n < MAX_CLAIM_BEAMS:
        raise ValueError(f"a two-core batch holds fewer than {MAX_CLAIM_BEAMS} beams, got {n}")
    if split != -1 and not 1 <= split <= n:
        raise ValueError(f"a fixed split lies in 1..{n} (the caller's part not empty): {split}")
    sync = np.zeros(SYNC_SIZE, np.int64)
    sync[SYNC_CLAIMS] = n << 32
    sync[SYNC_MIN_BEAMS] = max(1, min_beams)
    sync[SYNC_FIXED_SPLIT] = split
    sync[SYNC_TURN] = 0 if turns else -1
    return sync


@njit(cache=True, nogil=True, inline="always")
def unpack_claims(word):
    """``(lo, hi)`` of a :data:`SYNC_CLAIMS` word."""
    return word & _LOW32, word >> 32


@njit(cache=True, nogil=True)
def claim(sync, side):
    """Claim beams for core ``side`` (0 the caller, from the front; 1 the second core, from
    the back): a quarter of what is left, at least ``sync[SYNC_MIN_BEAMS]`` (or the fixed
    split's part). Returns ``(b0, b1)``, or ``(CLAIM_NONE, CLAIM_NONE)`` once the two ends
    have met, or ``(CLAIM_WAIT, CLAIM_WAIT)`` before the caller's first claim (side 1),
    while it is the other core's turn, or (the caller, fixed split) until the second core
    has claimed its part: waits that the caller bounds (:func:`go_alone`). Lock-free: a
    compare-and-swap of the packed word, retried if the other core claimed in between."""
    if side == 1:
        if load_acquire(sync, SYNC_GAVE_UP) != 0:
            return CLAIM_NONE, CLAIM_NONE
        if load_acquire(sync, SYNC_FIRST) == 0:
            return CLAIM_WAIT, CLAIM_WAIT
    while True:
        word = load_acquire(sync, SYNC_CLAIMS)
        lo, hi = unpack_claims(word)
        fixed = load_acquire(sync, SYNC_FIXED_SPLIT)
        if lo >= hi or (fixed >= 0 and side == 1 and hi <= fixed):
            if side == 0:
                store_release(sync, SYNC_FIRST, 1)
            return CLAIM_NONE, CLAIM_NONE
        if fixed >= 0 and side == 0 and lo >= fixed:
            return CLAIM_WAIT, CLAIM_WAIT  # the second core's part, not claimed yet
        turn = load_acquire(sync, SYNC_TURN)
        if turn >= 0 and turn != side:
            return CLAIM_WAIT, CLAIM_WAIT
        if fixed >= 0:
            b0, b1 = (lo, fixed) if side == 0 else (fixed, hi)
        else:
            size = min(hi - lo, max(sync[SYNC_MIN_BEAMS], (hi - lo) // 4))
            b0, b1 = (lo, lo + size) if side == 0 else (hi - size, hi)
        new = (b1 | (hi << 32)) if side == 0 else (lo | (b0 << 32))
        if compare_swap(sync, SYNC_CLAIMS, word, new) == word:
            if side == 0:
                store_release(sync, SYNC_FIRST, 1)
            if turn >= 0:  # the other's turn, unless turns were stopped meanwhile
                compare_swap(sync, SYNC_TURN, side, 1 - side)
            return b0, b1


@njit(cache=True, nogil=True)
def check_in(sync):
    """The second core's start: False if the caller has already closed the batch."""
    return compare_swap(sync, SYNC_STATE, STATE_OPEN, STATE_STARTED) != STATE_CLOSED


@njit(cache=True, nogil=True)
def close_unless_started(sync):
    """The caller's end of claiming: True if every beam is claimed and the second core has
    not checked in (it never will now), so there is nothing to wait for or merge."""
    lo, hi = unpack_claims(load_acquire(sync, SYNC_CLAIMS))
    if lo < hi:
        return False
    return compare_swap(sync, SYNC_STATE, STATE_OPEN, STATE_CLOSED) != STATE_STARTED


@njit(cache=True, nogil=True)
def go_alone(sync):
    """No more turns and no fixed split: each core claims as it goes, a quarter of what is
    left (a core that waited too long for the other lets it claim the rest; the claims stay
    disjoint whichever policy the other core read)."""
    store_release(sync, SYNC_TURN, -1)
    store_release(sync, SYNC_FIXED_SPLIT, -1)


@njit(cache=True, nogil=True)
def give_up(sync):
    """The second core claims nothing more (it waited too long for a claim); the caller
    claims the rest (:func:`go_alone`)."""
    store_release(sync, SYNC_GAVE_UP, 1)
    go_alone(sync)


@njit(cache=True, nogil=True)
def first_claimed(sync):
    """The caller is past its first claim (or will make none): the second core may claim."""
    store_release(sync, SYNC_FIRST, 1)


@njit(cache=True, nogil=True)
def abandon_claims(sync):
    """Leave the unclaimed beams unclaimed (a part failed or was interrupted); a second core
    that has not checked in yet will not start; no core waits for a claim or a turn."""
    while True:
        word = load_acquire(sync, SYNC_CLAIMS)
        lo, hi = unpack_claims(word)
        if compare_swap(sync, SYNC_CLAIMS, word, lo | (min(lo, hi) << 32)) == word:
            break
    compare_swap(sync, SYNC_STATE, STATE_OPEN, STATE_CLOSED)
    store_release(sync, SYNC_TURN, -1)
    store_release(sync, SYNC_FIRST, 1)


@njit(cache=True, nogil=True, inline="always")
def _wait_for(sync, i, max_spins):
    """``FINISH_DONE`` once ``sync[i]`` is set, ``FINISH_ABORTED`` once the batch is (that
    read first), ``FINISH_WAITING`` after ``max_spins`` reads."""
    for _ in range(max_spins):
        if load_acquire(sync, SYNC_ABORT) != 0:
            return FINISH_ABORTED
        if load_acquire(sync, i) != 0:
            return FINISH_DONE
    return FINISH_WAITING


@njit(cache=True, nogil=True)
def abort(sync):
    """Mark the batch aborted (:data:`SYNC_ABORT`), with the release store the other core's
    acquire loads pair with."""
    store_release(sync, SYNC_ABORT, 1)


@njit(cache=True, nogil=True)
def meet(sync, core, max_spins):
    """Core ``core`` arrives (once), then waits for the other's arrival (:func:`_wait_for`)."""
    if sync[SYNC_PHASE + core] == 0:
        sync[SYNC_PHASE + core] = 1
        store_release(sync, SYNC_ARRIVED + core, 1)
    return _wait_for(sync, SYNC_ARRIVED + 1 - core, max_spins)


@njit(cache=True, nogil=True)
def merge_half(sync, core, origins, window_start, n_bins, bin_width, ox, oy, res, exact_cells,
               lo, obs, inc, inc_bits, width, height, lmin, lmax):  # fmt: skip
    """Core ``core``'s half (by rows: the first for core 0) of the merge of the beams from
    the split on (``sync[SYNC_SPLIT]``; :func:`merge_box`, :func:`merge_increments`;
    nothing if the second core claimed none), once both cores have met; then marks it
    merged. Core 1 first records the box in ``sync[SYNC_BOX:]`` for :func:`reset_sums`."""
    split = sync[SYNC_SPLIT]
    r0 = r1 = c0 = c1 = 0
    if split < origins.shape[0]:
        r0, r1, c0, c1 = merge_box(origins, window_start, n_bins, bin_width, split, ox, oy, res,
                                   width, height, exact_cells)  # fmt: skip
        mid = (r0 + r1) // 2
        a, b = (r0, mid) if core == 0 else (mid, r1)
        merge_increments(lo, obs, inc, inc_bits, width, a, b, c0, c1, lmin, lmax)
    if core == 1:
        sync[SYNC_BOX] = r0
        sync[SYNC_BOX + 1] = r1
        sync[SYNC_BOX + 2] = c0
        sync[SYNC_BOX + 3] = c1
    sync[SYNC_PHASE + core] = 2
    store_release(sync, SYNC_MERGED + core, 1)


@njit(cache=True, nogil=True)
def finish_increments(sync, origins, window_start, n_bins, bin_width, ox, oy, res,
                      exact_cells, lo, obs, inc, inc_bits, width, height, lmin, lmax,
                      max_spins):  # fmt: skip
    """The caller's (core 0) whole end of a balanced batch in one call, the GIL released
    throughout: arrive, meet the second core, merge the first half, wait for the second
    half. Resumable: after ``FINISH_WAITING`` a later call carries on from the phase
    reached. ``FINISH_ABORTED``: the second core failed before both had met (nothing of
    its part is merged) or while this one waited for its half."""
    if sync[SYNC_PHASE] < 2:
        st = meet(sync, 0, max_spins)
        if st != FINISH_DONE:
            return st
        merge_half(sync, 0, origins, window_start, n_bins, bin_width, ox, oy, res, exact_cells,
                   lo, obs, inc, inc_bits, width, height, lmin, lmax)  # fmt: skip
    return _wait_for(sync, SYNC_MERGED + 1, max_spins)


@njit(cache=True, nogil=True)
def reset_sums(sync, inc, width, max_spins):
    """The second core's last act in a merged batch: once the caller has merged its half
    (it reads the sums of those rows), set the sums of the merge box (``sync[SYNC_BOX:]``,
    recorded by :func:`merge_half`) back to ``-0.0`` (``inc`` flat), on this core, which
    writes them next. Touches nothing of the caller's: the call may have returned.
    ``FINISH_WAITING`` as :func:`finish_increments`; ``FINISH_ABORTED``: the caller failed
    or was interrupted before its half was merged, nothing reset (the caller's merged flag
    is read before the abort flag)."""
    for _ in range(max_spins):
        if load_acquire(sync, SYNC_MERGED) != 0:
            r0, r1 = sync[SYNC_BOX], sync[SYNC_BOX + 1]
            c0, c1 = sync[SYNC_BOX + 2], sync[SYNC_BOX + 3]
            for iy in range(r0, r1):
                inc[iy * width + c0 : iy * width + c1] = -0.0
            return FINISH_DONE
        if load_acquire(sync, SYNC_ABORT) != 0:
            return FINISH_ABORTED
    return FINISH_WAITING
