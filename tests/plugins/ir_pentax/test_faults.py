"""Fault injection between the IR controller's emulator and the driver, over a real pty.

Each test injects faults into the emulator's replies and checks that (a) every reply the
emulator sent intact is decoded by the driver, byte for byte and in order (nothing lost, no
phantom frame), and (b) each injected fault shows up in the driver's counters, exactly
where the protocol says it must. The byte stream is deterministic (seeded noise and
faults, simulated line timing stamps the frames with emulated time), so the equalities are
exact for these seeds; only a reply later than the driver's timeout (a heavily loaded
machine) could break them.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from plugins.ir_pentax import protocol as p
from plugins.ir_pentax.driver import PentaxDriver
from plugins.ir_pentax.emulator import PentaxEmulator
from plugins.ir_pentax.faults import FaultConfig, FaultInjector
from plugins.ir_pentax.protocol import SensorStatus
from tests.plugins.ir_pentax.test_emulator_driver import driver, emulator

SCAN = p.SCAN_FRAME_BYTES


@contextmanager
def faulty(**faults: object) -> Iterator[tuple[PentaxEmulator, PentaxDriver]]:
    faults.setdefault("seed", 3)
    with emulator(faults=FaultConfig(**faults)) as emu:  # type: ignore[arg-type]
        link = str(emu.link_path)
        with driver(link, history=100_000) as drv:
            yield emu, drv


def check_intact_all_decoded(emu: PentaxEmulator, drv: PentaxDriver) -> dict[str, int]:
    c = drv.counters()
    assert [f.raw for f in drv.history] == [r.raw for r in emu.intact_replies]
    assert c["decoder.frames"] == len(emu.intact_replies)
    assert c["decoder.frame_bytes"] == SCAN * len(emu.intact_replies)
    assert c["decoder.bytes_fed"] == emu.bytes_written  # every byte sent was read
    return c


def corrupted_replies(emu: PentaxEmulator) -> set[int]:
    return {e.reply for e in emu.injector.log if e.kind in ("bit_flip", "drop_byte")}


def expected_failed_scans(emu: PentaxEmulator, attempts: int) -> int:
    """Replay the driver's retry rule over the emulator's reply sequence."""
    bad, failed, run = corrupted_replies(emu), 0, 0
    for i in range(emu.replies_sent):
        if i in bad:
            run += 1
            if run == attempts:
                failed, run = failed + 1, 0
        else:
            run = 0
    return failed


def offsets(emu: PentaxEmulator, kind: str) -> np.ndarray:
    """Byte offsets in the frame of the flips (bit index // 8) or drops."""
    d = np.array([e.detail for e in emu.injector.log if e.kind == kind], dtype=int)
    return d // 8 if kind == "bit_flip" else d


def nonzero(c: dict[str, int]) -> dict[str, int]:
    return {k: n for k, n in c.items() if n and k != "reads"}


def discarded(c: dict[str, int]) -> int:
    return sum(n for k, n in c.items() if k.startswith("decoder.discarded_bytes."))


def rejected(c: dict[str, int], *reasons: str) -> int:
    return sum(c[f"decoder.rejected_frames.{r}"] for r in reasons)


def test_fault_config_is_validated() -> None:
    for bad in ({"garbage_p": 1.5}, {"stalled_sensor": 8}, {"disconnect_after": 0}):
        with pytest.raises(ValueError):
            FaultConfig(**bad)  # type: ignore[arg-type]


def test_injector_is_seeded() -> None:
    frame = p.encode_scan(1, [100] * 8, [0] * 8)
    cfg = FaultConfig(garbage_p=0.5, bit_flip_p=0.3, drop_byte_p=0.3, delay_p=0.1, seed=9)
    runs = []
    for _ in range(2):
        inj = FaultInjector(cfg)
        runs.append(([inj.apply(frame, 1) for _ in range(200)], inj.log))
    assert runs[0] == runs[1]
    assert inj.counts["garbage_bytes"] == sum(e.detail for e in inj.log if e.kind == "garbage")


def test_garbage_has_no_sync_byte_and_leaves_the_frame_alone() -> None:
    frame = p.encode_scan(1, [100] * 8, [0] * 8)
    inj = FaultInjector(FaultConfig(garbage_p=1.0, seed=5))
    for _ in range(500):
        sent = inj.apply(frame, 1)
        n = len(sent.data) - SCAN
        assert 1 <= n <= 20 and sent.intact and sent.data[n:] == frame
        assert p.SYNC1 not in sent.data[:n]


def test_garbage_is_counted_exactly() -> None:
    with faulty(garbage_p=0.3) as (emu, drv):
        results = [drv.scan() for _ in range(300)]
        c = check_intact_all_decoded(emu, drv)
    f = emu.faults_injected
    print(f"\ngarbage: {f['garbage']} replies, {f['garbage_bytes']} bytes injected; {nonzero(c)}")
    assert all(r is not None for r in results) and f["garbage"] > 50
    # no 0xA5 in the garbage, so no false candidate: the decoder's garbage count is exact
    assert c["decoder.discarded_bytes.garbage"] == f["garbage_bytes"] == discarded(c)
    assert rejected(c, "bad_length", "unknown_type", "bad_crc", "truncated") == 0
    assert c["timeouts"] == c["retries"] == 0


def test_bit_flips_are_rejected_where_they_land() -> None:
    with faulty(bit_flip_p=0.1) as (emu, drv):
        results = [drv.scan() for _ in range(200)]
        c = check_intact_all_decoded(emu, drv)
    flips = offsets(emu, "bit_flip")
    at = f"sync {np.sum(flips < 2)}, LEN/TYPE {np.sum((flips >= 2) & (flips < 4))}"
    print(f"\nbit flips: {len(flips)} ({at}, SEQ..CRC {np.sum(flips >= 4)}); {nonzero(c)}")
    assert len(flips) == emu.faults_injected["bit_flip"] > 10
    assert c["timeouts"] == len(flips)  # each flipped reply costs its request a timeout
    # SEQ, payload or CRC flipped: the frame is whole and fails its CRC
    assert c["decoder.rejected_frames.bad_crc"] == np.sum(flips >= 4)
    # LEN or TYPE flipped: rejected at that byte
    assert rejected(c, "bad_length", "unknown_type") == np.sum((flips >= 2) & (flips < 4))
    # a sync byte flipped: no candidate at all, the 34 bytes are garbage; all in all every
    # byte of every flipped frame is discarded, and nothing else
    assert discarded(c) == SCAN * len(flips) and c["decoder.buffered"] == 0
    assert sum(r is None for r in results) == expected_failed_scans(emu, drv.retries + 1)


def test_dropped_bytes_cost_a_timeout_each() -> None:
    with faulty(drop_byte_p=0.1) as (emu, drv):
        results = [drv.scan() for _ in range(200)]
        c = check_intact_all_decoded(emu, drv)
    drops = offsets(emu, "drop_byte")
    print(f"\ndropped bytes: {len(drops)}; {nonzero(c)}")
    assert len(drops) == emu.faults_injected["drop_byte"] > 10
    assert c["timeouts"] == len(drops)
    # a cut frame is decided when the next reply's bytes complete it: a bad CRC when its
    # header survived (drop at SEQ or later), else rejected at LEN/TYPE or no candidate;
    # the last one may still be waiting in the decoder
    assert c["decoder.rejected_frames.bad_crc"] + (c["decoder.buffered"] > 0) >= np.sum(drops >= 4)
    assert discarded(c) + c["decoder.buffered"] == (SCAN - 1) * len(drops)
    assert sum(r is None for r in results) == expected_failed_scans(emu, drv.retries + 1)


def test_mixed_faults_lose_no_intact_reply() -> None:
    with faulty(garbage_p=0.1, bit_flip_p=0.1, drop_byte_p=0.1, seed=11) as (emu, drv):
        results = [drv.scan() for _ in range(200)]
        c = check_intact_all_decoded(emu, drv)
    f = emu.faults_injected
    bad = corrupted_replies(emu)
    print(f"\nmixed: injected {nonzero(f)}; {len(bad)} corrupted replies; {nonzero(c)}")
    assert f["garbage"] > 5 and f["bit_flip"] > 5 and f["drop_byte"] > 5
    assert c["timeouts"] == len(bad)
    assert c["scans_ok"] == sum(r is not None for r in results)
    assert sum(r is None for r in results) == expected_failed_scans(emu, drv.retries + 1)
    lost_bytes = emu.bytes_written - SCAN * len(emu.intact_replies)
    assert discarded(c) + c["decoder.buffered"] == lost_bytes
    assert discarded(c) >= f["garbage_bytes"]  # (a cut frame may claim some as bad_crc)


def test_delayed_replies_arrive_stale() -> None:
    # 0.21 s: past the 0.143 s attempt budget, before the retry's deadline (0.286 s)
    with faulty(delay_p=0.1, delay_s=0.21) as (emu, drv):
        results = [drv.scan() for _ in range(100)]
        c = check_intact_all_decoded(emu, drv)
    n = emu.faults_injected["delay"]
    print(f"\ndelays: {n}; {nonzero(c)}")
    assert n > 3 and all(r is not None for r in results)
    assert c["timeouts"] == c["stale_replies"] == n  # the late reply is recognised, dropped


def test_stalled_sensor_reports_stalled_for_that_index_only() -> None:
    with faulty(stalled_sensor=3) as (emu, drv):
        scans = [drv.scan() for _ in range(20)]
        one = drv.read_one(3)
        other = drv.read_one(2)
    for r in scans:
        assert r is not None
        assert r.status[3] == SensorStatus.STALLED and r.values[3] == 0
        assert (np.delete(r.status, 3) == SensorStatus.OK).all()
    assert one is not None and one.status[3] == SensorStatus.STALLED
    assert other is not None and other.status[3] == SensorStatus.NOT_SAMPLED
    assert other.status[2] == SensorStatus.OK
    assert emu.faults_injected["stalled"] == 21  # the READ_ONE of sensor 2 did not sample 3


def test_disconnect_after_n_replies_then_replug() -> None:
    with faulty(disconnect_after=10, replug_after_s=0.3) as (emu, drv):
        assert all(drv.scan() is not None for _ in range(10))
        assert drv.scan() is None  # the 11th request: the line goes dead instead
        assert drv.stale and drv.counters()["serial_errors"] == 1
        t0 = time.monotonic()
        calls = 1
        while drv.scan() is None:
            assert calls < 60, "no scan after the replug"
            calls += 1
            time.sleep(0.02)
        print(f"\ndisconnect: resumed after {time.monotonic() - t0:.2f} s, {calls} calls")
        assert not drv.stale and drv.counters()["reconnects"] == 1
        assert emu.faults_injected["disconnect"] == 1
