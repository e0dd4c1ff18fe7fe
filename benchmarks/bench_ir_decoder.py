"""Benchmark of the ir_pentax stream decoder (plugins.ir_pentax.decoder.FrameDecoder).

Workload: 20,000 controller frames (95% SCAN, the rest ACK / VERSION / NAK, seeded random
fields) with 20% of the stream's bytes garbage between them: three quarters random bytes,
one quarter truncated frames (each a false start the decoder must reject and resync
from). The stream is cut into reads of a fixed size outside the timed region and fed to a
fresh decoder; the median of several repetitions counts. Before timing, one pass checks the
decoder returns exactly the frames and discards exactly the garbage.

Run alone: ``.venv/bin/python benchmarks/bench_ir_decoder.py``.
"""

from __future__ import annotations

import random
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plugins.ir_pentax import protocol as p  # noqa: E402
from plugins.ir_pentax.decoder import FrameDecoder  # noqa: E402

N_FRAMES = 20_000
GARBAGE_FRACTION = 0.20  # of all bytes in the stream
FRAGMENT_SHARE = 0.25  # of the garbage bytes: truncated real frames
REPETITIONS = 5
SEED = 1994
WORKLOAD = "ir_pentax/decoder, 20% garbage"


def _frame(rng: random.Random, seq: int) -> bytes:
    roll = rng.random()
    if roll < 0.95:
        values = [rng.randrange(65536) for _ in range(p.N_SENSORS)]
        status = [rng.choice((0, 0, 0, 0, 1, 2, 4, 8, 16)) for _ in range(p.N_SENSORS)]
        return p.encode_scan(seq, values, status, rng.randrange(2), rng.randrange(65536))
    if roll < 0.98:
        return p.encode_ack(seq, p.CommandType.SET_STREAM)
    if roll < 0.99:
        return p.encode_nak(seq, p.NakError.BUSY, p.CommandType.READ_ONE)
    return p.encode_version(seq, 1, 0, 0, 8, "PENTAX-IR8")


def _clean(gap: bytes, frame: bytes) -> bool:
    """True if ``gap`` before ``frame`` decodes to exactly ``frame``. A frame cut short by
    k bytes becomes whole again when the next k bytes equal its missing tail (1 in 256
    for k = 1; the README's "Limits"): such a gap would make the count ambiguous."""
    dec = FrameDecoder()
    return [f.raw for f in dec.feed(gap + frame) + dec.flush()] == [frame]


def make_stream(seed: int = SEED) -> tuple[bytes, list[bytes], int]:
    """(stream, its frames in order, garbage bytes); built once, outside the timed region."""
    rng = random.Random(seed)
    frames = [_frame(rng, k & 0xFF) for k in range(N_FRAMES)]
    frame_bytes = sum(map(len, frames))
    budget = round(frame_bytes * GARBAGE_FRACTION / (1 - GARBAGE_FRACTION))
    parts: list[bytes] = []
    n_garbage = 0
    for k, frame in enumerate(frames):
        share = (budget - n_garbage) // (N_FRAMES - k)  # spread what is left evenly-ish
        size = min(budget - n_garbage, rng.randrange(0, 2 * share + 2))
        if size and rng.random() < FRAGMENT_SHARE:
            victim = frames[rng.randrange(N_FRAMES)]
            gap = victim[: min(size, len(victim) - 1)]  # never a whole frame
        else:
            gap = rng.randbytes(size)
        while not _clean(gap, frame):  # rare: fresh random bytes instead
            gap = rng.randbytes(len(gap))
        parts += (gap, frame)
        n_garbage += len(gap)
    stream = b"".join(parts)
    return stream, frames, n_garbage


def _decode(chunks: list[bytes], parse: bool) -> FrameDecoder:
    dec = FrameDecoder()
    feed = dec.feed
    if parse:
        parse_frame = p.parse_frame
        for chunk in chunks:
            for frame in feed(chunk):
                parse_frame(frame)
    else:
        for chunk in chunks:
            feed(chunk)
    dec.flush()
    return dec


def _check(stream: bytes, frames: list[bytes], n_garbage: int) -> None:
    dec = FrameDecoder()
    out = [f.raw for f in dec.feed(stream)] + [f.raw for f in dec.flush()]
    if out != frames or sum(dec.discarded_bytes.values()) != n_garbage:
        raise AssertionError("decoder did not return exactly the frames of the stream")


def _time(chunks: list[bytes], parse: bool) -> float:
    _decode(chunks, parse)  # warm-up
    times = []
    for _ in range(REPETITIONS):
        t0 = time.perf_counter()
        _decode(chunks, parse)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run() -> list[dict]:
    """Time the decoder for several read sizes; returns the result rows of ``results.json``."""
    stream, frames, n_garbage = make_stream()
    _check(stream, frames, n_garbage)
    rows = []
    variants = [("decode, 4096 B reads", 4096, False), ("decode, 34 B reads", 34, False)]
    variants += [("decode, 1 B reads", 1, False), ("decode+parse, 4096 B reads", 4096, True)]
    for variant, read, parse in variants:
        chunks = [stream[k : k + read] for k in range(0, len(stream), read)]
        seconds = _time(chunks, parse)
        row = {
            "workload": WORKLOAD,
            "variant": variant,
            "frames_per_s": len(frames) / seconds,
            "bytes_per_s": len(stream) / seconds,
            "frames": len(frames),
            "bytes": len(stream),
            "garbage_fraction": n_garbage / len(stream),
            "seconds_median": seconds,
            "repetitions": REPETITIONS,
        }
        rows.append(row)
        print(
            f"{WORKLOAD:<34} {variant:<28} {row['frames_per_s']:>12,.0f} frames/s "
            f"{row['bytes_per_s']:>14,.0f} B/s"
        )
    return rows


if __name__ == "__main__":
    run()
