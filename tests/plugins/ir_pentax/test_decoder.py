"""The ir_pentax stream decoder: resync, early rejection, exact byte accounting, chunking.

The decoder is checked against :func:`reference_decode`, a slow per-byte implementation of
the documented rules, on fuzzed streams of garbage and valid frames.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from plugins.ir_pentax import protocol as p
from plugins.ir_pentax.decoder import DISCARD_REASONS, REJECT_REASONS, FrameDecoder, SeqTracker
from plugins.ir_pentax.protocol import CommandType, Mode, ReplyType, SensorStatus

FUZZ = settings(derandomize=True, max_examples=200, deadline=None, database=None)


# --- the reference: one byte at a time, the README's rules spelled out -----------------------


@dataclass
class Reference:
    frames: list[bytes]
    discarded: Counter[str]
    rejected: Counter[str]
    buffered: int


def reference_decode(stream: bytes, eof: bool = True) -> Reference:
    """Decode a whole stream by the documented rules, tracking every byte's fate."""
    n = len(stream)
    claim: list[str | None] = [None] * n
    fate: list[str] = ["buffered"] * n
    frames: list[bytes] = []
    rejected: Counter[str] = Counter()
    valid_lengths = set(p.PAYLOAD_LENGTH.values())

    def reject(i: int, k: int, reason: str) -> int:
        rejected[reason] += 1
        for j in range(i, min(i + k, n)):
            claim[j] = claim[j] or reason
        fate[i] = "discarded"
        return i + 1

    i = 0
    while i < n:
        if stream[i] != 0xA5 or i + 1 >= n or stream[i + 1] != 0x5A:
            if i == n - 1 and stream[i] == 0xA5 and not eof:
                break  # maybe the first half of a sync
            fate[i] = "discarded"
            i += 1
            continue
        if i + 3 > n:
            i = reject(i, n - i, "truncated") if eof else n + 1
            continue
        length = stream[i + 2]
        if length not in valid_lengths:
            i = reject(i, 3, "bad_length")
            continue
        if i + 4 > n:
            i = reject(i, n - i, "truncated") if eof else n + 1
            continue
        frame_type = stream[i + 3]
        if frame_type not in p.PAYLOAD_LENGTH:
            i = reject(i, 4, "unknown_type")
            continue
        if p.PAYLOAD_LENGTH[frame_type] != length:
            i = reject(i, 4, "bad_length")
            continue
        end = i + length + 7
        if end > n:
            i = reject(i, n - i, "truncated") if eof else n + 1
            continue
        crc = int.from_bytes(stream[end - 2 : end], "big")
        if p.crc16_ccitt(stream[i + 2 : end - 2]) != crc:
            i = reject(i, end - i, "bad_crc")
            continue
        frames.append(stream[i:end])
        fate[i:end] = ["frame"] * (end - i)
        i = end
    discarded = Counter(claim[j] or "garbage" for j in range(n) if fate[j] == "discarded")
    return Reference(frames, discarded, rejected, fate.count("buffered"))


def _counts(d: dict[str, int]) -> Counter[str]:
    return Counter({k: v for k, v in d.items() if v})


def check_invariant(dec: FrameDecoder) -> None:
    discarded = sum(dec.discarded_bytes.values())
    assert dec.bytes_fed == dec.frame_bytes + discarded + dec.buffered
    assert dec.buffered < p.MAX_FRAME_BYTES


def feed_chunks(dec: FrameDecoder, stream: bytes, sizes: list[int]) -> list[bytes]:
    out, pos, k = [], 0, 0
    while pos < len(stream):
        size = sizes[k % len(sizes)] if sizes else len(stream)
        out += [f.raw for f in dec.feed(stream[pos : pos + size])]
        check_invariant(dec)
        pos, k = pos + size, k + 1
    return out


# --- strategies --------------------------------------------------------------------------------

frame_types = st.sampled_from(sorted(p.PAYLOAD_LENGTH))


@st.composite
def valid_frames(draw: st.DrawFn) -> bytes:
    frame_type = draw(frame_types)
    n = p.PAYLOAD_LENGTH[frame_type]
    payload = draw(st.binary(min_size=n, max_size=n))
    return p.encode_frame(frame_type, draw(st.integers(0, 255)), payload)


@st.composite
def fragments(draw: st.DrawFn) -> bytes:
    """A strict slice of a real frame: a prefix, a suffix or a middle piece."""
    frame = draw(valid_frames())
    a = draw(st.integers(0, len(frame) - 1))
    b = draw(st.integers(a, len(frame) - (1 if a == 0 else 0)))
    return frame[a:b]


headers = st.builds(
    lambda n, t: p.SYNC + bytes((n, t)),
    st.sampled_from([0, 1, 2, 20, 27, 3, 0xA5, 0x5A]),
    st.sampled_from([0x01, 0x02, 0x05, 0x81, 0x82, 0x84, 0x00, 0x42, 0xA5]),
)
garbage_pieces = st.one_of(
    st.binary(max_size=24),
    st.sampled_from([p.SYNC, b"\xa5", b"\x5a", p.SYNC * 2, b"\xa5\xa5\x5a"]),
    headers,
    fragments(),
)
garbage = st.lists(garbage_pieces, max_size=4).map(b"".join)


