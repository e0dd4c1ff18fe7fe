"""Two-core mode with summed increments (``merge="increments"``, issue 7 item 2: "private
grids merged over a dirty bounding box"): the second core sums its part's log-odds
increments per cell, unclamped, and the merge adds each sum and clamps once.

While no clamp binds, every cell gets the same updates as on one core: the count and the
``observed`` marks equal, the log-odds equal up to float32 rounding (a lost or doubled
update shows far above it, checked below). Where a clamp binds in the second part the grid
differs from one core's by design; the merge itself is tested cell by cell."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest

import framework.beam_update as bu
from framework.beam_update import RASTERIZERS, apply_beams, plan_threads
from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels import _two_core as _tc
from tests.kernels import test_two_core as two_core
from tests.kernels.test_two_core import (
    GEOMETRIES,
    RANDOM_BATCHES,
    ROUNDING,
    SETTINGS,
    _args,
    assert_same_updates,
    scans,
    start_grid,
)
from tests.kernels.test_update_rules import random_batch

UNCLAMPED = 1e-12
"""Grid clamps (P) far outside what these batches reach (log-odds +-27.6)."""


@pytest.fixture(autouse=True, scope="module")
def _claim_loops_compiled():
    """The claim loops compiled (or loaded) before any test: a compile inside a batch's
    first claim (tens of seconds on an empty cache) outlasts FIRST_CLAIM_WAIT_S, and a core
    then claims without the other, so a fixed split or turns would not hold."""
    bu.warm_up("center_point", "bayes", threads=2, merge="increments")


def unclamped_batch(seed: int, n: int, geometry: GridGeometry, shared: bool):
    """:func:`random_batch` with every window of at least two bins and every bin's mass at
    least 2 %: each cell probability then lies strictly inside (0, 1), so its log-odds
    increment is finite and a few units at most, and no clamp binds (a zero mass would be
    clipped to the clamp itself)."""
    b = random_batch(seed, n, geometry=geometry, shared_model=shared)
    n_bins = np.maximum(b.n_bins, 2)
    masses = np.zeros_like(b.masses)
    for i, k in enumerate(n_bins):
        m = b.masses[i, :k] + 0.02
        masses[i, :k] = m / m.sum()
    return dataclasses.replace(b, masses=masses, n_bins=n_bins)


def moderate_grid(geometry: GridGeometry, seed: int) -> OccupancyGrid:
    """A grid with :data:`UNCLAMPED` clamps, log-odds within +-3 and some cells observed."""
    grid = start_grid(geometry, seed, UNCLAMPED)
    grid.log_odds[...] = np.random.default_rng(seed).uniform(-3, 3, geometry.shape)
    return grid


def run_both(batch, grid, rasterizer, free_p=0.3, threads=2):
    return two_core.run_both(batch, grid, rasterizer, free_p, threads=threads, merge="increments")


@SETTINGS
@RANDOM_BATCHES
def test_random_batches_equal_one_core_unclamped(seed, rasterizer, free_p, shared, geo):
    # no clamp binds: no update lost or doubled against one core
    geometry = GEOMETRIES[geo]
    batch = unclamped_batch(seed, 40, geometry, shared)
    one, two, n1, n2 = run_both(batch, moderate_grid(geometry, seed), rasterizer, free_p)
    assert_same_updates(one, two, n1, n2)


def test_a_lost_update_would_show_far_above_the_rounding():
    geometry = GridGeometry(0.1, 60, 45)
    batch = unclamped_batch(2, 200, geometry, False)  # its last beam's free cells: -0.85
    one, two, n1, n2 = run_both(batch, moderate_grid(geometry, 3), "center_point")
    assert_same_updates(one, two, n1, n2)
    fields = ("origins_m", "angles_rad", "window_start_m", "masses", "n_bins")
    short = dataclasses.replace(batch, **{f: getattr(batch, f)[:-1] for f in fields})
    lost = moderate_grid(geometry, 3)
    apply_beams(lost, short, threads=2, merge="increments")
    assert np.abs(lost.log_odds - one.log_odds).max() > 20 * ROUNDING


class FixedSplit(bu._Claims):
    """Claims that split the batch at ``split`` whatever the timing: this thread claims
    ``0:split`` at once, the second core ``split:n``."""

    def __init__(self, n: int, split: int) -> None:
        super().__init__(n, split=split)


class Alternating(bu._Claims):
    """The balanced claims (a quarter of what is left, at least ``min_beams``), taken in
    turn: this thread, the second core, this thread, ... until they meet, so that both
    cores take part and the split is the same on every run."""

    def __init__(self, n: int, min_beams: int = bu.CLAIM_MIN_BEAMS) -> None:
        super().__init__(n, min_beams, turns=True)


def balanced(grid, batch, claims, rasterizer="center_point"):
    args = _args(grid, batch, rasterizer)  # free p 0.3
    return bu._apply_two_cores_balanced(args, batch, grid.geometry, claims)


@pytest.mark.parametrize("rasterizer", RASTERIZERS)
def test_every_split_gives_the_one_core_grid_from_a_private_grid_left_dirty(rasterizer):
    geometry = GridGeometry(0.1, 31, 23)
    batch = unclamped_batch(7, 30, geometry, False)  # origins inside and outside the grid
    grid = moderate_grid(geometry, 1)
    one = grid.copy()
    n_one = apply_beams(one, batch, rasterizer=rasterizer, threads=1)
    for split in range(1, len(batch) + 1):
        # what a batch leaves in the private grid (or an interrupted one): the second core
        # starts from -0.0 whatever it holds
        sums = bu._increment_grids(geometry.shape)
        sums.inc[...], sums.clean = 1.5, False
        two = grid.copy()
        claims = FixedSplit(len(batch), split)
        n_two = balanced(two, batch, claims, rasterizer)
        assert_same_updates(one, two, n_one, n_two)
        bu._pool().submit(int).result()  # the second core's task has ended
        if claims.started:  # it reset what it wrote
            assert sums.clean and untouched(sums.inc)
        else:  # the batch closed before it started (split == n only): it touched nothing
            assert split == len(batch) and not sums.clean and (sums.inc == 1.5).all()


@pytest.mark.parametrize("min_beams", [1, 3, 8])
def test_claims_from_both_ends_give_the_one_core_grid(min_beams):
    # both cores claim beams in turn until they meet (the second core's claims come from
    # the back, out of batch order): no update is lost or doubled
    geometry = GridGeometry(0.1, 60, 45)
    batch = unclamped_batch(12, 200, geometry, False)
    grid = moderate_grid(geometry, 4)
    one = grid.copy()
    n_one = apply_beams(one, batch, threads=1)
    claims = Alternating(len(batch), min_beams)
    two = grid.copy()
    n_two = balanced(two, batch, claims)
    assert claims.started and 0 < claims.hi < len(batch)  # both cores took beams
    assert_same_updates(one, two, n_one, n_two)


def _waiting_case(monkeypatch, policy: str):
    """A batch, its grid, one core's result and count, and claims of ``policy`` (a fixed
    split or turns), with the second core's and this thread's waits to claim cut to 50 ms."""
    geometry = GridGeometry(0.1, 60, 45)
    batch = unclamped_batch(12, 200, geometry, False)
    grid = moderate_grid(geometry, 4)
    one = grid.copy()
    n_one = apply_beams(one, batch, threads=1)
    monkeypatch.setattr(bu, "FIRST_CLAIM_WAIT_S", 0.05)
    claims = FixedSplit(len(batch), 80) if policy == "split" else Alternating(len(batch), 8)
    return batch, grid, one, n_one, claims


@pytest.mark.parametrize("policy", ["split", "turns"])
def test_a_second_core_that_gives_up_waiting_loses_no_beam(monkeypatch, policy):
    # this thread's first claim comes late (a slow start): the second core stops waiting
    # for it and claims nothing; this thread then claims every beam, its fixed part or turn
    # notwithstanding
    batch, grid, one, n_one, claims = _waiting_case(monkeypatch, policy)
    claim_part, first = bu._claim_part, []

    def late(loop, sync, side, *a):
        if threading.current_thread() is threading.main_thread() and not first:
            first.append(sync)
            deadline = time.monotonic() + 30
            while sync[_tc.SYNC_GAVE_UP] == 0:  # until the second core has given up
                assert time.monotonic() < deadline, "the second core never gave up"
                time.sleep(1e-3)
        return claim_part(loop, sync, side, *a)

    monkeypatch.setattr(bu, "_claim_part", late)
    two = grid.copy()
    n_two = balanced(two, batch, claims)
    assert first[0][_tc.SYNC_GAVE_UP] == 1 and first[0][_tc.SYNC_COUNT] == 0
    assert_same_updates(one, two, n_one, n_two)


@pytest.mark.parametrize("policy", ["split", "turns"])
def test_a_held_up_second_core_leaves_this_one_to_claim_alone(monkeypatch, policy):
    # the pool's thread is busy when the batch starts: this thread, waiting for the second
    # core's part (fixed split) or turn, claims the rest alone after FIRST_CLAIM_WAIT_S
    batch, grid, one, n_one, claims = _waiting_case(monkeypatch, policy)
    gate = threading.Event()
    busy = bu._pool().submit(gate.wait, 30)
    two = grid.copy()
    try:
        n_two = balanced(two, batch, claims)
        assert not busy.done()  # this thread did not wait for the pool's thread
    finally:
        gate.set()
    assert_same_updates(one, two, n_one, n_two)
    bu._pool().submit(int).result()  # the closed batch's second core has checked in


def test_claims_racing_from_both_ends_give_the_one_core_grid():
    # the real claims, a few beams at a time: wherever the cores meet, nothing is lost
    geometry = GridGeometry(0.1, 60, 45)
    batch = unclamped_batch(13, 300, geometry, False)
    grid = moderate_grid(geometry, 6)
    one = grid.copy()
    n_one = apply_beams(one, batch, threads=1)
    for _ in range(5):
        two = grid.copy()
        n_two = balanced(two, batch, bu._Claims(len(batch), 2))
        assert_same_updates(one, two, n_one, n_two)


def test_a_small_batch_is_the_first_cores_and_repeats_to_the_bit():
    # the first claim is this thread's: a batch of up to CLAIM_MIN_BEAMS beams never
    # reaches the second core, so clamps bind as on one core and every call is the same
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 1, seed=4)  # 360 beams: the first CLAIM_MIN_BEAMS of them
    fields = ("origins_m", "angles_rad", "window_start_m", "masses", "n_bins")
    cut = {f: getattr(batch, f)[: bu.CLAIM_MIN_BEAMS] for f in fields}
    small = dataclasses.replace(batch, **cut)
    grid = start_grid(geometry, 2, 0.005)
    one = grid.copy()
    apply_beams(one, small, threads=1)
    for _ in range(5):
        two = grid.copy()
        apply_beams(two, small, threads=2, merge="increments")
        np.testing.assert_array_equal(two.log_odds, one.log_odds)
        np.testing.assert_array_equal(two.observed, one.observed)


def test_the_reset_after_a_batch_reads_nothing_the_caller_may_reuse(monkeypatch):
    # the second core resets its sums after the call has returned; the caller may by then
    # have refilled the batch's buffers (BeamBatch keeps contiguous arrays as they are), so
    # the box it resets must be the one it merged, not one computed from the beams again
    geometry = GridGeometry(0.1, 31, 23)
    batch = unclamped_batch(7, 30, geometry, False)
    gate, real = threading.Event(), bu._tc

    class GatedReset:
        def __getattr__(self, name):
            return getattr(real, name)

        def reset_sums(self, *a):
            assert gate.wait(30)
            return real.reset_sums(*a)

    # an earlier batch's second core may still be resetting its sums: the gate is this one's
    bu._pool().submit(int).result()
    monkeypatch.setattr(bu, "_tc", GatedReset())
    sums = bu._increment_grids(geometry.shape)
    balanced(moderate_grid(geometry, 1), batch, FixedSplit(len(batch), 10))
    assert not sums.clean  # the reset has not run: the call returned before it
    batch.origins_m[:] = -50.0  # the caller's next scan, far outside the grid
    batch.window_start_m[:] = 0.0
    gate.set()
    bu._pool().submit(int).result()  # the second core's task has ended
    assert sums.clean and untouched(sums.inc)


def test_a_batch_the_first_core_finishes_alone_is_exactly_one_cores(monkeypatch):
    # the pool's thread is busy, so this thread claims every beam: it closes the batch,
    # returns without waiting, and the second core, once free, touches nothing
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 2, seed=3)
    grid = start_grid(geometry, 2, 0.005)
    one = grid.copy()
    n_one = apply_beams(one, batch, threads=1)
    gate, holding = threading.Event(), threading.Event()

    def hold() -> None:
        holding.set()
        gate.wait(30)

    busy = bu._pool().submit(hold)
    assert holding.wait(30)  # earlier batches' tasks (a reset, say) have ended
    sums = bu._increment_grids(geometry.shape)
    left = sums.inc
    left[...], sums.clean = 1.5, False  # what an interrupted batch left there
    two = grid.copy()
    n_two = apply_beams(two, batch, threads=2, merge="increments")
    gate.set()
    busy.result()
    bu._pool().submit(int).result()  # the closed batch's task has run by now
    np.testing.assert_array_equal(two.log_odds, one.log_odds)  # bit for bit, clamps too
    np.testing.assert_array_equal(two.observed, one.observed)
    assert n_two == n_one
    assert (left == 1.5).all()  # the second core did not even reset its private grid


def untouched(inc: np.ndarray) -> bool:
    """Whether every summed-increments cell holds -0.0, the mark of no update."""
    return bool((inc.view(np.uint32) == _tc.UNTOUCHED_SUM).all())


def test_the_merge_adds_and_clamps_touched_cells_and_leaves_the_rest_bit_for_bit():
    rng = np.random.default_rng(4)
    shape = (7, 9)
    lmin, lmax = np.float32(-2.0), np.float32(2.5)
    # some cells start outside the clamps: touched ones are clamped, the rest keep their bits
    lo = rng.uniform(lmin - 1, lmax + 1, shape).astype(np.float32)
    obs = rng.uniform(size=shape) < 0.3
    touched = rng.uniform(size=shape) < 0.5
    # untouched sums are -0.0; a touched sum may be exactly +0.0 (still clamped and observed)
    inc = np.where(touched, rng.uniform(-4, 4, shape), -0.0).astype(np.float32)
    zero_sum = touched & (rng.uniform(size=shape) < 0.3)
    inc[zero_sum] = 0.0
    box = (1, 6, 2, 8)
    r0, r1, c0, c1 = box
    inner = np.zeros(shape, bool)
    inner[r0:r1, c0:c1] = True
    hit = inner & touched
    assert (hit & zero_sum & ((lo < lmin) | (lo > lmax))).any()  # the case is exercised
    assert (~hit & ((lo < lmin) | (lo > lmax))).any()
    expect_lo, expect_obs = lo.copy(), obs.copy()
    expect_lo[hit] = np.clip(lo[hit] + inc[hit], lmin, lmax)
    expect_obs |= hit
    inc0 = inc.copy()
    flat_inc = inc.reshape(-1)
    _tc.merge_increments(lo.reshape(-1), obs.reshape(-1).view(np.uint8), flat_inc,
                        flat_inc.view(np.uint32), shape[1], *box, lmin, lmax)  # fmt: skip
    assert _tc.merge_increments.signatures
    np.testing.assert_array_equal(lo, expect_lo)  # untouched cells: the same bits
    np.testing.assert_array_equal(obs, expect_obs)
    np.testing.assert_array_equal(inc.view(np.uint32), inc0.view(np.uint32))  # only read


def test_with_clamps_binding_the_second_part_is_added_and_clamped_once():
    # clamps that bind (P 0.005 / 0.995: log-odds -+5.3): the first part on one core, then
    # each cell the second part touched gets the sum of that part's increments, clamped
    # once. The reference sums them on a grid whose clamps never bind; the kernel clips cell
    # probabilities to the grid's clamps before their logit, and the 9-bin model's smallest
    # cell probability (0.01) lies inside both, so the increments are the same
    geometry = GridGeometry(0.1, 60, 45)
    batch = scans(geometry, 3, seed=5)
    grid = start_grid(geometry, 2, 0.005)
    two = grid.copy()
    balanced(two, batch, FixedSplit(len(batch), 540))
    fields = ("origins_m", "angles_rad", "window_start_m", "masses", "n_bins")
    first = dataclasses.replace(batch, **{f: getattr(batch, f)[:540] for f in fields})
    second = dataclasses.replace(batch, **{f: getattr(batch, f)[540:] for f in fields})
    expect = grid.copy()
    apply_beams(expect, first, threads=1)
    sums = OccupancyGrid(geometry, clamp_min=UNCLAMPED, clamp_max=1 - UNCLAMPED)
    apply_beams(sums, second, threads=1)
    lmin, lmax = grid.clamp_log_odds
    hit = sums.observed
    expect.log_odds[hit] = np.clip(expect.log_odds[hit] + sums.log_odds[hit], lmin, lmax)
    expect.observed |= hit
    assert (expect.log_odds[hit] == lmin).any()  # the free clamp binds: sums hit it
    np.testing.assert_array_equal(two.observed, expect.observed)
    np.testing.assert_allclose(two.log_odds, expect.log_odds, rtol=0, atol=ROUNDING)
    one = grid.copy()
    apply_beams(one, batch, threads=1)
    assert np.abs(two.log_odds - one.log_odds).max() > 20 * ROUNDING  # one core clamps in order


def test_plan_splits_increments_by_their_cost_and_auto_runs_them():
    geometry = GridGeometry(0.1, 250, 200)
    large = scans(geometry, 40, seed=5, range_m=5.0)
    plan = plan_threads(geometry, large, "bayes", 2, "increments")
    first, second = plan.cost
    assert plan.box is None and abs(first - bu.INCREMENT_COST * second) < 0.01 * (first + second)
    composed = plan_threads(geometry, large, "bayes", 2, "composed")
    assert composed.split > plan.split  # composed cells cost more: fewer beams for it
    # auto splits it (a second CPU permitting); 40 scans from one spot each clamp cells
    # near the origins, so only the counts and marks must equal one core's here
    one, two, n1, n2 = run_both(large, OccupancyGrid(geometry), "center_point", threads="auto")
    assert n1 == n2
    np.testing.assert_array_equal(one.observed, two.observed)


def test_a_caller_failing_after_the_second_core_summed_its_part_merges_nothing(monkeypatch):
    # the cores take turns: this thread's first claim is applied, the second core sums its
    # claim, then this thread fails on its second claim: the sums must not reach the grid,
    # and the next batch (private grid rebuilt) is whole
    geometry = GridGeometry(0.1, 60, 45)
    batch = unclamped_batch(9, 1200, geometry, False)
    grid = moderate_grid(geometry, 5)
    monkeypatch.setattr(bu, "_Claims", Alternating)
    calls = {"main": 0, "second": 0}
    claim_part = bu._claim_part

    syncs = []

    def failing(loop, sync, side, *a):
        if threading.current_thread() is threading.main_thread():
            calls["main"] += 1
            syncs.append(sync)
            if calls["main"] == 2:
                # this thread's second claim, once the second core has summed its first
                deadline = time.monotonic() + 30
                while sync[_tc.SYNC_COUNT] == 0:
                    assert time.monotonic() < deadline, "the second core never summed"
                    time.sleep(1e-3)
                raise KeyboardInterrupt
        else:
            calls["second"] += 1
        return claim_part(loop, sync, side, *a)

    monkeypatch.setattr(bu, "_claim_part", failing)
    two = grid.copy()
    with pytest.raises(KeyboardInterrupt):
        apply_beams(two, batch, threads=2, merge="increments")
    monkeypatch.setattr(bu, "_claim_part", claim_part)
    # the second core had summed a part (its task has ended: the call joined it)
    assert calls["second"] >= 1 and syncs[0][_tc.SYNC_COUNT] > 0
    first = max(bu.CLAIM_MIN_BEAMS, len(batch) // 4)  # this thread's first claim
    fields = ("origins_m", "angles_rad", "window_start_m", "masses", "n_bins")
    head = dataclasses.replace(batch, **{f: getattr(batch, f)[:first] for f in fields})
    expect = grid.copy()
    apply_beams(expect, head, threads=1)
    np.testing.assert_array_equal(two.log_odds, expect.log_odds)  # no sums merged
    np.testing.assert_array_equal(two.observed, expect.observed)
    one, again, n1, n2 = run_both(batch, grid, "center_point")
    assert_same_updates(one, again, n1, n2)


def test_an_interrupted_batch_merges_nothing_and_the_next_one_is_whole(monkeypatch):
    geometry = GridGeometry(0.1, 60, 45)
    batch = unclamped_batch(9, 300, geometry, False)
    grid = moderate_grid(geometry, 5)
    before = grid.copy()
    two_core.interrupt(monkeypatch, grid, batch, "increments")
    # the second core's half of the merge did not run: the grid is as it was
    np.testing.assert_array_equal(grid.log_odds, before.log_odds)
    np.testing.assert_array_equal(grid.observed, before.observed)
    one, two, n1, n2 = run_both(batch, before, "center_point")
    assert_same_updates(one, two, n1, n2)


def _run_python(code: str) -> str:
    """``code`` in a fresh interpreter, with a time limit: a hang fails instead of stopping
    the suite (the pool's thread would also keep this process from exiting)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return done.stdout


_SETUP = (
    "import os, signal, threading, time\n"
    "import framework.beam_update as bu\n"
    "from tests.kernels.test_two_core_increments import Alternating\n"
    "bu._Claims = Alternating  # the second core takes part in every two-core batch\n"
    "from framework.grid import GridGeometry, OccupancyGrid\n"
    "from tests.kernels.test_two_core import scans\n"
    "g = GridGeometry(0.1, 60, 45)\n"
    "batch = scans(g, 2, seed=9)\n"
    "run = lambda grid=None: bu.apply_beams(grid or OccupancyGrid(g), batch, threads=2,\n"
    "                                       merge=MERGE)\n"
    "run()\n"
)


def _second_core_does(merge: str, name: str, action: str, when: str = "True") -> str:
    """The start of a script: a two-core batch run once, then ``bu.<name>`` doing
    ``action`` first when the second core calls it and ``when`` holds (``orig`` is the
    real one, ``a`` its arguments, ``seen`` a list the test prints)."""
    return (
        f"MERGE = {merge!r}\n" + _SETUP + f"orig = bu.{name}\n"
        "seen = []\n"
        "def patched(*a):\n"
        f"    if threading.current_thread() is not threading.main_thread() and {when}:\n"
        f"        {action}\n"
        "    return orig(*a)\n"
        f"bu.{name} = patched\n"
    )


PART = {"increments": "_claim_part", "composed": "_compose_part"}
"""What the second core calls to apply its beams, by merge."""
SUMMED = {"increments": "a[1][bu._tc.SYNC_COUNT] > 0", "composed": "True"}
"""When the second core's call of ``PART`` comes once it has summed a part (increments: its
count in the sync array; composed: its one call). With the cores taking turns on the
script's batch (720 beams, claims of 256), the increments' second core claims once, then
the caller claims the rest and waits to meet it."""

INTERRUPT_AT = "threading.Timer({}, lambda: os.kill(os.getpid(), signal.SIGINT)).start()\n"


@pytest.mark.parametrize("merge", ["increments", "composed"])
def test_an_interrupt_while_waiting_for_the_second_core_leaves_no_thread_stuck(merge):
    # Ctrl-C arrives while this thread waits for a slow second part (to meet it): the
    # call raises, the second core is released, and the next two-core batch completes
    # (increments: the caller's phase once the slow call is over is 1, arrived: it was
    # waiting to meet when interrupted)
    phase = "seen.append(int(a[1][bu._tc.SYNC_PHASE]))" if merge == "increments" else "0"
    out = _run_python(
        _second_core_does(merge, PART[merge], f"time.sleep(0.5); {phase}", SUMMED[merge])
        + INTERRUPT_AT.format(0.2)
        + "try:\n    run()\nexcept KeyboardInterrupt:\n    print('interrupted')\n"
        f"bu.{PART[merge]} = orig\nrun()\nprint('next batch done', *seen)\n"
    )
    expect_phase = ["1"] if merge == "increments" else []
    assert out.split() == ["interrupted", "next", "batch", "done", *expect_phase]


def test_an_interrupt_during_the_second_cores_merge_waits_for_it_before_raising():
    # Ctrl-C while this thread waits for the second core's half of the merge: the call must
    # not return (or raise) while that thread still writes the grid
    out = _run_python(
        _second_core_does("increments", "_merge_second_half", "time.sleep(0.6)")
        + INTERRUPT_AT.format(0.3)
        + "grid = OccupancyGrid(g)\n"
        "try:\n    run(grid)\nexcept KeyboardInterrupt:\n    print('interrupted')\n"
        "lo, obs = grid.log_odds.copy(), grid.observed.copy()\n"
        "time.sleep(1.0)\n"
        "print((grid.log_odds != lo).sum(), (grid.observed != obs).sum())\n"
    )
    assert out.split() == ["interrupted", "0", "0"]


@pytest.mark.parametrize("merge", ["increments", "composed"])
def test_a_failing_second_core_raises_its_error_here_and_leaves_no_thread_stuck(merge):
    # it fails holding a summed (or composed) part
    out = _run_python(
        _second_core_does(merge, PART[merge], "raise MemoryError('second core')", SUMMED[merge])
        + "try:\n    run()\nexcept MemoryError as e:\n    print('raised', e)\n"
        f"bu.{PART[merge]} = orig\nrun()\nprint('next batch done')\n"
    )
    assert out.split() == ["raised", "second", "core", "next", "batch", "done"]


def test_merge_is_checked_and_the_fusion_config_passes_it(monkeypatch):
    from framework.fusion.base import FusionConfig
    from framework.fusion.global_grid import update_with_view

    with pytest.raises(ValueError, match="merge must be one of"):
        apply_beams(OccupancyGrid(GEOMETRIES[0]), random_batch(0, 3), merge="sum")  # type: ignore[arg-type]
    cfg = FusionConfig(threads=2, two_core_merge="increments")
    seen = {}

    def spy(grid, batch, **kw):
        seen.update(kw)
        return 0

    import framework.fusion.global_grid as gg
    from framework.blackboard import DropCounter
    from framework.geometry import Pose2D
    from framework.observations import RangeObservation
    from framework.sensor_models import GaussianRangeModel

    monkeypatch.setattr(gg, "apply_beams", spy)
    obs = RangeObservation(0, "s", np.zeros((1, 2)), np.zeros(1), np.ones(1), np.ones(1, bool))
    update_with_view(OccupancyGrid(GEOMETRIES[1]), GaussianRangeModel(0.05, 0.1), obs,
                     Pose2D(1.0, 1.0, 0.0), cfg, DropCounter())  # fmt: skip
    assert seen["merge"] == "increments" and seen["threads"] == 2


def test_warm_up_prepares_the_increments_merge():
    import subprocess
    import sys

    code = (
        "import framework.beam_update as bu\n"
        "from framework.kernels import _beam_update as k, _two_core as tc\n"
        "ends = (k.grid_claim_loop, k.sums_claim_loop, tc.check_in, tc.first_claimed,\n"
        "        tc.merge_half, tc.reset_sums, tc.go_alone, tc.give_up, tc.abandon_claims,\n"
        "        tc.abort)\n"
        "bu.warm_up('center_point', 'bayes', threads=2)\n"
        "assert not any(f.signatures for f in ends)\n"
        "bu.warm_up('center_point', 'bayes', threads=2, merge='increments')\n"
        "assert all(f.signatures for f in ends)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
