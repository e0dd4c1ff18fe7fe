"""Byte-level protocol of the IR array's controller (thesis 3.4.3): a pure codec.

The thesis says only that a single-chip controller takes commands over RS-232, multiplexes
the eight Pentax sensors and sends 16-bit pulse widths back; gridfuse defines the frames
(spec and worked examples: ``plugins/ir_pentax/README.md``, "Controller protocol").

Every frame, in both directions::

    A5 5A | LEN | TYPE | SEQ | PAYLOAD (LEN bytes) | CRC_HI CRC_LO

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xorout) over LEN..payload,
big-endian like every multi-byte field. Each TYPE has exactly one payload length
(:data:`PAYLOAD_LENGTH`, the single table the stream decoder checks against).

Nothing here does I/O: encoders return ``bytes``, parsers take ``bytes`` and return frozen
dataclasses, and a malformed input raises :class:`ProtocolError`.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import NamedTuple, TypeVar

SYNC = b"\xa5\x5a"
SYNC1, SYNC2 = SYNC
HEADER_BYTES = 5  # SYNC1 SYNC2 LEN TYPE SEQ
CRC_BYTES = 2
FRAME_OVERHEAD_BYTES = HEADER_BYTES + CRC_BYTES  # 7
N_SENSORS = 8
SCAN_RECORD_BYTES = 3  # value u16, status u8
SCAN_PAYLOAD_BYTES = 1 + N_SENSORS * SCAN_RECORD_BYTES + 2  # mode, 8 records, stamp: 27
SCAN_FRAME_BYTES = SCAN_PAYLOAD_BYTES + FRAME_OVERHEAD_BYTES  # 34
VERSION_ID_BYTES = 16  # ASCII, NUL-padded on the right
VERSION_PAYLOAD_BYTES = 4 + VERSION_ID_BYTES  # 20
RAW_TICK_S = 500e-9  # one count of a raw pulse width (fig. 3.21)


class ProtocolError(ValueError):
    """A frame or payload that does not follow the protocol (or a value it cannot carry)."""


class CommandType(IntEnum):
    """Host -> controller frame types (0x01..0x0F)."""

    SCAN_ALL = 0x01  # reply SCAN, all eight sensors
    READ_ONE = 0x02  # arg: sensor index 0..7; reply SCAN, the others NOT_SAMPLED
    SET_MODE = 0x03  # arg: Mode; reply ACK
    GET_VERSION = 0x04  # reply VERSION
    SET_STREAM = 0x05  # arg: period ms (u16), 0 = stop; reply ACK, then unsolicited SCANs


class ReplyType(IntEnum):
    """Controller -> host frame types (0x81..0x8F)."""

    SCAN = 0x81
    VERSION = 0x82
    ACK = 0x83
    NAK = 0x84


class Mode(IntEnum):
    """What a SCAN record's value means: RAW, counts of 500 ns; CALIBRATED, millimetres."""

    RAW = 0
    CALIBRATED = 1


class SensorStatus(IntFlag):
    """Status flags of one SCAN record; the value is a range reading only when OK (0)."""

    OK = 0
    NO_ECHO = 0x01  # nothing within range
    TOO_NEAR = 0x02  # closer than the shortest calibrated range
    SATURATED = 0x04  # receiver saturated
    NOT_SAMPLED = 0x08  # not asked this scan (READ_ONE of another sensor); value 0
    STALLED = 0x10  # the sensor did not answer the multiplexer; value 0


class NakError(IntEnum):
    """Error code of a NAK reply."""

    BAD_CRC = 1  # a command TYPE with its LEN failed the CRC; SEQ/command as received
    UNKNOWN_COMMAND = 2  # a well-formed frame that is not a command this firmware serves
    BAD_ARGUMENT = 3  # sensor index > 7, mode > 1, stream period the controller cannot keep
    BUSY = 4  # controller cannot serve the command now (mid-scan); retry