def emits_nothing(data: bytes) -> bool:
    return reference_decode(data).frames == []


@st.composite
def streams(draw: st.DrawFn) -> tuple[bytes, list[bytes], int]:
    """(stream, the valid frames in it in order, number of garbage bytes)."""
    frames = draw(st.lists(valid_frames(), max_size=8))
    gaps = [draw(garbage) for _ in range(len(frames) + 1)]
    for gap in gaps:
        if not emits_nothing(gap):
            event("gap held a whole frame")
        assume(emits_nothing(gap))  # a gap may not contain a whole valid frame
    stream = b"".join(g + f for g, f in zip(gaps, [*frames, b""], strict=True))
    return stream, frames, sum(map(len, gaps))


chunkings = st.lists(st.integers(1, 40), min_size=1, max_size=6)


# --- the fuzz properties ---------------------------------------------------------------------


@FUZZ
@given(streams(), chunkings)
def test_fuzz_exact_frames_and_exact_accounting(case, sizes) -> None:
    stream, frames, n_garbage = case
    ref = reference_decode(stream)
    if ref.frames != frames:
        event("collision across a gap")
    assume(ref.frames == frames)  # no CRC collision across a gap boundary (p ~ 2**-16)
    dec = FrameDecoder()
    out = feed_chunks(dec, stream, sizes)
    out += [f.raw for f in dec.flush()]
    check_invariant(dec)
    assert out == frames  # all of them, in order, no phantom
    assert dec.frames == len(frames) and dec.buffered == 0
    assert sum(dec.discarded_bytes.values()) == n_garbage
    assert dec.frame_bytes == len(stream) - n_garbage
    assert _counts(dec.discarded_bytes) == ref.discarded  # by reason, byte for byte
    assert _counts(dec.rejected_frames) == ref.rejected
    for reason in ref.rejected:
        event(f"rejected {reason}")


@FUZZ
@given(st.lists(st.one_of(valid_frames(), garbage_pieces), max_size=10).map(b"".join), chunkings)
def test_chunking_does_not_matter(stream: bytes, sizes: list[int]) -> None:
    decoders = [FrameDecoder() for _ in range(3)]
    outs = [
        feed_chunks(decoders[0], stream, []),  # one chunk
        feed_chunks(decoders[1], stream, [1]),  # one byte at a time
        feed_chunks(decoders[2], stream, sizes),
    ]
    assert outs[0] == outs[1] == outs[2]
    ref = reference_decode(stream, eof=False)
    assert outs[0] == ref.frames
    for dec in decoders:
        assert dec.stats() == decoders[0].stats()
        assert dec.buffered == ref.buffered
        assert _counts(dec.discarded_bytes) == ref.discarded
    flushed = [[f.raw for f in dec.flush()] for dec in decoders]
    assert flushed[0] == flushed[1] == flushed[2]
    assert outs[0] + flushed[0] == reference_decode(stream).frames


def test_frames_are_parsed_fields() -> None:
    raw = p.encode_scan(200, [1, 2, 3, 4, 5, 6, 7, 8], [0] * 8, Mode.RAW, 99)
    (frame,) = FrameDecoder().feed(b"\x00\x01" + raw)
    assert (frame.type, frame.seq, frame.raw) == (ReplyType.SCAN, 200, raw)
    assert frame.payload == raw[5:-2]
    reply = p.parse_frame(frame)
    assert isinstance(reply, p.ScanReply) and reply.values == (1, 2, 3, 4, 5, 6, 7, 8)


# --- single-bit errors ---------------------------------------------------------------------

# 0xA55A as a reading puts a sync pair inside the payload: the worst case for resync.
SCAN = p.encode_scan(
    17,
    [0xA55A, 712, 668, 0x5AA5, 609, 948, 709, 878],
    [0, SensorStatus.NO_ECHO, 0, 0, 0, 0, 0, SensorStatus.STALLED],
    Mode.RAW,
    0xA55A,
)
VERSION = p.encode_version(18, 1, 2, 3, 8, "PENTAX-IR8")
FOLLOWING = p.encode_command(CommandType.SCAN_ALL, 19)


