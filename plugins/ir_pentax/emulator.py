"""An emulator of the IR array's controller (thesis 3.4.3) behind a real pseudo-terminal.

:class:`PentaxEmulator` is the controller's side of the protocol in
``plugins/ir_pentax/README.md``: it decodes the host's commands, samples the eight Pentax
sensors by ray casting a simulated :class:`~framework.sim.world.World` from the vehicle's
true pose, adds the thesis's range noise (Table 3.1), turns ranges into pulse widths with
the inverse calibration (fig. 3.21) and answers with SCAN, VERSION, ACK or NAK frames.

Two layers:

- :meth:`PentaxEmulator.handle` (bytes in, :class:`Reply` frames out) and
  :meth:`PentaxEmulator.respond` (the same with faults applied, as wire bytes) do no I/O,
  for in-process use;
- :meth:`PentaxEmulator.start` opens a pty (:func:`open_pty`) and serves it from a
  background thread, so a host opens the slave with ``serial.serial_for_url`` exactly like
  a USB adapter (``serialposix.Serial``: real termios, select, EIO on unplug).

Line timing: in ``"simulated"`` mode nothing sleeps; each exchange adds the request's and
the reply's wire time (bytes * 10 / baud) and the scan time (``sensor_time_s`` per sensor
sampled, default 25 ms, so 200 ms for SCAN_ALL) to :attr:`PentaxEmulator.emulated_time_s`,
which also stamps the SCAN frames. In ``"wall"`` mode each reply leaves scan time + its wire
time after its command came in (a pty itself ignores the baud rate). Streaming (SET_STREAM)
runs by itself only in wall mode; in simulated mode it is acknowledged and each
:meth:`PentaxEmulator.pump_stream` sends the next streamed frame, one period later in
emulated time (a free-running stream without sleeping would flood the line).
"""

from __future__ import annotations

import errno
import math
import os
import select
import shutil
import tempfile
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, NamedTuple

import numpy as np

from framework.geometry import Pose2D
from framework.sim.world import World
from plugins.ir_pentax import protocol as p
from plugins.ir_pentax.calibration import (
    CalibrationTable,
    ConversionMethod,
    SensorCalibration,
    default_calibration,
)
from plugins.ir_pentax.decoder import FrameDecoder
from plugins.ir_pentax.faults import FaultConfig, FaultInjector
from plugins.ir_pentax.mounting import DEFAULT_MOUNTING
from plugins.ir_pentax.protocol import CommandType, Mode, NakError, SensorStatus

LineTiming = Literal["simulated", "wall"]
Mounting = tuple[np.ndarray, np.ndarray]  # origins (8, 2) m, directions (8,) rad, vehicle

FIRMWARE_VERSION = (1, 0, 0)
FIRMWARE_ID = "PENTAX-IR8-EMU"
SENSOR_TIME_S = 0.025
"""Default multiplex time per sensor sampled: 8 x 25 ms = 200 ms for a SCAN_ALL."""

# Table 3.1: standard deviation of the readings against range.
SIGMA_RANGE_M = np.array([1.5, 3.0, 4.0, 4.8])
SIGMA_M = np.array([6.95, 66.17, 122.33, 219.42]) * 1e-3


def range_sigma_m(range_m: np.ndarray | float) -> np.ndarray:
    """Range noise sigma (m): piecewise linear through Table 3.1, constant outside 1.5-4.8 m."""
    return np.interp(np.asarray(range_m, dtype=np.float64), SIGMA_RANGE_M, SIGMA_M)


def as_mounting(mounting: Any) -> Mounting:
    """``(origins (8, 2), directions (8,))`` from a pair or an object with ``origins_m`` /
    ``directions_rad`` (or ``origins`` / ``directions``) attributes, shapes checked."""
    if isinstance(mounting, tuple | list):
        origins, directions = mounting
    else:
        origins = getattr(mounting, "origins_m", getattr(mounting, "origins", None))
        directions = getattr(mounting, "directions_rad", getattr(mounting, "directions", None))
    o = np.array(origins, dtype=np.float64)  # copies: the caller's arrays stay theirs
    d = np.array(directions, dtype=np.float64)
    if o.shape != (p.N_SENSORS, 2) or d.shape != (p.N_SENSORS,):
        raise ValueError(
            f"mounting needs origins (8, 2), directions (8,); got {o.shape}, {d.shape}"
        )
    return o, d


