"""The ir_pentax controller codec: CRC, every frame type's round trip, sizes, golden bytes."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plugins.ir_pentax import protocol as p
from plugins.ir_pentax.protocol import (
    Ack,
    CommandType,
    GetVersion,
    Mode,
    Nak,
    NakError,
    ProtocolError,
    ReadOne,
    ReplyType,
    ScanAll,
    ScanReply,
    SensorStatus,
    SetMode,
    SetStream,
    VersionReply,
)

FUZZ = settings(derandomize=True, max_examples=150, deadline=None, database=None)
README = Path(p.__file__).with_name("README.md")

# The worked examples of README.md "Controller protocol" (golden bytes: a change here is a
# protocol change, so bump the firmware version and the README together).
GOLDEN_SCAN_ALL = "a5 5a 00 01 07 8f 4a"
GOLDEN_SCAN = (
    "a5 5a 1b 81 07 00 00 9e 00 02 c8 00 02 9c 00 ff ff 01 02 61 00 "
    "03 b4 00 00 00 10 03 6e 00 04 d2 dd 83"
)
GOLDEN_SCAN_VALUES = (158, 712, 668, 0xFFFF, 609, 948, 0, 878)  # fig. 3.21, 1.5 ft row
GOLDEN_SCAN_STATUS = (0, 0, 0, SensorStatus.NO_ECHO, 0, 0, SensorStatus.STALLED, 0)
GOLDEN_OTHERS: dict[str, tuple[p.Message, int]] = {
    "a5 5a 01 02 08 03 25 de": (ReadOne(3), 8),
    "a5 5a 01 03 09 01 01 9d": (SetMode(Mode.CALIBRATED), 9),
    "a5 5a 00 04 0a a1 12": (GetVersion(), 10),
    "a5 5a 02 05 0b 00 64 35 19": (SetStream(100), 11),
    "a5 5a 14 82 0a 01 00 00 08 50 45 4e 54 41 58 2d 49 52 38 00 00 00 00 00 00 28 8d": (
        VersionReply(1, 0, 0, 8, "PENTAX-IR8"),
        10,
    ),
    "a5 5a 01 83 0b 05 1c 21": (Ack(CommandType.SET_STREAM), 11),
    "a5 5a 02 84 08 03 02 9e f6": (Nak(NakError.BAD_ARGUMENT, CommandType.READ_ONE), 8),
}


def crc16_bitwise(data: bytes) -> int:
    """The obvious bit-at-a-time CRC-16/CCITT-FALSE, to check the fast one against."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def test_crc_known_answers() -> None:
    assert p.crc16_ccitt(b"123456789") == 0x29B1
    assert p.crc16_ccitt(b"") == 0xFFFF
    assert crc16_bitwise(b"123456789") == 0x29B1


@FUZZ
@given(st.binary(max_size=64))
def test_crc_matches_bitwise_reference(data: bytes) -> None:
    assert p.crc16_ccitt(data) == crc16_bitwise(data)


def test_type_codes_and_length_table() -> None:
    assert all(0x01 <= t <= 0x0F for t in CommandType)
    assert all(0x81 <= t <= 0x8F for t in ReplyType)
    assert set(p.PAYLOAD_LENGTH) == set(CommandType) | set(ReplyType)
    assert p.PAYLOAD_LENGTH[ReplyType.SCAN] == 27
    assert p.SCAN_FRAME_BYTES == 34 == p.frame_bytes(ReplyType.SCAN) == p.MAX_FRAME_BYTES
    assert p.frame_bytes(CommandType.SCAN_ALL) == 7 == p.MIN_FRAME_BYTES
    assert p.frame_bytes(ReplyType.VERSION) == 27
    with pytest.raises(ProtocolError):
        p.frame_bytes(0x42)


def test_wire_time_fits_thesis_scan_budget() -> None:
    scan = p.scan_frame_time_s(9600)
    assert scan == pytest.approx(34 * 10 / 9600)
    request = p.frame_time_s(CommandType.SCAN_ALL, 9600)
    assert request + scan == pytest.approx(0.0427, abs=1e-4)
    assert request + scan < 0.300  # thesis 3.4.3: a full scan of eight in 300 ms
    assert p.scan_frame_time_s(9600, bits_per_byte=11) > scan
    with pytest.raises(ValueError):
        p.scan_frame_time_s(0)