@pytest.mark.parametrize("frame", [SCAN, VERSION], ids=["SCAN", "VERSION"])
def test_every_single_bit_error_is_detected(frame: bytes) -> None:
    assert p.SYNC in SCAN[2:]
    for bit in range(len(frame) * 8):
        corrupted = bytearray(frame)
        corrupted[bit // 8] ^= 1 << (bit % 8)
        dec = FrameDecoder()
        out = dec.feed(FOLLOWING + bytes(corrupted) + FOLLOWING) + dec.flush()
        assert [f.raw for f in out] == [FOLLOWING, FOLLOWING], f"bit {bit}"
        assert sum(dec.discarded_bytes.values()) == len(frame), f"bit {bit}"
        check_invariant(dec)


# --- rejection without waiting ---------------------------------------------------------------


def test_impossible_length_rejected_on_the_len_byte() -> None:
    dec = FrameDecoder()
    assert dec.feed(p.SYNC) == [] and dec.buffered == 2
    dec.feed(b"\x05")  # no type has 5 payload bytes
    assert dec.rejected_frames["bad_length"] == 1
    assert dec.buffered == 0 and dec.discarded_bytes["bad_length"] == 3
    check_invariant(dec)


@pytest.mark.parametrize(
    ("length", "frame_type", "reason"),
    [(27, CommandType.SCAN_ALL, "bad_length"), (0, 0x42, "unknown_type"), (1, 0x81, "bad_length")],
)
def test_wrong_length_for_type_or_unknown_type_rejected_on_the_type_byte(
    length: int, frame_type: int, reason: str
) -> None:
    dec = FrameDecoder()
    for byte in p.SYNC + bytes((length,)):
        dec.feed(bytes((byte,)))
    assert sum(dec.rejected_frames.values()) == 0
    dec.feed(bytes((frame_type,)))
    assert dec.rejected_frames[reason] == 1
    assert dec.discarded_bytes[reason] == 4 and dec.buffered == 0


def test_real_frame_inside_a_false_start_is_found() -> None:
    frame = p.encode_ack(3, CommandType.SET_MODE)
    for false_start in (p.SYNC, p.SYNC + b"\x1b", p.SYNC + b"\x1b\x81", frame[:-1]):
        dec = FrameDecoder()
        out = dec.feed(false_start + frame)
        out += dec.feed(bytes(p.MAX_FRAME_BYTES))  # enough to resolve a long false start
        assert [f.raw for f in out] == [frame], false_start.hex()
        assert sum(dec.rejected_frames.values()) >= 1


def test_a_false_start_delays_but_does_not_hide_a_frame() -> None:
    dec = FrameDecoder()
    frame = p.encode_command(CommandType.GET_VERSION, 1)
    assert dec.feed(p.SYNC + bytes((27, 0x81)) + frame) == []  # waits for 34 bytes
    assert dec.buffered == 4 + len(frame)
    (got,) = dec.flush()
    assert got.raw == frame and dec.rejected_frames["truncated"] == 1
    assert dec.discarded_bytes["truncated"] == 4


def test_type_subset_rejects_the_other_direction() -> None:
    dec = FrameDecoder(p.REPLY_TYPES)
    assert dec.feed(p.encode_command(CommandType.READ_ONE, 0, 1)) == []
    assert dec.rejected_frames["unknown_type"] == 1  # LEN 1 is an ACK's, TYPE is a command
    assert dec.feed(p.encode_command(CommandType.SCAN_ALL, 0)) == []
    assert dec.rejected_frames["bad_length"] == 1  # no reply has an empty payload
    (frame,) = dec.feed(p.encode_ack(0, CommandType.SET_STREAM))
    assert frame.type == ReplyType.ACK


def test_bounded_memory_on_hostile_input() -> None:
    dec = FrameDecoder()
    hostile = (p.SYNC + b"\x1b\x81" + bytes(25)) * 200 + p.SYNC * 500 + b"\xa5" * 300
    for k in range(0, len(hostile), 7):
        dec.feed(hostile[k : k + 7])
        check_invariant(dec)
        assert len(dec._claims) <= p.MAX_FRAME_BYTES
    assert dec.frames == 0
    dec.flush()
    assert dec.buffered == 0 and sum(dec.discarded_bytes.values()) == len(hostile)
    assert set(dec.discarded_bytes) == set(DISCARD_REASONS)
    assert set(dec.rejected_frames) == set(REJECT_REASONS)


def test_empty_feed_and_empty_flush() -> None:
    dec = FrameDecoder()
    assert dec.feed(b"") == [] and dec.flush() == []
    assert dec.stats()["bytes_fed"] == 0


# --- SeqTracker ------------------------------------------------------------------------------


def test_seq_tracker_counts_gaps_across_the_wrap() -> None:
    t = SeqTracker()
    assert [t.update(s) for s in (254, 255, 0, 1)] == [0, 0, 0, 0]
    assert t.update(4) == 2  # 2 and 3 lost
    assert t.update(4) == 0 and t.duplicates == 1
    assert t.update(250) == 245
    assert t.update(2) == 7  # 251..255, 0, 1
    assert (t.received, t.gaps, t.lost) == (8, 3, 254)
    t.reset()
    assert t.update(100) == 0
    with pytest.raises(ValueError):
        t.update(256)


@FUZZ
@given(st.integers(0, 255), st.lists(st.integers(1, 255), max_size=20))
def test_seq_tracker_lost_equals_skipped(start: int, steps: list[int]) -> None:
    t, seq = SeqTracker(), start
    t.update(seq)
    for step in steps:
        seq = (seq + step) % 256
        t.update(seq)
    assert t.lost == sum(s - 1 for s in steps)
    assert t.gaps == sum(1 for s in steps if s > 1)