_REPLY_TYPE = {
    CommandType.SCAN_ALL: p.ReplyType.SCAN,
    CommandType.READ_ONE: p.ReplyType.SCAN,
    CommandType.SET_MODE: p.ReplyType.ACK,
    CommandType.GET_VERSION: p.ReplyType.VERSION,
    CommandType.SET_STREAM: p.ReplyType.ACK,
}
_SAMPLED = {CommandType.SCAN_ALL: p.N_SENSORS, CommandType.READ_ONE: 1}


class PtyPair(NamedTuple):
    master_fd: int
    slave_path: str
    slave_fd: int  # held open by the emulator so the master never sees a hang-up


def open_pty() -> PtyPair:
    """A raw-mode pty pair; the master is non-blocking (a full line drops bytes, like a UART
    without flow control, instead of stalling the emulator)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return PtyPair(master, os.ttyname(slave), slave)


class Reply(NamedTuple):
    """A reply frame before faults, with its SEQ and the device time before it is sent
    (scan time + its wire time; the delay in wall timing)."""

    frame: bytes
    seq: int
    latency_s: float


class SentReply(NamedTuple):
    """A reply that went on the wire with its frame bytes unmodified."""

    seq: int
    raw: bytes


class _CommandDecoder(FrameDecoder):
    """The decoder over every frame type (a reply TYPE is answered NAK UNKNOWN_COMMAND),
    also keeping the TYPE and SEQ of every command candidate that failed its CRC, which a
    NAK BAD_CRC echoes. ``FrameDecoder`` has no public hook for it, so this taps its
    ``_reject`` (called while the candidate is still in the buffer)."""

    def __init__(self) -> None:
        super().__init__()
        self.bad_crc: list[tuple[int, int]] = []

    def _reject(self, start: int, end: int, reason: str) -> None:
        if reason == "bad_crc":
            i = start - self._base
            if self._buf[i + 3] in p.COMMAND_TYPES:
                self.bad_crc.append((self._buf[i + 3], self._buf[i + 4]))
        super()._reject(start, end, reason)


class PentaxEmulator:
    """The controller: ``world`` seen from ``pose()`` (the vehicle's true pose, called at
    each scan) through the ``mounting`` (vehicle frame; default
    ``plugins.ir_pentax.mounting.DEFAULT_MOUNTING``, Appendix B). Each beam is
    ``rays_per_beam`` rays across ``beam_width_deg`` (3.4.3: about 6 degrees), nearest hit.
    A reading is the true range plus N(0, ``range_sigma(r)``), then rounded to the raw count
    of the inverse calibration (``range_to_raw``, through a per-count table for speed); no
    hit or beyond the table: NO_ECHO, value 0; nearer than the table: TOO_NEAR, value 0.
    CALIBRATED mode sends millimetres converted back from that raw reading by
    ``conversion`` (default the thesis's 32 us lookup table).
    """

    def __init__(
        self,
        world: World,
        pose: Callable[[], Pose2D],
        mounting: Any = None,
        calibration: CalibrationTable | None = None,
        *,
        beam_width_deg: float = 6.0,
        rays_per_beam: int = 5,
        max_range_m: float = 4.9,
        range_sigma: Callable[[np.ndarray], np.ndarray] | None = range_sigma_m,
        seed: int = 0,
        baud: int = 9600,
        line_timing: LineTiming = "simulated",
        sensor_time_s: float = SENSOR_TIME_S,
        faults: FaultConfig | None = None,
        conversion: ConversionMethod = "lookup_table",
        link_path: str | Path | None = None,
    ) -> None:
        if line_timing not in ("simulated", "wall"):
            raise ValueError(f"line_timing {line_timing!r}; valid: simulated, wall")
        if baud <= 0 or rays_per_beam < 1 or max_range_m <= 0 or sensor_time_s < 0:
            raise ValueError("baud, rays_per_beam, max_range_m > 0 and sensor_time_s >= 0")
        self.world, self.pose = world, pose
        self.origins, self.directions = as_mounting(
            DEFAULT_MOUNTING if mounting is None else mounting
        )
        self.calibration = calibration or default_calibration()
        # range_to_raw bisects 64 times per sensor per call (35 ms a scan); a table of the
        # forward PCHIP at every raw count inverts it by np.interp to within 0.03 count.
        self._inverse = [self._inverse_table(c) for c in self.calibration.sensors]
        half = math.radians(beam_width_deg) / 2
        self.ray_offsets: np.ndarray = (
            np.linspace(-half, half, rays_per_beam) if rays_per_beam > 1 else np.zeros(1)
        )
        self.max_range_m, self.range_sigma = max_range_m, range_sigma
        self.baud, self.line_timing, self.sensor_time_s = baud, line_timing, sensor_time_s
        self.conversion: ConversionMethod = conversion
        self.rng = np.random.default_rng(seed)
        self.injector = FaultInjector(faults)
        self.mode = Mode.RAW
        self.emulated_time_s = 0.0
        self.last_reply_wire_s = 0.0
        self.stream_period_ms = 0
        self._stream_seq = 0
        self._next_stream_s = 0.0
        self._decoder = _CommandDecoder()
        self.intact_replies: list[SentReply] = []
        self.replies_sent = 0
        self.bytes_written = 0
        self.tx_overrun_bytes = 0
        self.unplugs = 0
        self._t0 = time.monotonic()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pty: PtyPair | None = None
        self._gen = 0
        self._tx: deque[tuple[float, bytes, Reply, bool]] = deque()  # due, data, reply, intact
        self._tx_free_s = 0.0
        self._replug_at: float | None = None
        self._wake_r, self._wake_w = -1, -1
        self.thread_error: BaseException | None = None
        self._tmpdir: str | None = None
        self.link_path = Path(link_path) if link_path is not None else None
        self.true_ranges(np.arange(p.N_SENSORS))  # compile the ray caster before serving

    # -- sensing ------------------------------------------------------------------------------

    def true_ranges(self, sensors: np.ndarray) -> np.ndarray:
        """Nearest hit (m) over each sampled beam's rays from the current pose; inf: none."""
        pose = self.pose()
        k, m = len(sensors), len(self.ray_offsets)
        origins = pose.transform_points(self.origins[sensors])
        angles = (pose.theta + self.directions[sensors])[:, None] + self.ray_offsets[None, :]
        dist = self.world.raycast(np.repeat(origins, m, axis=0), angles.ravel(), self.max_range_m)
        return dist.reshape(k, m).min(axis=1)

    @staticmethod
    def _inverse_table(cal: SensorCalibration) -> tuple[np.ndarray, np.ndarray]:
        raw = np.unique(np.r_[np.arange(math.ceil(cal.raw[0]), cal.raw[-1]), cal.raw])
        return cal.interpolate(raw), raw

    def _range_to_raw(self, sensors: np.ndarray, range_m: np.ndarray) -> tuple[np.ndarray, ...]:
        """Like ``CalibrationTable.range_to_raw``: raw counts (NaN outside), status
        TOO_NEAR below the table, NO_ECHO above it or for no hit."""
        raw = np.full(len(sensors), np.nan)
        status = np.full(len(sensors), SensorStatus.NO_ECHO, dtype=np.uint8)
        for j, (k, r) in enumerate(zip(sensors, range_m, strict=True)):
            dist, counts = self._inverse[k]
            if r < dist[0]:
                status[j] = SensorStatus.TOO_NEAR
            elif r <= dist[-1]:
                raw[j], status[j] = np.interp(r, dist, counts), SensorStatus.OK
        return raw, status

    def measure(self, sensors: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """One SCAN's records in the current mode: values u16 (8,), status u8 (8,); the
        sensors not in ``sensors`` are NOT_SAMPLED. One normal draw per sampled sensor."""
        idx = np.asarray(sensors, dtype=np.intp)
        values = np.zeros(p.N_SENSORS, dtype=np.uint16)
        status = np.full(p.N_SENSORS, SensorStatus.NOT_SAMPLED, dtype=np.uint8)
        r = self.true_ranges(idx)
        z = self.rng.standard_normal(len(idx))
        hit = np.isfinite(r)
        noisy = np.full(len(idx), np.inf)
        sigma = self.range_sigma(r[hit]) if self.range_sigma is not None else 0.0
        noisy[hit] = r[hit] + z[hit] * sigma
        raw, st = self._range_to_raw(idx, noisy)
        ok = st == 0
        counts = np.clip(np.round(np.where(ok, raw, 0.0)), 0, 0xFFFF)
        if self.mode == Mode.CALIBRATED and ok.any():
            rng_m, _ = self.calibration.convert(idx[ok], counts[ok], self.conversion)
            counts[ok] = np.clip(np.round(rng_m * 1000.0), 0, 0xFFFF)
        values[idx] = counts.astype(np.uint16)
        status[idx] = st
        sampled = np.zeros(p.N_SENSORS, dtype=bool)
        sampled[idx] = True
        self.injector.stall(values, status, sampled)
        return values, status

    # -- protocol (no I/O) --------------------------------------------------------------------

    def scan_time_s(self, n_sensors: int = p.N_SENSORS) -> float:
        """Controller time to sample ``n_sensors`` through the multiplexer."""
        return n_sensors * self.sensor_time_s

    def exchange_time_s(self, command: CommandType = CommandType.SCAN_ALL) -> float:
        """Request wire time + device time + reply wire time of one command at ``baud``."""
        command = CommandType(command)
        return (
            p.frame_time_s(command, self.baud)
            + self.scan_time_s(_SAMPLED.get(command, 0))
            + p.frame_time_s(_REPLY_TYPE[command], self.baud)
        )

    @property
    def min_stream_period_ms(self) -> int:
        """The shortest SET_STREAM period kept: a scan of eight plus a SCAN frame's wire time."""
        return math.ceil(1000.0 * (self.scan_time_s() + p.scan_frame_time_s(self.baud)))

    @property
    def faults_injected(self) -> dict[str, int]:
        return dict(self.injector.counts)

    def handle(self, data: bytes) -> list[Reply]:
        """Feed the host's bytes; the replies to the commands they complete, in order."""
        with self._lock:
            dec = self._decoder
            replies = [self._answer(frame) for frame in dec.feed(data)]
            for command, seq in dec.bad_crc:
                self._begin(command)
                replies.append(self._nak(seq, NakError.BAD_CRC, command))
            dec.bad_crc.clear()
            return replies

    def respond(self, data: bytes) -> bytes:
        """In-process use: :meth:`handle` with faults applied, as the bytes on the wire
        (fault delays are counted but not waited for)."""
        with self._lock:
            out = b""
            for reply in self.handle(data):
                sent = self.injector.apply(reply.frame, reply.seq)
                self._account(sent.data, reply, sent.intact)
                out += sent.data
            return out

    def _now_s(self) -> float:
        return time.monotonic() - self._t0

    def _begin(self, command: int) -> float:
        """Controller clock (s) when a command's bytes are in, where its scan starts."""
        if self.line_timing == "wall":
            return self._now_s()
        self.emulated_time_s += p.frame_time_s(command, self.baud)
        return self.emulated_time_s

    def _finish(self, frame: bytes, seq: int, device_s: float) -> Reply:
        wire = len(frame) * 10 / self.baud
        self.last_reply_wire_s = wire
        if self.line_timing == "simulated":
            self.emulated_time_s += device_s + wire
        return Reply(frame, seq, device_s + wire)

    def _nak(self, seq: int, error: NakError, command: int) -> Reply:
        return self._finish(p.encode_nak(seq, error, command), seq, 0.0)

    def _scan(self, seq: int, sensors: Sequence[int], t_s: float, streamed: bool) -> Reply:
        values, status = self.measure(sensors)
        stamp = int(round(t_s * 1000.0)) & 0xFFFF
        frame = p.encode_scan(seq, values.tolist(), status.tolist(), self.mode, stamp, streamed)
        return self._finish(frame, seq, self.scan_time_s(len(sensors)))

    def _answer(self, frame: p.Frame) -> Reply:
        seq = frame.seq
        t = self._begin(frame.type)
        if frame.type not in p.COMMAND_TYPES:
            return self._nak(seq, NakError.UNKNOWN_COMMAND, frame.type)
        try:
            msg = p.parse_frame(frame)
        except p.ProtocolError:  # a command's payload has the right length: a bad value
            return self._nak(seq, NakError.BAD_ARGUMENT, frame.type)
        match msg:
            case p.ScanAll():
                return self._scan(seq, range(p.N_SENSORS), t, streamed=False)
            case p.ReadOne(sensor=k):
                return self._scan(seq, [k], t, streamed=False)
            case p.SetMode(mode=mode):
                self.mode = Mode(mode)
                return self._finish(p.encode_ack(seq, frame.type), seq, 0.0)
            case p.GetVersion():
                v = p.encode_version(seq, *FIRMWARE_VERSION, p.N_SENSORS, FIRMWARE_ID)
                return self._finish(v, seq, 0.0)
            case p.SetStream(period_ms=period):
                if 0 < period < self.min_stream_period_ms:
                    return self._nak(seq, NakError.BAD_ARGUMENT, frame.type)
                self.stream_period_ms, self._stream_seq = period, 0
                ack = self._finish(p.encode_ack(seq, frame.type), seq, 0.0)
                # the first streamed scan starts as the ACK has gone out
                wall = self.line_timing == "wall"
                self._next_stream_s = (
                    self._now_s() + ack.latency_s if wall else self.emulated_time_s
                )
                return ack
        raise AssertionError(f"unhandled command {msg!r}")  # pragma: no cover

    def stream_frame(self) -> Reply | None:
        """The next streamed SCAN (None when not streaming). The first starts when the ACK
        has gone out, each next one a period after the previous one (simulated timing: in
        emulated time, or at once if the emulated clock is already past that)."""
        with self._lock:
            if not self.stream_period_ms:
                return None
            period_s = self.stream_period_ms / 1000.0
            if self.line_timing == "simulated":
                t = max(self.emulated_time_s, self._next_stream_s)
                self.emulated_time_s = t
            else:
                t = self._now_s()
            self._next_stream_s = t + period_s
            seq, self._stream_seq = self._stream_seq, (self._stream_seq + 1) & 0xFF
            return self._scan(seq, range(p.N_SENSORS), t, streamed=True)

    # -- the pty transport --------------------------------------------------------------------

    def start(self) -> str:
        """Open a pty and serve it from a background thread; return the slave's path
        (``/dev/pts/N``). :attr:`link_path` is a symlink to it that survives a replug."""
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        if self.link_path is None:
            self._tmpdir = tempfile.mkdtemp(prefix="gridfuse-ir-")
            self.link_path = Path(self._tmpdir) / "ttyIR0"
        elif self.link_path.exists() and not self.link_path.is_symlink():
            raise FileExistsError(f"{self.link_path} exists and is not a symlink")
        self._wake_r, self._wake_w = os.pipe()
        self._plug()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="pentax-emulator", daemon=True)
        self._thread.start()
        return self.slave_path

    @property
    def slave_path(self) -> str:
        if self._pty is None:
            raise RuntimeError("emulator not plugged in")
        return self._pty.slave_path

    def stop(self) -> None:
        """Stop the thread, close the pty, remove the link (and its temporary directory)."""
        if self._thread is not None:
            self._stop.set()
            self._wake()
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            self._unplug_locked()
            for fd in (self._wake_r, self._wake_w):
                if fd >= 0:
                    os.close(fd)
            self._wake_r = self._wake_w = -1
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None
        if self.thread_error is not None:
            error, self.thread_error = self.thread_error, None
            raise RuntimeError("the emulator's thread failed") from error

    def __enter__(self) -> PentaxEmulator:
        self.start()
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def unplug(self) -> None:
        """Pull the cable: remove :attr:`link_path` and close the pty (the host's reads and
        writes fail with EIO, pyserial raises ``SerialException``; reopening the link fails
        with "no such file"); replies not yet sent are lost. The controller's state (mode,
        stream) survives, as with a cable."""
        with self._lock:
            self._unplug_locked()
            self.unplugs += 1
        self._wake()

    def replug(self) -> str:
        """Plug back in: a NEW pty (a new ``/dev/pts/N``) and :attr:`link_path` repointed to
        it atomically, so a host reconnecting to the link finds the device again."""
        with self._lock:
            if self._pty is None:
                self._plug()
            path = self.slave_path
        self._wake()
        return path

    def pump_stream(self) -> bool:
        """Simulated timing: send the next streamed SCAN now (False when not streaming)."""
        with self._lock:
            reply = self.stream_frame()
            if reply is not None:
                self._queue(reply, time.monotonic())
        self._wake()
        return reply is not None

    def _plug(self) -> None:
        self._pty = open_pty()
        self._gen += 1
        self._decoder = _CommandDecoder()  # a partial command died with the old line
        assert self.link_path is not None
        tmp = self.link_path.with_name(self.link_path.name + ".new")
        tmp.unlink(missing_ok=True)
        os.symlink(self._pty.slave_path, tmp)
        os.replace(tmp, self.link_path)

    def _unplug_locked(self) -> None:
        if self._pty is not None:
            # The link goes first, like a USB adapter's device node: a dangling link would
            # lead a reconnecting host to whatever pty gets the freed /dev/pts/N next.
            if self.link_path is not None and self.link_path.is_symlink():
                self.link_path.unlink()
            os.close(self._pty.master_fd)
            os.close(self._pty.slave_fd)
            self._pty = None
            self._gen += 1
        self._tx.clear()

    def _wake(self) -> None:
        if self._wake_w >= 0:
            try:
                os.write(self._wake_w, b"x")
            except OSError:  # the pipe is full: the thread is awake anyway
                pass

    def _serve(self) -> None:
        try:
            self._serve_loop()
        except BaseException as exc:  # surfaced by stop(); the host just sees silence
            self.thread_error = exc

    def _serve_loop(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                gen = self._gen
                fd = self._pty.master_fd if self._pty is not None else None
                timeout = self._idle_timeout(time.monotonic())
            rlist = [self._wake_r] + ([fd] if fd is not None else [])
            try:
                ready, _, _ = select.select(rlist, [], [], timeout)
            except (OSError, ValueError):  # the fd went away under us: see the gen check
                ready = []
            if self._wake_r in ready:
                os.read(self._wake_r, 4096)
            with self._lock:
                if gen != self._gen:
                    continue
                if fd is not None and fd in ready:
                    self._receive(fd)
                self._tick(time.monotonic())

    def _idle_timeout(self, now: float) -> float:
        due = [now + 0.1]
        if self._tx:
            due.append(self._tx[0][0])
        if self._replug_at is not None:
            due.append(self._replug_at)
        if self.stream_period_ms and self.line_timing == "wall":
            due.append(self._t0 + self._next_stream_s)
        return max(0.0, min(due) - now)

    def _receive(self, fd: int) -> None:
        try:
            data = os.read(fd, 4096)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EIO):
                raise
            return
        now = time.monotonic()
        for reply in self.handle(data):
            self._queue(reply, now)

    def _queue(self, reply: Reply, now: float) -> None:
        """Schedule a reply: FIFO (one line), wall timing adds the device time, a delay fault
        its ``delay_s``."""
        sent = self.injector.apply(reply.frame, reply.seq)
        wait = reply.latency_s if self.line_timing == "wall" else 0.0
        due = max(now, self._tx_free_s) + wait + sent.delay_s
        if self.line_timing == "simulated":
            self.emulated_time_s += sent.delay_s
        self._tx_free_s = due
        self._tx.append((due, sent.data, reply, sent.intact))

    def _tick(self, now: float) -> None:
        if self._replug_at is not None and now >= self._replug_at:
            self._replug_at = None
            self._plug()
        if self._pty is None:
            return
        if self.stream_period_ms and self.line_timing == "wall":
            if self._now_s() >= self._next_stream_s:
                reply = self.stream_frame()
                if reply is not None:
                    self._queue(reply, now)
        while self._tx and self._tx[0][0] <= now and self._pty is not None:
            if self.injector.disconnect_due(self.replies_sent):  # instead of the next reply
                self._unplug_locked()
                if self.injector.config.replug_after_s is not None:
                    self._replug_at = now + self.injector.config.replug_after_s
                return
            _, data, reply, intact = self._tx.popleft()
            # booked before the write: the host may decode the frame before write() returns
            self._account(data, reply, intact)
            try:
                n = os.write(self._pty.master_fd, data)
            except BlockingIOError:
                n = 0
            if n < len(data):  # the host's buffer is full: the rest is lost, like on a UART
                self.bytes_written -= len(data) - n
                self.tx_overrun_bytes += len(data) - n
                if intact:
                    self.intact_replies.pop()

    def _account(self, data: bytes, reply: Reply, intact: bool) -> None:
        self.replies_sent += 1
        self.bytes_written += len(data)
        if intact:
            self.intact_replies.append(SentReply(reply.seq, reply.frame))