# --- round trips -----------------------------------------------------------------------------

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
statuses = st.integers(0, p.STATUS_MASK).map(SensorStatus)
ascii_ids = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=16)

scan_replies = st.builds(
    ScanReply,
    mode=st.sampled_from(Mode),
    values=st.tuples(*[u16] * 8),
    status=st.tuples(*[statuses] * 8),
    stamp_ms=u16,
    streamed=st.booleans(),
)
messages = st.one_of(
    st.just(ScanAll()),
    st.just(GetVersion()),
    st.builds(ReadOne, st.integers(0, 7)),
    st.builds(SetMode, st.sampled_from(Mode)),
    st.builds(SetStream, u16),
    scan_replies,
    st.builds(VersionReply, u8, u8, u8, u8, ascii_ids),
    st.builds(Ack, st.sampled_from(CommandType)),
    st.builds(Nak, st.sampled_from(NakError), u8),
)


@FUZZ
@given(messages, u8)
def test_every_message_round_trips(message: p.Message, seq: int) -> None:
    raw = p.encode_message(message, seq)
    frame = p.decode_frame(raw)
    assert frame.type == p.message_type(message)
    assert frame.seq == seq
    assert len(raw) == p.frame_bytes(frame.type)
    assert p.parse_frame(raw) == message
    assert p.parse_frame(frame) == message


def test_every_frame_type_is_covered_by_the_round_trip() -> None:
    examples: list[p.Message] = [ScanAll(), ReadOne(3), SetMode(Mode.CALIBRATED), GetVersion()]
    examples.append(SetStream(100))
    examples += [
        ScanReply(Mode.RAW, (1,) * 8, (SensorStatus.OK,) * 8, 5),
        VersionReply(1, 2, 3, 8, "PENTAX-IR8"),
        Ack(CommandType.SET_MODE),
        Nak(NakError.BUSY, CommandType.READ_ONE),
    ]
    assert {p.message_type(m) for m in examples} == set(p.PAYLOAD_LENGTH)
    for m in examples:
        assert p.parse_frame(p.encode_message(m, 255)) == m


@FUZZ
@given(u8, st.tuples(*[u16] * 8), st.tuples(*[statuses] * 8), st.sampled_from(Mode), u16)
def test_encode_scan_parse_scan(seq, values, status, mode, stamp) -> None:
    raw = p.encode_scan(seq, values, status, mode, stamp)
    assert len(raw) == p.SCAN_FRAME_BYTES
    frame = p.decode_frame(raw)
    reply = p.parse_scan(frame.payload)
    assert (reply.values, reply.status, reply.mode, reply.stamp_ms) == (
        values,
        status,
        mode,
        stamp,
    )
    assert not reply.streamed
    assert reply.valid == tuple(s == 0 for s in status)


def test_encode_command_every_command() -> None:
    cases: dict[CommandType, tuple[int | None, p.Message]] = {
        CommandType.SCAN_ALL: (None, ScanAll()),
        CommandType.READ_ONE: (7, ReadOne(7)),
        CommandType.SET_MODE: (1, SetMode(Mode.CALIBRATED)),
        CommandType.GET_VERSION: (None, GetVersion()),
        CommandType.SET_STREAM: (300, SetStream(300)),
    }
    assert set(cases) == set(CommandType)
    for command, (arg, message) in cases.items():
        raw = p.encode_command(command, 42, arg)
        assert raw == p.encode_message(message, 42)
        assert p.parse_frame(raw) == message
    assert p.encode_command(CommandType.SET_STREAM, 0, 0x0102)[5:7] == b"\x01\x02"


def test_reply_helpers() -> None:
    assert p.parse_frame(p.encode_ack(1, CommandType.SET_STREAM)) == Ack(CommandType.SET_STREAM)
    assert p.parse_frame(p.encode_nak(1, NakError.BAD_CRC, 0x33)) == Nak(NakError.BAD_CRC, 0x33)
    assert p.parse_frame(p.encode_version(1, 2, 0, 1, 8, "")) == VersionReply(2, 0, 1, 8, "")
    streamed = p.parse_frame(p.encode_scan(9, [0] * 8, [8] * 8, Mode.CALIBRATED, 1, True))
    assert isinstance(streamed, ScanReply) and streamed.streamed
    assert streamed.mode is Mode.CALIBRATED and streamed.status[0] is SensorStatus.NOT_SAMPLED


