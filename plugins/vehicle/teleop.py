"""Route source ``keyboard``: the operator at a terminal, as the thesis's arrow keys (issue 9
item 4; DRIVING.C reads the keys and calls ``speed_incr``, ``speed_decr``, ``stear_left``,
``stear_right``, ``init_all``).

Keys: up (or ``w``) faster, down (``s``) slower, left (``a``) steer left, right (``d``)
steer right, space stop, ``c`` wheels straight, ``x`` stop steering. As in DRIVING.C, whose
steering loop runs until the limit *or a key is pressed*, any key pressed while the steering
motor runs stops it first. Scripted commands go through the ``script`` route (the same
commands, ``faster`` / ``slower`` / ``left`` / ``right`` / ``stop`` accepted as names).
The avoidance reflex (``vehicle.avoidance``) acts after the route either way.

:class:`TerminalKeys` reads stdin without blocking (``select`` with a zero timeout) in
cbreak mode, only when stdin is a TTY; otherwise the route stays silent. Run with
``run.clock: wall`` so simulated time keeps pace with the operator.
"""

from __future__ import annotations

import atexit
import os
import select
import sys
from typing import Literal, Protocol

from pydantic import BaseModel, ConfigDict, Field

from framework.geometry import Pose2D
from plugins.vehicle.drive import DriveController
from plugins.vehicle.routes import RouteSource

KEYS: dict[bytes, str] = {
    b"\x1b[A": "speed_up",
    b"\x1b[B": "slow_down",
    b"\x1b[D": "steer_left",
    b"\x1b[C": "steer_right",
    b"\x1bOA": "speed_up",  # application cursor mode
    b"\x1bOB": "slow_down",
    b"\x1bOD": "steer_left",
    b"\x1bOC": "steer_right",
    b"w": "speed_up",
    b"s": "slow_down",
    b"a": "steer_left",
    b"d": "steer_right",
    b" ": "stop",
    b"c": "straight",
    b"x": "stop_steering",
}
_PREFIXES = {k[:i] for k in KEYS for i in range(1, len(k))}


class KeyDecoder:
    """Bytes from the terminal to operator commands; an escape sequence split across reads
    is completed by the next one, unknown bytes are skipped."""

    def __init__(self) -> None:
        self._pending = b""

    def feed(self, data: bytes) -> list[str]:
        buf, out = self._pending + data, []
        i = 0
        while i < len(buf):
            for n in (3, 1):
                key = buf[i : i + n]
                if key in KEYS and len(key) == n:
                    out.append(KEYS[key])
                    i += n
                    break
            else:
                if buf[i:] in _PREFIXES:
                    break  # wait for the rest of the sequence
                i += 1
        self._pending = buf[i:]
        return out


class KeySource(Protocol):
    def read_available(self) -> bytes:
        """The bytes typed since the last call (never blocks)."""
        ...


class TerminalKeys:
    """Non-blocking reader of a TTY's keys in cbreak mode (terminal restored at exit).
    ``active`` is False (and :meth:`read_available` returns nothing) when ``fd`` is not a
    TTY."""

    def __init__(self, fd: int | None = None) -> None:
        self.fd = sys.stdin.fileno() if fd is None else fd
        self.active = os.isatty(self.fd)
        self._saved: list | None = None  # type: ignore[type-arg]
        if self.active:
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
            atexit.register(self.restore)

    def read_available(self) -> bytes:
        if not self.active:
            return b""
        ready, _, _ = select.select([self.fd], [], [], 0.0)
        return os.read(self.fd, 64) if ready else b""

    def restore(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None


class KeyboardRouteConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    kind: Literal["keyboard"] = Field(description="The operator's keys at the terminal.")
    poll_s: float = Field(0.05, gt=0, description="How often the keys are read, seconds.")


class KeyboardRoute(RouteSource):
    """Operator commands from ``keys`` (default: :class:`TerminalKeys` on stdin, opened at
    the first tick, so that building a pipeline never touches the terminal)."""

    def __init__(self, config: KeyboardRouteConfig, keys: KeySource | None = None) -> None:
        self.config = config
        self.keys = keys
        self.decoder = KeyDecoder()
        self._next_ns = 0

    def tick(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        if stamp_ns < self._next_ns:
            return []
        self._next_ns = stamp_ns + round(self.config.poll_s * 1e9)
        if self.keys is None:
            self.keys = TerminalKeys()
        done: list[str] = []
        for command in self.decoder.feed(self.keys.read_available()):
            if controller.steering_target_deg is not None and command != "stop_steering":
                controller.stop_steering()
                done.append("stop_steering")
            getattr(controller, command)()
            done.append(command)
        return done
