"""Incremental, resynchronising decoder of the controller's byte stream (thesis 3.4.3).

:class:`FrameDecoder` turns bytes, arriving in any chunking, into CRC-checked
:class:`~plugins.ir_pentax.protocol.Frame` s. It hunts for the sync pair with
``bytearray.find`` (no per-byte Python loop), rejects a candidate as soon as its LEN or TYPE
is impossible (:data:`~plugins.ir_pentax.protocol.PAYLOAD_LENGTH` is the only table it
reads), and after any rejection resumes one byte past the candidate's first sync byte, so a
real frame that starts inside a false one is still found.

Byte accounting (every byte fed ends in exactly one place, once)::

    bytes_fed == frame_bytes + sum(discarded_bytes.values()) + buffered

- a byte inside an emitted frame is counted in ``frame_bytes`` and never discarded;
- a rejected candidate *claims* the bytes the decoder examined to reject it (3 for a LEN
  that no type has, 4 for an unknown TYPE or a LEN not the TYPE's, the whole frame for a bad
  CRC, all that is left at :meth:`FrameDecoder.flush` for a truncated one). Claims are
  first come, first served: a byte already claimed keeps its first claim;
- a byte is discarded when the hunt passes over it, attributed to the reason of the claim
  covering it, or to ``garbage`` if none does. A claimed byte that turns out to belong to
  a later valid frame is emitted, not discarded (its claim lapses).

So ``rejected_frames[r]`` counts candidates and ``discarded_bytes[r]`` the bytes they cost;
``discarded_bytes["garbage"]`` is line noise outside any candidate.
"""

from __future__ import annotations

import binascii
from collections import deque
from collections.abc import Iterable

from plugins.ir_pentax.protocol import PAYLOAD_LENGTH, SYNC, SYNC1, Frame

REJECT_REASONS = ("bad_length", "unknown_type", "bad_crc", "truncated")
DISCARD_REASONS = ("garbage", *REJECT_REASONS)

_crc = binascii.crc_hqx