# --- golden bytes ----------------------------------------------------------------------------


def test_golden_frames_and_readme_agree() -> None:
    scan_all = p.encode_command(CommandType.SCAN_ALL, 7)
    scan = p.encode_scan(7, GOLDEN_SCAN_VALUES, GOLDEN_SCAN_STATUS, Mode.RAW, 1234)
    assert scan_all.hex(" ") == GOLDEN_SCAN_ALL
    assert scan.hex(" ") == GOLDEN_SCAN
    text = " ".join(README.read_text().lower().split())
    assert GOLDEN_SCAN_ALL in text and GOLDEN_SCAN in text
    for hex_bytes, (message, seq) in GOLDEN_OTHERS.items():
        assert p.encode_message(message, seq).hex(" ") == hex_bytes
        assert hex_bytes in text
        assert p.parse_frame(bytes.fromhex(hex_bytes)) == message


# --- what the codec refuses ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "args"),
    [
        (p.encode_frame, (0x42, 0, b"")),  # unknown type
        (p.encode_frame, (ReplyType.ACK, 0, b"")),  # ACK carries one byte
        (p.encode_frame, (CommandType.SCAN_ALL, 256, b"")),  # seq is a u8
        (p.encode_command, (CommandType.SCAN_ALL, 0, 3)),  # no argument
        (p.encode_command, (CommandType.READ_ONE, 0)),  # argument missing
        (p.encode_command, (CommandType.READ_ONE, 0, 8)),  # sensor 0..7
        (p.encode_command, (CommandType.SET_STREAM, 0, 70000)),
        (p.encode_scan, (0, [0] * 7, [0] * 7, 0, 0)),  # eight records
        (p.encode_scan, (0, [0x10000] + [0] * 7, [0] * 8, 0, 0)),
        (p.encode_scan, (0, [0] * 8, [0x20] + [0] * 7, 0, 0)),  # reserved status bit
        (p.encode_scan, (0, [0] * 8, [0] * 8, 0, 65536)),
        (p.encode_version, (0, 1, 0, 0, 8, "x" * 17)),
        (p.encode_version, (0, 1, 0, 0, 8, "caf\u00e9")),
        (p.encode_version, (0, 256, 0, 0, 8, "")),
        (p.encode_nak, (0, NakError.BUSY, 256)),
    ],
)
def test_encoders_refuse_what_the_wire_cannot_carry(call, args) -> None:
    with pytest.raises(ValueError):  # ProtocolError, or the enum's own ValueError
        call(*args)


def _reframe(frame_type: int, payload: bytes) -> bytes:
    """A CRC-correct frame around any payload (to test the parsers, not the framing)."""
    body = bytes((len(payload), frame_type, 0)) + payload
    return p.SYNC + body + p.crc16_ccitt(body).to_bytes(2, "big")


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"\xa5\x5a\x00",
        _reframe(0x42, b""),  # unknown type
        _reframe(ReplyType.SCAN, bytes(26)),  # wrong length
        _reframe(ReplyType.SCAN, b"\x02" + bytes(26)),  # reserved mode bit
        _reframe(ReplyType.SCAN, bytes(3) + b"\x40" + bytes(23)),  # reserved status bit
        _reframe(ReplyType.VERSION, bytes(4) + b"AB\x00C" + bytes(12)),  # NUL inside id
        _reframe(ReplyType.VERSION, bytes(4) + b"\x07" + bytes(15)),  # not printable
        _reframe(ReplyType.ACK, b"\x81"),  # acks a reply type
        _reframe(ReplyType.NAK, b"\x09\x01"),  # undefined error code
        _reframe(CommandType.READ_ONE, b"\x08"),
        _reframe(CommandType.SET_MODE, b"\x02"),
        p.encode_command(CommandType.SCAN_ALL, 0)[:-1] + b"\x00",  # bad CRC
        b"\x00" + p.encode_command(CommandType.SCAN_ALL, 0)[1:],  # no sync
    ],
)
def test_parse_frame_refuses_malformed_frames(raw: bytes) -> None:
    with pytest.raises(ProtocolError):
        p.parse_frame(raw)


def test_parse_scan_wrong_length() -> None:
    with pytest.raises(ProtocolError):
        p.parse_scan(bytes(28))
    with pytest.raises(TypeError):
        p.encode_payload(object())  # type: ignore[arg-type]