STATUS_MASK = 0x1F  # bits 5..7 reserved, always 0
SCAN_FLAG_STREAMED = 0x80  # bit 7 of a SCAN's mode byte: unsolicited, from SET_STREAM
MODE_MASK = 0x01  # bit 0 of a SCAN's mode byte: Mode; bits 1..6 reserved, always 0

#: The single table of valid frame types and their (fixed) payload lengths in bytes.
PAYLOAD_LENGTH: dict[int, int] = {
    CommandType.SCAN_ALL: 0,
    CommandType.READ_ONE: 1,
    CommandType.SET_MODE: 1,
    CommandType.GET_VERSION: 0,
    CommandType.SET_STREAM: 2,
    ReplyType.SCAN: SCAN_PAYLOAD_BYTES,
    ReplyType.VERSION: VERSION_PAYLOAD_BYTES,
    ReplyType.ACK: 1,
    ReplyType.NAK: 2,
}
VALID_LENGTHS: frozenset[int] = frozenset(PAYLOAD_LENGTH.values())
MIN_FRAME_BYTES = FRAME_OVERHEAD_BYTES + min(VALID_LENGTHS)
MAX_FRAME_BYTES = FRAME_OVERHEAD_BYTES + max(VALID_LENGTHS)
COMMAND_TYPES: frozenset[int] = frozenset(CommandType)
REPLY_TYPES: frozenset[int] = frozenset(ReplyType)

_STATUS = tuple(SensorStatus(s) for s in range(STATUS_MASK + 1))  # parse without enum calls
_SCAN = struct.Struct(">B" + "HB" * N_SENSORS + "H")
_VERSION = struct.Struct(f">BBBB{VERSION_ID_BYTES}s")


class Frame(NamedTuple):
    """One CRC-checked frame: type code, sequence number, payload and the raw frame bytes."""

    type: int
    seq: int
    payload: bytes
    raw: bytes


# --- framing -------------------------------------------------------------------------------


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``: poly 0x1021, init 0xFFFF, no reflection, no xorout."""
    return binascii.crc_hqx(data, 0xFFFF)


def frame_bytes(frame_type: int) -> int:
    """Length on the wire, in bytes, of a frame of ``frame_type`` (header, payload, CRC)."""
    try:
        return PAYLOAD_LENGTH[frame_type] + FRAME_OVERHEAD_BYTES
    except KeyError:
        raise ProtocolError(f"unknown frame type 0x{frame_type:02X}") from None


def frame_time_s(frame_type: int, baud: int, bits_per_byte: int = 10) -> float:
    """Seconds a frame of ``frame_type`` takes on the wire (8N1: 10 bits per byte)."""
    if baud <= 0 or bits_per_byte <= 0:
        raise ValueError("baud and bits_per_byte must be positive")
    return frame_bytes(frame_type) * bits_per_byte / baud


def scan_frame_time_s(baud: int, bits_per_byte: int = 10) -> float:
    """Seconds a SCAN reply (34 bytes) takes on the wire; 35.4 ms at 9600 baud 8N1."""
    return frame_time_s(ReplyType.SCAN, baud, bits_per_byte)


def _check_u8(name: str, value: int) -> int:
    if not 0 <= value <= 0xFF:
        raise ProtocolError(f"{name} {value} outside 0..255")
    return int(value)


def encode_frame(frame_type: int, seq: int, payload: bytes) -> bytes:
    """One frame: sync, LEN, TYPE, SEQ, payload, CRC; the payload length must be the type's."""
    expected = PAYLOAD_LENGTH.get(frame_type)
    if expected is None:
        raise ProtocolError(f"unknown frame type 0x{frame_type:02X}")
    if len(payload) != expected:
        raise ProtocolError(
            f"type 0x{frame_type:02X} carries {expected} payload bytes, got {len(payload)}"
        )
    body = bytes((expected, frame_type, _check_u8("seq", seq))) + bytes(payload)
    return SYNC + body + crc16_ccitt(body).to_bytes(2, "big")