class FrameDecoder:
    """Bytes in, CRC-checked frames out, with counters of what was thrown away and why.

    ``types`` restricts the accepted frame types to a subset of ``PAYLOAD_LENGTH`` (a host
    passes ``REPLY_TYPES``, so a command-shaped false start is rejected at its TYPE byte).
    Memory is bounded: between calls at most ``MAX_FRAME_BYTES - 1`` bytes are buffered.
    """

    def __init__(self, types: Iterable[int] | None = None) -> None:
        if types is None:
            table = dict(PAYLOAD_LENGTH)
        else:
            table = {t: PAYLOAD_LENGTH[t] for t in types}
        self._expected = [table.get(t, -1) for t in range(256)]
        lengths = set(table.values())
        self._len_ok = [n in lengths for n in range(256)]
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._claims: deque[tuple[int, int, str]] = deque()  # (start, end, reason), sorted
        self._need = 1  # buffered length at which the next decision can be taken
        self.bytes_fed = 0
        self.frames = 0
        self.frame_bytes = 0
        self.discarded_bytes: dict[str, int] = dict.fromkeys(DISCARD_REASONS, 0)
        self.rejected_frames: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)

    @property
    def buffered(self) -> int:
        """Bytes held back: an incomplete candidate, or a trailing first sync byte."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Frame]:
        """Take the next bytes of the stream; return the frames they complete, in order."""
        buf = self._buf
        buf += data
        self.bytes_fed += len(data)
        if len(buf) < self._need:  # the pending candidate cannot be decided yet
            return []
        return self._scan(eof=False)

    def flush(self) -> list[Frame]:
        """End of stream: resolve what is buffered (an incomplete candidate is rejected as
        ``truncated`` and the bytes after its first are rescanned); ``buffered`` becomes 0."""
        return self._scan(eof=True)

    def stats(self) -> dict[str, object]:
        """A snapshot of the counters (for logs and metrics)."""
        return {
            "bytes_fed": self.bytes_fed,
            "frames": self.frames,
            "frame_bytes": self.frame_bytes,
            "buffered": self.buffered,
            "discarded_bytes": dict(self.discarded_bytes),
            "rejected_frames": dict(self.rejected_frames),
        }

    # The hot loop: one iteration per sync candidate, never per byte of garbage.
    def _scan(self, eof: bool) -> list[Frame]:
        buf, base = self._buf, self._base
        n = len(buf)
        expected, len_ok = self._expected, self._len_ok
        out: list[Frame] = []
        pos = done = 0  # search from pos; bytes before done are emitted or discarded
        need = 1
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                keep = n - 1 if (not eof and pos < n and buf[n - 1] == SYNC1) else n
                if keep > done:
                    self._discard(base + done, base + keep)
                done = keep
                need = 2 if keep < n else 1
                break
            if i > done:
                self._discard(base + done, base + i)
                done = i
            pos = i + 1  # where the hunt resumes if this candidate is rejected
            if n - i < 3:
                if not eof:
                    need = 3
                    break
                self._reject(base + i, base + n, "truncated")
                continue
            length = buf[i + 2]
            if not len_ok[length]:
                self._reject(base + i, base + i + 3, "bad_length")
                continue
            if n - i < 4:
                if not eof:
                    need = 4
                    break
                self._reject(base + i, base + n, "truncated")
                continue
            want = expected[buf[i + 3]]
            if want != length:
                reason = "unknown_type" if want < 0 else "bad_length"
                self._reject(base + i, base + i + 4, reason)
                continue
            end = i + length + 7
            if end > n:
                if not eof:
                    need = end - i
                    break
                self._reject(base + i, base + n, "truncated")
                continue
            if _crc(buf[i + 2 : end - 2], 0xFFFF) != (buf[end - 2] << 8 | buf[end - 1]):
                self._reject(base + i, base + end, "bad_crc")
                continue
            raw = bytes(buf[i:end])
            out.append(Frame(raw[3], raw[4], raw[5:-2], raw))
            done = pos = end
        if out:
            self.frames += len(out)
            self.frame_bytes += sum(len(f.raw) for f in out)
        del buf[:done]
        self._base = base + done
        self._need = need
        claims = self._claims
        while claims and claims[0][1] <= self._base:  # lapsed: covered by emitted frames
            claims.popleft()
        return out

    def _reject(self, start: int, end: int, reason: str) -> None:
        """Count a rejected candidate and claim its examined bytes [start, end) (offsets)."""
        self.rejected_frames[reason] += 1
        claims = self._claims
        if claims and claims[-1][1] > start:
            start = claims[-1][1]
        if start < end:
            claims.append((start, end, reason))

    def _discard(self, a: int, b: int) -> None:
        """Discard stream bytes [a, b): to the claims covering them, the rest to garbage."""
        counts, claims = self.discarded_bytes, self._claims
        while claims and a < b:
            start, end, reason = claims[0]
            if end <= a:  # lapsed
                claims.popleft()
                continue
            if start >= b:
                break
            if start > a:
                counts["garbage"] += start - a
                a = start
            stop = min(end, b)
            counts[reason] += stop - a
            a = stop
            if end <= b:
                claims.popleft()
        if a < b:
            counts["garbage"] += b - a


class SeqTracker:
    """Counts lost and repeated frames from their SEQ numbers (u8, wrapping 255 -> 0).

    A serial line does not reorder, so a forward jump of k means k - 1 frames lost; the same
    SEQ again is a duplicate. A loss of 256 or more frames in a row is invisible.
    """

    def __init__(self) -> None:
        self.last: int | None = None
        self.received = 0
        self.lost = 0
        self.gaps = 0
        self.duplicates = 0

    def update(self, seq: int) -> int:
        """Record ``seq``; return how many frames went missing just before it."""
        if not 0 <= seq <= 0xFF:
            raise ValueError(f"seq {seq} outside 0..255")
        self.received += 1
        last, self.last = self.last, seq
        if last is None:
            return 0
        step = (seq - last) & 0xFF
        if step == 0:
            self.duplicates += 1
            return 0
        missing = step - 1
        if missing:
            self.gaps += 1
            self.lost += missing
        return missing

    def reset(self) -> None:
        """Forget the last SEQ (after SET_STREAM restarts the stream counter)."""
        self.last = None
