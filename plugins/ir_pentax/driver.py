"""The host's driver for the IR array's controller over RS-232 (thesis 3.4.3), on pyserial.

:class:`PentaxDriver` speaks the protocol of ``plugins/ir_pentax/README.md``: it numbers its
commands, waits for the reply with the same SEQ (frames with other SEQs are late replies to
requests it gave up on: counted as ``stale_replies`` and dropped), retries on timeout and on
NAK BAD_CRC / BUSY, and survives a vanished device: any ``SerialException`` / ``OSError``
closes the port and marks the driver :attr:`~PentaxDriver.stale`; later calls reopen the
same URL with bounded exponential backoff, and after a reopen the driver resynchronises
(fresh stream decoder, input flushed). It opens ``serial.serial_for_url(url)``, so a device
path, a symlink to one (the emulator's replug-proof link) or ``loop://`` all work.

Timeouts count from when the reply is due: a request's deadline is its wire time, the
controller's scan time (``sensor_time_s`` per sensor sampled, 8 x 25 ms for a SCAN_ALL by
default, like the emulator), the reply's wire time, plus ``timeout_s`` of slack. At 9600
baud a SCAN_ALL thus waits at most 7.3 + 200 + 35.4 + 100 ms. (A bare 100 ms would time out
every scan of a real controller, whose scan alone takes about 200 ms.)

No busy loops: every read blocks in pyserial's ``select`` with the time left as its timeout;
a clean exchange takes two reads (one byte, then what is waiting).
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import numpy as np
import serial  # type: ignore[import-untyped]

from plugins.ir_pentax import protocol as p
from plugins.ir_pentax.decoder import DISCARD_REASONS, REJECT_REASONS, FrameDecoder, SeqTracker
from plugins.ir_pentax.protocol import CommandType, Mode, NakError, ReplyType

COUNTERS = (
    "scans_ok",  # SCAN replies returned by scan() / read_one()
    "scans_failed",  # scan() / read_one() that returned None
    "timeouts",  # attempts whose reply did not come in time
    "retries",  # attempts after the first
    "naks",  # NAK replies
    "reconnects",  # successful reopens after a loss
    "reconnect_failures",  # failed opens
    "serial_errors",  # SerialException / OSError on an open port
    "seq_gaps",  # accepted replies (or streamed frames) whose SEQ jumped
    "stale_replies",  # frames that answered nothing awaited (late replies)
    "malformed_replies",  # CRC-valid frames the codec refused (reserved bits)
    "stream_frames",  # streamed SCANs received
    "stream_lost",  # streamed SCANs missing by their SEQ
    "stream_overflow",  # streamed SCANs dropped because nobody read them
    "reads",  # serial read calls
)
_REPLY = {
    CommandType.SCAN_ALL: ReplyType.SCAN,
    CommandType.READ_ONE: ReplyType.SCAN,
    CommandType.SET_MODE: ReplyType.ACK,
    CommandType.GET_VERSION: ReplyType.VERSION,
    CommandType.SET_STREAM: ReplyType.ACK,
}
_SAMPLED = {CommandType.SCAN_ALL: p.N_SENSORS, CommandType.READ_ONE: 1}
_RETRY_NAKS = (NakError.BAD_CRC, NakError.BUSY)
_LINK_ERRORS = (serial.SerialException, OSError)


@dataclass(frozen=True, eq=False)
class ScanResult:
    """One SCAN reply: ``values`` u16 (8,) are pulse widths in 500 ns counts (RAW) or
    millimetres (CALIBRATED), a reading only where ``status`` (u8 flags) is 0; ``stamp_ms``
    is the controller clock at the scan (wraps at 65536); ``host_time_s`` the driver's
    clock when the frame was decoded."""

    seq: int
    stamp_ms: int
    values: np.ndarray
    status: np.ndarray
    mode: Mode
    streamed: bool = False
    host_time_s: float = 0.0

    @property
    def valid(self) -> np.ndarray:
        """Per sensor: True where the record is a reading (status OK)."""
        return self.status == 0


def _result(frame: p.Frame, msg: p.ScanReply, host_time_s: float) -> ScanResult:
    values = np.array(msg.values, dtype=np.uint16)
    status = np.array([int(s) for s in msg.status], dtype=np.uint8)
    return ScanResult(frame.seq, msg.stamp_ms, values, status, msg.mode, msg.streamed, host_time_s)


class PentaxDriver:
    """The controller at ``url``: ``scan()``, ``read_one(i)``, ``set_mode``, ``version``,
    ``set_stream`` + ``read_streamed``; ``counters()`` for diagnostics.

    ``retries`` extra attempts per command; reconnects wait ``backoff_initial_s``, doubling
    per failure up to ``backoff_max_s`` (reset by a valid reply); a call never sleeps
    longer than ``timeout_s`` for it (a later attempt makes the call return None at once).
    :attr:`stale` is True after a link error until a valid reply, or when no valid reply came
    for ``stale_after_s`` (default 3 x the SCAN_ALL attempt budget x attempts).
    ``history`` keeps that many last decoded frames (diagnostics and tests).
    """

    def __init__(
        self,
        url: str,
        *,
        baud: int = 9600,
        timeout_s: float = 0.1,
        retries: int = 2,
        backoff_initial_s: float = 0.05,
        backoff_max_s: float = 1.0,
        stale_after_s: float | None = None,
        sensor_time_s: float = 0.025,
        history: int = 0,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        connect: bool = True,
    ) -> None:
        if timeout_s <= 0 or retries < 0 or backoff_initial_s <= 0:
            raise ValueError("timeout_s and backoff_initial_s must be > 0, retries >= 0")
        self.url, self.baud, self.timeout_s, self.retries = url, baud, timeout_s, retries
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = max(backoff_max_s, backoff_initial_s)
        self.sensor_time_s = sensor_time_s
        self.stale_after_s = (
            3.0 * self.attempt_s(CommandType.SCAN_ALL) * (retries + 1)
            if stale_after_s is None
            else stale_after_s
        )
        self._clock, self._sleep = clock, sleep
        self._n: Counter[str] = Counter(dict.fromkeys(COUNTERS, 0))
        self._decoder_totals: Counter[str] = Counter()
        self._decoder = FrameDecoder(p.REPLY_TYPES)
        self._port: serial.SerialBase | None = None
        self._seq = 0
        self._reply_seqs, self._stream_seqs = SeqTracker(), SeqTracker()
        self._replies: deque[tuple[p.Frame, p.Message]] = deque(maxlen=256)
        self._stream: deque[ScanResult] = deque(maxlen=64)
        self.history: deque[p.Frame] = deque(maxlen=history)
        self.mode: Mode | None = None  # last acknowledged SET_MODE
        self.stream_period_ms = 0
        self.last_error: BaseException | None = None
        self.last_nak: p.Nak | None = None
        self._backoff = backoff_initial_s
        self._next_attempt = float("-inf")
        self._opened_once = False
        self._stale = False
        self._last_valid = clock()
        if connect:
            self._ensure_port()

    # -- public API ---------------------------------------------------------------------------

    def attempt_s(self, command: CommandType) -> float:
        """How long one attempt of ``command`` waits for its reply (see the module doc)."""
        return (
            p.frame_time_s(command, self.baud)
            + self.sensor_time_s * _SAMPLED.get(command, 0)
            + p.frame_time_s(_REPLY[command], self.baud)
            + self.timeout_s
        )

    @property
    def stale(self) -> bool:
        """No trustworthy link: a link error not yet followed by a valid reply, no port, or
        no valid reply for ``stale_after_s``."""
        if self._stale or self._port is None:
            return True
        return self._clock() - self._last_valid > self.stale_after_s

    def scan(self) -> ScanResult | None:
        """SCAN_ALL; the reply, or None after ``retries`` timeouts or while disconnected."""
        return self._scan_reply(self._transact(CommandType.SCAN_ALL))

    def read_one(self, sensor: int) -> ScanResult | None:
        """READ_ONE of ``sensor`` (0..7); the other records are NOT_SAMPLED."""
        return self._scan_reply(self._transact(CommandType.READ_ONE, sensor))

    def set_mode(self, mode: Mode) -> bool:
        """SET_MODE; True when acknowledged (later scans carry raw counts or mm)."""
        ok = isinstance(self._message(CommandType.SET_MODE, int(Mode(mode))), p.Ack)
        if ok:
            self.mode = Mode(mode)
        return ok

    def version(self) -> p.VersionReply | None:
        """GET_VERSION; the controller's firmware version and id, or None."""
        msg = self._message(CommandType.GET_VERSION)
        return msg if isinstance(msg, p.VersionReply) else None

    def set_stream(self, period_ms: int) -> bool:
        """SET_STREAM (0 stops); True when acknowledged. A period the controller cannot keep
        is refused (False, :attr:`last_nak` BAD_ARGUMENT)."""
        ok = isinstance(self._message(CommandType.SET_STREAM, period_ms), p.Ack)
        if ok:
            self.stream_period_ms = period_ms
            self._stream.clear()
            self._stream_seqs.reset()  # the stream counter restarts at 0 after the ACK
        return ok

    def read_streamed(self, timeout_s: float | None = None) -> ScanResult | None:
        """The next streamed SCAN, waiting at most ``timeout_s`` (default one period plus
        ``timeout_s``); None on timeout or while disconnected."""
        if self._stream:
            return self._stream.popleft()
        if not self._ensure_port():
            return None
        if timeout_s is None:
            timeout_s = self.stream_period_ms / 1000.0 + self.timeout_s
        deadline = self._clock() + timeout_s
        try:
            while not self._stream:
                remaining = deadline - self._clock()
                if remaining <= 0:
                    return None
                self._read(remaining)
        except _LINK_ERRORS as exc:
            self._fail(exc)
            return None
        return self._stream.popleft()

    def counters(self) -> dict[str, int]:
        """Driver counters plus the stream decoder's (``decoder.*``), over all reconnects."""
        out = dict(self._n)
        totals = self._decoder_totals + self._decoder_counts(self._decoder)
        out.update({f"decoder.{k}": totals[k] for k in self._decoder_keys()})
        out["decoder.buffered"] = self._decoder.buffered
        return out

    def close(self) -> None:
        self._close_port()

    def __enter__(self) -> PentaxDriver:
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- exchanges ----------------------------------------------------------------------------

    def _scan_reply(self, got: tuple[p.Frame, p.Message] | None) -> ScanResult | None:
        if got is None or not isinstance(got[1], p.ScanReply):
            self._n["scans_failed"] += 1
            return None
        self._n["scans_ok"] += 1
        return _result(got[0], got[1], self._clock())

    def _message(self, command: CommandType, arg: int | None = None) -> p.Message | None:
        got = self._transact(command, arg)
        return None if got is None else got[1]

    def _transact(
        self, command: CommandType, arg: int | None = None
    ) -> tuple[p.Frame, p.Message] | None:
        """Send ``command`` until its reply (or a NAK not worth retrying) comes back."""
        p.encode_command(command, 0, arg)  # a bad argument raises before anything is sent
        if not self._ensure_port():
            return None
        want = _REPLY[command]
        for attempt in range(self.retries + 1):
            if attempt:
                self._n["retries"] += 1
            seq, self._seq = self._seq, (self._seq + 1) & 0xFF
            try:
                assert self._port is not None
                self._port.write(p.encode_command(command, seq, arg))
                got = self._await(seq, want, self._clock() + self.attempt_s(command))
            except _LINK_ERRORS as exc:
                self._fail(exc)
                return None
            if got is None:
                self._n["timeouts"] += 1
                continue
            frame, msg = got
            self._accept(frame, self._reply_seqs)
            if isinstance(msg, p.Nak):
                self._n["naks"] += 1
                self.last_nak = msg
                if msg.error in _RETRY_NAKS:
                    continue
            return frame, msg
        return None

    def _await(self, seq: int, want: int, deadline: float) -> tuple[p.Frame, p.Message] | None:
        while True:
            while self._replies:
                frame, msg = self._replies.popleft()
                if frame.seq == seq and frame.type in (want, ReplyType.NAK):
                    return frame, msg
                self._n["stale_replies"] += 1
            remaining = deadline - self._clock()
            if remaining <= 0:
                return None
            self._read(remaining)

    def _read(self, wait_s: float) -> None:
        """One read: block up to ``wait_s`` for a byte, or take all that is waiting."""
        port = self._port
        assert port is not None
        if port.timeout is None or abs(port.timeout - wait_s) > 1e-3:
            port.timeout = wait_s
        waiting = port.in_waiting  # a vanished device raises OSError (EIO) here
        data = port.read(waiting or 1)
        self._n["reads"] += 1
        if data:
            self._feed(data)

    def _feed(self, data: bytes) -> None:
        for frame in self._decoder.feed(data):
            self.history.append(frame)
            try:
                msg = p.parse_frame(frame)
            except p.ProtocolError:
                self._n["malformed_replies"] += 1
                continue
            if isinstance(msg, p.ScanReply) and msg.streamed:
                self._n["stream_frames"] += 1
                self._accept(frame, self._stream_seqs)
                if len(self._stream) == self._stream.maxlen:
                    self._n["stream_overflow"] += 1
                self._stream.append(_result(frame, msg, self._clock()))
            else:
                self._replies.append((frame, msg))

    def _accept(self, frame: p.Frame, tracker: SeqTracker) -> None:
        """A valid reply: the link is good (not stale, backoff reset); track its SEQ."""
        self._stale = False
        self._last_valid = self._clock()
        self._backoff = self.backoff_initial_s
        missing = tracker.update(frame.seq)
        if missing:
            self._n["seq_gaps"] += 1
            if tracker is self._stream_seqs:
                self._n["stream_lost"] += missing

    # -- the link -----------------------------------------------------------------------------

    def _ensure_port(self) -> bool:
        """An open port, reopening when the backoff allows (sleeping at most ``timeout_s``
        for it); False when there is none yet."""
        if self._port is not None:
            return True
        wait = self._next_attempt - self._clock()
        if wait > self.timeout_s:
            return False
        if wait > 0:
            self._sleep(wait)
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baud, timeout=self.timeout_s)
        except _LINK_ERRORS as exc:
            self._n["reconnect_failures"] += 1
            self.last_error = exc
            self._stale = True
            self._back_off()
            return False
        self._port = port
        self._resync()
        if self._port is None:  # it failed while flushing
            return False
        if self._opened_once:
            self._n["reconnects"] += 1
        self._opened_once = True
        return True

    def _resync(self) -> None:
        """A fresh start on a (re)opened line: new decoder, empty queues, input flushed."""
        self._decoder_totals += self._decoder_counts(self._decoder)
        self._decoder = FrameDecoder(p.REPLY_TYPES)
        self._replies.clear()
        self._stream.clear()
        self._reply_seqs.reset()
        self._stream_seqs.reset()
        assert self._port is not None
        try:
            self._port.reset_input_buffer()
        except _LINK_ERRORS as exc:
            self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        self._n["serial_errors"] += 1
        self.last_error = exc
        self._stale = True
        self._close_port()
        self._back_off()

    def _back_off(self) -> None:
        self._next_attempt = self._clock() + self._backoff
        self._backoff = min(2.0 * self._backoff, self.backoff_max_s)

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except _LINK_ERRORS:
                pass

    @staticmethod
    def _decoder_keys() -> list[str]:
        return (
            ["bytes_fed", "frames", "frame_bytes"]
            + [f"discarded_bytes.{r}" for r in DISCARD_REASONS]
            + [f"rejected_frames.{r}" for r in REJECT_REASONS]
        )

    @staticmethod
    def _decoder_counts(dec: FrameDecoder) -> Counter[str]:
        c: Counter[str] = Counter(
            bytes_fed=dec.bytes_fed, frames=dec.frames, frame_bytes=dec.frame_bytes
        )
        c.update({f"discarded_bytes.{r}": n for r, n in dec.discarded_bytes.items()})
        c.update({f"rejected_frames.{r}": n for r, n in dec.rejected_frames.items()})
        return c