def decode_frame(raw: bytes) -> Frame:
    """Check one complete frame (sync, type, length, CRC) and return it as a :class:`Frame`."""
    raw = bytes(raw)
    if len(raw) < MIN_FRAME_BYTES or raw[:2] != SYNC:
        raise ProtocolError("not a frame: too short or no sync")
    length, frame_type, seq = raw[2], raw[3], raw[4]
    if frame_type not in PAYLOAD_LENGTH:
        raise ProtocolError(f"unknown frame type 0x{frame_type:02X}")
    if length != PAYLOAD_LENGTH[frame_type] or len(raw) != length + FRAME_OVERHEAD_BYTES:
        raise ProtocolError(f"bad length {length} for type 0x{frame_type:02X}")
    if crc16_ccitt(raw[2:-2]) != int.from_bytes(raw[-2:], "big"):
        raise ProtocolError("bad CRC")
    return Frame(frame_type, seq, raw[5:-2], raw)


# --- messages --------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ScanAll:
    """Command: scan all eight sensors once."""


@dataclass(frozen=True, slots=True)
class ReadOne:
    """Command: sample one sensor (index 0..7)."""

    sensor: int


@dataclass(frozen=True, slots=True)
class SetMode:
    """Command: raw pulse widths or calibrated millimetres in later SCAN replies."""

    mode: Mode


@dataclass(frozen=True, slots=True)
class GetVersion:
    """Command: ask for the controller's VERSION."""


@dataclass(frozen=True, slots=True)
class SetStream:
    """Command: send a SCAN every ``period_ms`` milliseconds unsolicited; 0 stops."""

    period_ms: int


@dataclass(frozen=True, slots=True)
class ScanReply:
    """SCAN reply: one record per sensor. ``values`` are counts of 500 ns (RAW) or mm
    (CALIBRATED), meaningful where ``status`` is OK; ``stamp_ms`` is the controller clock at
    the scan (wraps at 65536 ms); ``streamed`` marks an unsolicited SET_STREAM frame."""

    mode: Mode
    values: tuple[int, ...]
    status: tuple[SensorStatus, ...]
    stamp_ms: int
    streamed: bool = False

    @property
    def valid(self) -> tuple[bool, ...]:
        """Per sensor: True where the record is a reading (status OK)."""
        return tuple(s == SensorStatus.OK for s in self.status)


@dataclass(frozen=True, slots=True)
class VersionReply:
    """VERSION reply: firmware version, number of sensors, ASCII id (<= 16 characters)."""

    major: int
    minor: int
    patch: int
    n_sensors: int
    ident: str


@dataclass(frozen=True, slots=True)
class Ack:
    """ACK reply to SET_MODE / SET_STREAM: the command type acknowledged."""

    command: CommandType


@dataclass(frozen=True, slots=True)
class Nak:
    """NAK reply: why, and the TYPE byte of the refused command as received (any u8)."""

    error: NakError
    command: int


Command = ScanAll | ReadOne | SetMode | GetVersion | SetStream
Reply = ScanReply | VersionReply | Ack | Nak
Message = Command | Reply


# --- payload encoders ------------------------------------------------------------------------


def encode_scan_payload(
    values: Sequence[int],
    status: Sequence[int],
    mode: int = Mode.RAW,
    stamp_ms: int = 0,
    streamed: bool = False,
) -> bytes:
    """The 27-byte SCAN payload: mode byte, eight (value u16, status u8), stamp u16."""
    if len(values) != N_SENSORS or len(status) != N_SENSORS:
        raise ProtocolError(f"a scan has {N_SENSORS} values and {N_SENSORS} statuses")
    for v in values:
        if not 0 <= v <= 0xFFFF:
            raise ProtocolError(f"scan value {v} outside 0..65535")
    for s in status:
        if not 0 <= s <= STATUS_MASK:
            raise ProtocolError(f"status 0x{int(s):02X} has reserved bits")
    if not 0 <= stamp_ms <= 0xFFFF:
        raise ProtocolError(f"stamp_ms {stamp_ms} outside 0..65535 (wrap it)")
    flags = int(Mode(mode)) | (SCAN_FLAG_STREAMED if streamed else 0)
    fields = [int(x) for pair in zip(values, status, strict=True) for x in pair]
    return _SCAN.pack(flags, *fields, stamp_ms)


