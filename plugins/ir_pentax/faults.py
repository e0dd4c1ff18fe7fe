"""Fault injection for the IR controller's emulator: what a bad RS-232 line does to replies.

Each reply the emulator sends may, independently and with its own probability, get

- ``garbage``: 1..``garbage_max_bytes`` random bytes inserted before the frame. The bytes
  never contain ``0xA5`` (the first sync byte), so they can never start a false candidate
  and the host decoder must count exactly them as ``garbage`` (``garbage_bytes`` counts them);
- ``bit_flip``: one random bit of the frame flipped;
- ``drop_byte``: one random byte of the frame removed;
- ``delay``: the reply held back ``delay_s`` seconds of wall time (longer than the host's
  timeout, so the host retries and later sees the reply as stale).

Besides per-reply faults: ``stalled_sensor`` (that sensor always reports STALLED with value
0) and ``disconnect_after`` (after that many replies the emulator unplugs itself instead of
sending the next one and, with ``replug_after_s``, plugs back in that much later).
Everything is drawn from one ``numpy.random.default_rng(seed)`` with a fixed number of
draws per reply, so a run is reproducible for a given sequence of replies. Every injected
fault is counted by kind (:attr:`FaultInjector.counts`) and logged
(:attr:`FaultInjector.log`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from plugins.ir_pentax.protocol import N_SENSORS, SYNC1

FAULT_KINDS = (
    "garbage",  # replies with garbage in front
    "garbage_bytes",  # garbage bytes in total
    "bit_flip",
    "drop_byte",
    "delay",
    "stalled",  # sensor records forced to STALLED
    "disconnect",
)


@dataclass(frozen=True, slots=True)
class FaultConfig:
    """Per-reply fault probabilities and the non-random faults; all off by default."""

    garbage_p: float = 0.0
    garbage_max_bytes: int = 20
    bit_flip_p: float = 0.0
    drop_byte_p: float = 0.0
    delay_p: float = 0.0
    delay_s: float = 0.5
    stalled_sensor: int | None = None
    disconnect_after: int | None = None
    replug_after_s: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("garbage_p", "bit_flip_p", "drop_byte_p", "delay_p"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} {p} outside 0..1")
        if self.garbage_max_bytes < 1:
            raise ValueError("garbage_max_bytes must be at least 1")
        if self.delay_s < 0:
            raise ValueError("delay_s must be >= 0")
        if self.stalled_sensor is not None and not 0 <= self.stalled_sensor < N_SENSORS:
            raise ValueError(f"stalled_sensor {self.stalled_sensor} outside 0..{N_SENSORS - 1}")
        if self.disconnect_after is not None and self.disconnect_after < 1:
            raise ValueError("disconnect_after must be >= 1 (replies)")
        if self.replug_after_s is not None and self.replug_after_s < 0:
            raise ValueError("replug_after_s must be >= 0")


class FaultEvent(NamedTuple):
    """One injected fault: the reply's index (0-based, in sending order), its SEQ, the kind
    and a detail (garbage: byte count; bit flip: bit index in the frame; drop: byte index)."""

    reply: int
    seq: int
    kind: str
    detail: int


class Transmission(NamedTuple):
    """What goes on the wire for one reply frame."""

    data: bytes  # garbage + (possibly corrupted) frame
    delay_s: float  # extra wall-time delay before sending
    intact: bool  # the frame bytes are unmodified (garbage and delay do not count)


class FaultInjector:
    """Applies a :class:`FaultConfig` to reply frames, counting and logging every fault."""

    def __init__(self, config: FaultConfig | None = None) -> None:
        self.config = config or FaultConfig()
        self._rng = np.random.default_rng(self.config.seed)
        self.counts: Counter[str] = Counter(dict.fromkeys(FAULT_KINDS, 0))
        self.log: list[FaultEvent] = []
        self.replies = 0
        c = self.config
        # no per-reply fault can ever fire (the config is frozen): the draws are skipped,
        # as nothing else reads this generator
        self._per_reply = max(c.garbage_p, c.bit_flip_p, c.drop_byte_p, c.delay_p) > 0.0

    def apply(self, frame: bytes, seq: int) -> Transmission:
        """The bytes to send for ``frame`` (SEQ ``seq``) and the delay before sending."""
        cfg, rng = self.config, self._rng
        index = self.replies
        self.replies += 1
        if not self._per_reply:
            return Transmission(bytes(frame), 0.0, True)
        # Fixed draws per reply: which faults fire never shifts the later random stream.
        u = rng.random(4)
        n_garbage = int(rng.integers(1, cfg.garbage_max_bytes + 1))
        garbage = rng.integers(0, 255, n_garbage, dtype=np.uint8)
        garbage[garbage >= SYNC1] += 1  # 0..255 without 0xA5
        bit = int(rng.integers(0, 8 * len(frame)))
        drop = int(rng.integers(0, len(frame)))
        data = bytearray(frame)
        intact = True
        if u[1] < cfg.bit_flip_p:
            data[bit // 8] ^= 0x80 >> (bit % 8)
            self._record(index, seq, "bit_flip", bit)
            intact = False
        if u[2] < cfg.drop_byte_p:
            del data[drop]
            self._record(index, seq, "drop_byte", drop)
            intact = False
        if u[0] < cfg.garbage_p:
            data[:0] = garbage.tobytes()
            self._record(index, seq, "garbage", n_garbage)
            self.counts["garbage_bytes"] += n_garbage
        delay = 0.0
        if u[3] < cfg.delay_p:
            delay = cfg.delay_s
            self._record(index, seq, "delay", int(round(delay * 1000)))
        return Transmission(bytes(data), delay, intact)

    def stall(self, values: np.ndarray, status: np.ndarray, sampled: np.ndarray) -> None:
        """Force the stalled sensor's record (if sampled) to STALLED, value 0, in place."""
        k = self.config.stalled_sensor
        if k is not None and sampled[k]:
            values[k] = 0
            status[k] = 0x10  # SensorStatus.STALLED
            self.counts["stalled"] += 1

    def disconnect_due(self, replies_sent: int) -> bool:
        """Whether to unplug instead of sending the next reply, ``replies_sent`` replies
        having gone out (once per run; counted)."""
        n = self.config.disconnect_after
        if n is None or self.counts["disconnect"] or replies_sent < n:
            return False
        self.counts["disconnect"] += 1
        return True

    def _record(self, index: int, seq: int, kind: str, detail: int) -> None:
        self.counts[kind] += 1
        self.log.append(FaultEvent(index, seq, kind, detail))
