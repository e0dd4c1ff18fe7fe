"""The IR controller's emulator and the pyserial driver, tested against each other.

Everything runs over a real pseudo-terminal: the emulator's thread serves the master, the
driver opens the slave with ``serial.serial_for_url`` (``serialposix.Serial``: termios,
select, EIO on unplug). Seeded; no hardware, no network.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest

from framework.geometry import Pose2D
from framework.sim.world import World, WorldConfig
from plugins.ir_pentax import protocol as p
from plugins.ir_pentax.calibration import default_calibration
from plugins.ir_pentax.driver import PentaxDriver
from plugins.ir_pentax.emulator import PentaxEmulator, range_sigma_m
from plugins.ir_pentax.mounting import DEFAULT_MOUNTING
from plugins.ir_pentax.protocol import CommandType, Mode, NakError, SensorStatus

# Appendix B (SCREEN.C), written out independently of plugins/ir_pentax/mounting.py.
SCREEN_MM = [(700, 40), (700, 490), (650, 490), (600, 490), (130, 490), (80, 490), (30, 490),
             (30, 40)]  # fmt: skip
SCREEN_DEG = [55, 75, 110, 60, 120, 70, 105, 125]
ORIGINS = np.array([((y - 510) / 1000, (360 - x) / 1000) for x, y in SCREEN_MM])
DIRECTIONS = np.radians(np.array(SCREEN_DEG, dtype=float) - 90.0)
MOUNTING = (ORIGINS, DIRECTIONS)

WALL_FACE_X_M = 1.975  # a 5 cm wall centred on x = 2 m
HALF_BEAM = math.radians(3.0)
CAL = default_calibration()


def wall_world() -> World:
    return World.from_config(
        WorldConfig.model_validate(
            {
                "name": "wall",
                "bounds_m": [-5, -5, 5, 5],
                "obstacles": [
                    {"kind": "wall", "points_m": [[2.0, -4.0], [2.0, 4.0]], "thickness_m": 0.05}
                ],
            }
        )
    )


def expected_wall_ranges() -> np.ndarray:
    """Nearest of the five rays across each 6-degree beam to the plane x = 1.975 (pose 0)."""
    rays = DIRECTIONS[:, None] + np.linspace(-HALF_BEAM, HALF_BEAM, 5)[None, :]
    return ((WALL_FACE_X_M - ORIGINS[:, :1]) / np.cos(rays)).min(axis=1)


def emulator(**kw: object) -> PentaxEmulator:
    kw.setdefault("seed", 7)
    return PentaxEmulator(wall_world(), lambda: Pose2D(0.0, 0.0, 0.0), MOUNTING, **kw)  # type: ignore[arg-type]


@pytest.fixture
def emu() -> Iterator[PentaxEmulator]:
    with emulator() as e:
        yield e


def driver(url: str, **kw: object) -> PentaxDriver:
    kw.setdefault("sensor_time_s", 0.0)  # simulated line timing: replies come at once
    return PentaxDriver(url, **kw)  # type: ignore[arg-type]


def test_default_mounting_matches_appendix_b() -> None:
    o, d = DEFAULT_MOUNTING
    np.testing.assert_allclose(o, ORIGINS)
    np.testing.assert_allclose(d, DIRECTIONS)
    world = wall_world()
    emu = PentaxEmulator(world, lambda: Pose2D(0.0, 0.0, 0.0))  # the default is that one
    np.testing.assert_allclose(emu.origins, ORIGINS)
    np.testing.assert_allclose(emu.directions, DIRECTIONS)


def test_thousand_scans_lose_nothing_and_see_the_wall(emu: PentaxEmulator) -> None:
    n = 1000
    with driver(emu.slave_path, timeout_s=0.25) as drv:
        results = [drv.scan() for _ in range(n)]
        c = drv.counters()
        assert not drv.stale
    assert all(r is not None for r in results)
    assert [r.seq for r in results if r] == [k % 256 for k in range(n)]
    status = np.array([r.status for r in results if r])
    assert (status == SensorStatus.OK).all()  # every beam hits the wall within range
    raw = np.array([r.values for r in results if r], dtype=float)
    ranges, st = CAL.interpolate(np.arange(8)[None, :], raw)
    assert (st == 0).all()
    truth = expected_wall_ranges()
    np.testing.assert_allclose(emu.true_ranges(np.arange(8)), truth, atol=1e-9)
    # Gaussian noise around the truth with Table 3.1's sigma (mean to 1 cm, sd to 15%).
    np.testing.assert_allclose(ranges.mean(axis=0), truth, atol=0.01)
    np.testing.assert_allclose(ranges.std(axis=0), range_sigma_m(truth), rtol=0.15)
    assert c["scans_ok"] == n and emu.replies_sent == n == c["decoder.frames"]
    for key in ("timeouts", "retries", "stale_replies", "seq_gaps", "serial_errors"):
        assert c[key] == 0, key
    assert c["decoder.bytes_fed"] == c["decoder.frame_bytes"] == n * p.SCAN_FRAME_BYTES
    assert c["reads"] <= 3 * n  # no busy loop: one blocking read, then what is waiting


def test_simulated_timing_fits_the_300_ms_budget(emu: PentaxEmulator) -> None:
    request = p.frame_time_s(CommandType.SCAN_ALL, 9600)
    scan = emu.scan_time_s(8)
    reply = p.scan_frame_time_s(9600)
    total = request + scan + reply
    print(
        f"\nSCAN_ALL at 9600 baud: request {request * 1e3:.1f} ms + 8 x "
        f"{emu.sensor_time_s * 1e3:.0f} ms scan + reply {reply * 1e3:.1f} ms "
        f"= {total * 1e3:.1f} ms (budget 300 ms)"
    )
    assert total == pytest.approx(emu.exchange_time_s(CommandType.SCAN_ALL))
    assert total <= 0.300
    with driver(emu.slave_path) as drv:
        stamps = [r.stamp_ms for r in (drv.scan() for _ in range(20)) if r]
    assert len(stamps) == 20
    assert emu.emulated_time_s == pytest.approx(20 * total)
    assert emu.last_reply_wire_s == pytest.approx(reply)
    # each scan starts one exchange after the previous one (stamps rounded to 1 ms)
    assert all(abs(b - a - total * 1e3) <= 1 for a, b in zip(stamps, stamps[1:], strict=False))


def test_wall_timing_one_scan_measured() -> None:
    with emulator(line_timing="wall") as emu, PentaxDriver(emu.slave_path) as drv:
        times = []
        for _ in range(3):
            t0 = time.monotonic()
            assert drv.scan() is not None
            times.append(time.monotonic() - t0)
    expected = emu.exchange_time_s() - p.frame_time_s(CommandType.SCAN_ALL, 9600)
    print(
        f"\nwall timing over the pty: SCAN_ALL took {', '.join(f'{t * 1e3:.1f}' for t in times)}"
        f" ms (the emulator holds each reply {expected * 1e3:.1f} ms; a pty has no baud)"
    )
    assert min(times) >= 0.2  # a lower bound only: the reply cannot come before its scan


def test_unplug_makes_the_driver_stale_and_replug_resumes(emu: PentaxEmulator) -> None:
    assert emu.link_path is not None
    with driver(str(emu.link_path)) as drv:
        assert all(drv.scan() is not None for _ in range(5))
        assert not drv.stale
        emu.unplug()
        assert not emu.link_path.is_symlink()  # gone, like a USB adapter's device node
        t0 = time.monotonic()
        assert drv.scan() is None
        assert time.monotonic() - t0 < drv.attempt_s(CommandType.SCAN_ALL)
        c = drv.counters()
        assert drv.stale and c["serial_errors"] >= 1
        for _ in range(5):  # unplugged: every call fails fast, nothing busy
            t0 = time.monotonic()
            assert drv.scan() is None
            assert time.monotonic() - t0 < drv.timeout_s + 0.2
        emu.replug()
        calls = 1
        while drv.scan() is None:  # at most backoff_max_s / 50 ms calls
            assert calls < 40, "no scan after replug within 40 calls"
            calls += 1
            time.sleep(0.05)
        print(f"\nreplug: scans resumed on call {calls}; counters {drv.counters()}")
        assert not drv.stale
        assert drv.counters()["reconnects"] == 1
        assert all(drv.scan() is not None for _ in range(5))


def test_stale_after_a_silence(emu: PentaxEmulator) -> None:
    offset = [0.0]

    def clock() -> float:
        return time.monotonic() + offset[0]

    with driver(emu.slave_path, clock=clock) as drv:
        assert drv.scan() is not None and not drv.stale
        offset[0] = drv.stale_after_s + 0.1
        assert drv.stale  # no valid reply for stale_after_s
        assert drv.scan() is not None and not drv.stale


def test_backoff_is_bounded_exponential_and_never_blocks_long(tmp_path) -> None:  # type: ignore[no-untyped-def]
    now = [0.0]
    sleeps: list[float] = []

    def sleep(dt: float) -> None:
        sleeps.append(dt)
        now[0] += dt

    drv = PentaxDriver(
        str(tmp_path / "ttyNONE"), clock=lambda: now[0], sleep=sleep, backoff_max_s=0.4
    )
    attempts = [0.0]
    failures = drv.counters()["reconnect_failures"]
    while now[0] < 2.0:
        assert drv.scan() is None
        if drv.counters()["reconnect_failures"] > failures:
            failures = drv.counters()["reconnect_failures"]
            attempts.append(now[0])
        now[0] += 0.01  # the caller's loop
    gaps = np.diff(attempts)
    np.testing.assert_allclose(gaps[:4], [0.05, 0.1, 0.2, 0.4], atol=0.011)
    np.testing.assert_allclose(gaps[4:], 0.4, atol=0.011)  # capped at backoff_max_s
    assert max(sleeps) <= drv.timeout_s
    assert drv.stale and drv.counters()["reconnects"] == 0


def test_commands_modes_version_and_read_one(emu: PentaxEmulator) -> None:
    with driver(emu.slave_path) as drv:
        v = drv.version()
        assert v is not None and v.n_sensors == 8 and v.ident.startswith("PENTAX")
        one = drv.read_one(3)
        assert one is not None
        assert one.status[3] == SensorStatus.OK
        assert (np.delete(one.status, 3) == SensorStatus.NOT_SAMPLED).all()
        assert (np.delete(one.values, 3) == 0).all()
        assert drv.set_mode(Mode.CALIBRATED) and drv.mode == Mode.CALIBRATED
        mm = drv.scan()
        assert mm is not None and mm.mode == Mode.CALIBRATED
        # sigma at 2.9 m is 6 cm: 5 sigma
        np.testing.assert_allclose(mm.values / 1000.0, expected_wall_ranges(), atol=0.35)
        with pytest.raises(p.ProtocolError):
            drv.read_one(8)  # refused before anything is sent


def test_stream_in_simulated_timing_is_pumped(emu: PentaxEmulator) -> None:
    with driver(emu.slave_path) as drv:
        assert not drv.set_stream(100)  # shorter than a scan plus a SCAN frame
        assert drv.last_nak is not None and drv.last_nak.error == NakError.BAD_ARGUMENT
        assert drv.set_stream(250)
        got = []
        for _ in range(5):
            assert emu.pump_stream()
            got.append(drv.read_streamed(timeout_s=1.0))
        assert all(r is not None and r.streamed for r in got)
        assert [r.seq for r in got if r] == [0, 1, 2, 3, 4]
        stamps = np.diff([r.stamp_ms for r in got if r])
        assert (np.abs(stamps - 250) <= 1).all()  # one period apart in emulated time
        assert drv.scan() is not None  # commands still work while streaming
        assert drv.set_stream(0) and not emu.pump_stream()
        c = drv.counters()
        assert c["stream_frames"] == 5 and c["stream_lost"] == 0


def test_stream_in_wall_timing_runs_by_itself() -> None:
    with emulator(line_timing="wall") as emu, PentaxDriver(emu.slave_path) as drv:
        assert drv.set_stream(emu.min_stream_period_ms)
        got = [drv.read_streamed() for _ in range(3)]
        assert drv.set_stream(0)
    assert [r.seq for r in got if r] == [0, 1, 2]


def test_emulator_naks_per_the_readme() -> None:
    emu = emulator()
    decode = p.parse_frame

    def answer(frame: bytes) -> p.Message | None:
        out = emu.respond(frame)
        return decode(out) if out else None

    bad_crc = bytearray(p.encode_command(CommandType.SCAN_ALL, 42))
    bad_crc[-1] ^= 1
    nak = answer(bytes(bad_crc))
    assert nak == p.Nak(NakError.BAD_CRC, CommandType.SCAN_ALL)
    assert p.decode_frame(emu.respond(bytes(bad_crc))).seq == 42  # SEQ echoed
    reply_typed = p.encode_ack(5, CommandType.SET_MODE)
    assert answer(reply_typed) == p.Nak(NakError.UNKNOWN_COMMAND, p.ReplyType.ACK)
    read_nine = p.encode_frame(CommandType.READ_ONE, 1, b"\x09")
    assert answer(read_nine) == p.Nak(NakError.BAD_ARGUMENT, CommandType.READ_ONE)
    mode_two = p.encode_frame(CommandType.SET_MODE, 2, b"\x02")
    assert answer(mode_two) == p.Nak(NakError.BAD_ARGUMENT, CommandType.SET_MODE)
    bad_crc_reply = bytearray(reply_typed)
    bad_crc_reply[-1] ^= 1
    assert answer(bytes(bad_crc_reply)) is None  # not a command: line noise, no answer
    assert answer(b"\xa5\x5a\x00\x7f\x00\x00\x00") is None  # undefined TYPE
    assert emu.intact_replies and all(r.raw for r in emu.intact_replies)


def test_no_echo_and_too_near() -> None:
    world = wall_world()
    far = PentaxEmulator(world, lambda: Pose2D(-3.0, 0.0, math.pi), MOUNTING, seed=1)
    v, st = far.measure(range(8))  # facing away from the wall: nothing within 4.9 m
    assert (st == SensorStatus.NO_ECHO).all() and (v == 0).all()
    near = PentaxEmulator(world, lambda: Pose2D(1.9, 0.0, 0.0), MOUNTING, seed=1)
    v, st = near.measure(range(8))  # sensors 1..6 at most 0.1 m from the wall
    assert (st[1:7] == SensorStatus.TOO_NEAR).all() and (v[1:7] == 0).all()


def test_driver_on_loop_url_rejects_its_own_echo() -> None:
    with PentaxDriver("loop://", timeout_s=0.05, retries=1, sensor_time_s=0.0) as drv:
        assert drv.scan() is None
        c = drv.counters()
    assert c["timeouts"] == 2 and c["retries"] == 1
    # a SCAN_ALL has LEN 0, which no reply has: each echo is rejected at its LEN byte
    assert c["decoder.rejected_frames.bad_length"] == 2