def encode_scan(
    seq: int,
    values: Sequence[int],
    status: Sequence[int],
    mode: int = Mode.RAW,
    stamp_ms: int = 0,
    streamed: bool = False,
) -> bytes:
    """A complete SCAN frame (34 bytes); see :func:`encode_scan_payload`."""
    payload = encode_scan_payload(values, status, mode, stamp_ms, streamed)
    return encode_frame(ReplyType.SCAN, seq, payload)


def encode_version(
    seq: int, major: int, minor: int, patch: int, n_sensors: int, ident: str
) -> bytes:
    """A complete VERSION frame; ``ident`` is printable ASCII, at most 16 characters."""
    return encode_message(VersionReply(major, minor, patch, n_sensors, ident), seq)


def encode_ack(seq: int, command: int) -> bytes:
    """A complete ACK frame for ``command`` (SET_MODE or SET_STREAM)."""
    return encode_message(Ack(CommandType(command)), seq)


def encode_nak(seq: int, error: int, command: int) -> bytes:
    """A complete NAK frame: ``error`` (:class:`NakError`) for the command TYPE byte seen."""
    return encode_message(Nak(NakError(error), command), seq)


def _version_payload(m: VersionReply) -> bytes:
    if len(m.ident) > VERSION_ID_BYTES or not all(" " <= c <= "~" for c in m.ident):
        raise ProtocolError(f"version id must be <= {VERSION_ID_BYTES} printable ASCII")
    nums = [_check_u8(n, getattr(m, n)) for n in ("major", "minor", "patch", "n_sensors")]
    return _VERSION.pack(*nums, m.ident.encode("ascii"))  # "16s" pads with NULs


def encode_payload(message: Message) -> bytes:
    """The payload bytes of ``message`` (the frame type is :func:`message_type`)."""
    match message:
        case ScanAll() | GetVersion():
            return b""
        case ReadOne(sensor=sensor):
            if not 0 <= sensor < N_SENSORS:
                raise ProtocolError(f"sensor index {sensor} outside 0..{N_SENSORS - 1}")
            return bytes((sensor,))
        case SetMode(mode=mode):
            return bytes((Mode(mode),))
        case SetStream(period_ms=period):
            if not 0 <= period <= 0xFFFF:
                raise ProtocolError(f"stream period {period} ms outside 0..65535")
            return period.to_bytes(2, "big")
        case ScanReply():
            m = message
            return encode_scan_payload(m.values, m.status, m.mode, m.stamp_ms, m.streamed)
        case VersionReply():
            return _version_payload(message)
        case Ack(command=command):
            return bytes((CommandType(command),))
        case Nak(error=error, command=command):
            return bytes((NakError(error), _check_u8("command", command)))
    raise TypeError(f"not a protocol message: {message!r}")


_TYPE_OF: dict[type, int] = {
    ScanAll: CommandType.SCAN_ALL,
    ReadOne: CommandType.READ_ONE,
    SetMode: CommandType.SET_MODE,
    GetVersion: CommandType.GET_VERSION,
    SetStream: CommandType.SET_STREAM,
    ScanReply: ReplyType.SCAN,
    VersionReply: ReplyType.VERSION,
    Ack: ReplyType.ACK,
    Nak: ReplyType.NAK,
}


def message_type(message: Message) -> int:
    """The frame TYPE code that carries ``message``."""
    try:
        return _TYPE_OF[type(message)]
    except KeyError:
        raise TypeError(f"not a protocol message: {message!r}") from None


def encode_message(message: Message, seq: int) -> bytes:
    """A complete frame carrying ``message`` with sequence number ``seq`` (0..255)."""
    return encode_frame(message_type(message), seq, encode_payload(message))


def encode_command(command: CommandType, seq: int, arg: int | None = None) -> bytes:
    """A complete command frame. ``arg``: READ_ONE sensor index, SET_MODE mode, SET_STREAM
    period in ms; none for SCAN_ALL and GET_VERSION."""
    command = CommandType(command)
    if (PAYLOAD_LENGTH[command] > 0) != (arg is not None):
        need = "needs an argument" if arg is None else "takes no argument"
        raise ProtocolError(f"{command.name} {need}")
    message: Command
    if arg is None:
        message = ScanAll() if command is CommandType.SCAN_ALL else GetVersion()
    elif command is CommandType.READ_ONE:
        message = ReadOne(int(arg))
    elif command is CommandType.SET_MODE:
        message = SetMode(_enum(Mode, int(arg), "mode"))
    else:
        message = SetStream(int(arg))
    return encode_message(message, seq)


# --- payload parsers -------------------------------------------------------------------------


def parse_scan(payload: bytes) -> ScanReply:
    """Parse a SCAN payload (27 bytes); reserved bits set are a :class:`ProtocolError`."""
    if len(payload) != SCAN_PAYLOAD_BYTES:
        raise ProtocolError(f"SCAN payload is {SCAN_PAYLOAD_BYTES} bytes, got {len(payload)}")
    fields = _SCAN.unpack(payload)
    flags = fields[0]
    if flags & ~(MODE_MASK | SCAN_FLAG_STREAMED):
        raise ProtocolError(f"SCAN mode byte 0x{flags:02X} has reserved bits")
    try:
        status = tuple([_STATUS[s] for s in fields[2:-1:2]])
    except IndexError:
        raise ProtocolError("SCAN status with reserved bits") from None
    return ScanReply(
        mode=Mode.CALIBRATED if flags & MODE_MASK else Mode.RAW,
        values=fields[1:-1:2],
        status=status,
        stamp_ms=fields[-1],
        streamed=bool(flags & SCAN_FLAG_STREAMED),
    )


def _parse_version(payload: bytes) -> VersionReply:
    major, minor, patch, n_sensors, ident = _VERSION.unpack(payload)
    text = ident.rstrip(b"\x00")
    if b"\x00" in text or not all(0x20 <= c <= 0x7E for c in text):
        raise ProtocolError("version id is not NUL-padded printable ASCII")
    return VersionReply(major, minor, patch, n_sensors, text.decode("ascii"))


_E = TypeVar("_E", bound=IntEnum)


def _enum(kind: type[_E], value: int, what: str) -> _E:
    try:
        return kind(value)
    except ValueError:
        raise ProtocolError(f"{what} {value} not defined") from None


def parse_payload(frame_type: int, payload: bytes) -> Message:
    """The message carried by a payload of ``frame_type``; its length must be the type's."""
    expected = PAYLOAD_LENGTH.get(frame_type)
    if expected is None:
        raise ProtocolError(f"unknown frame type 0x{frame_type:02X}")
    if len(payload) != expected:
        raise ProtocolError(f"bad length {len(payload)} for type 0x{frame_type:02X}")
    match frame_type:
        case CommandType.SCAN_ALL:
            return ScanAll()
        case CommandType.GET_VERSION:
            return GetVersion()
        case CommandType.READ_ONE:
            if payload[0] >= N_SENSORS:
                raise ProtocolError(f"sensor index {payload[0]} outside 0..{N_SENSORS - 1}")
            return ReadOne(payload[0])
        case CommandType.SET_MODE:
            return SetMode(_enum(Mode, payload[0], "mode"))
        case CommandType.SET_STREAM:
            return SetStream(int.from_bytes(payload, "big"))
        case ReplyType.SCAN:
            return parse_scan(payload)
        case ReplyType.VERSION:
            return _parse_version(payload)
        case ReplyType.ACK:
            return Ack(_enum(CommandType, payload[0], "acked command"))
        case _:  # ReplyType.NAK
            return Nak(_enum(NakError, payload[0], "NAK error"), payload[1])


def parse_frame(frame: Frame | bytes) -> Message:
    """The message of a :class:`Frame` (from the decoder) or of raw frame bytes (checked
    in full by :func:`decode_frame` first). The frame's SEQ is ``frame.seq``."""
    if not isinstance(frame, Frame):
        frame = decode_frame(frame)
    return parse_payload(frame.type, frame.payload)
