"""Teleoperation (issue 9 item 4): the key decoder, the keyboard route through the DRIVING.C
controller, the TTY-only reader, and the arrow keys' names in the script route. The real
terminal is never touched (no TTY in the tests)."""

from __future__ import annotations

import os

from framework.geometry import Pose2D
from plugins.vehicle.drive import DriveController, SimulatedDrive
from plugins.vehicle.routes import ScriptRoute, ScriptRouteConfig
from plugins.vehicle.teleop import KeyboardRoute, KeyboardRouteConfig, KeyDecoder, TerminalKeys

UP, DOWN, LEFT, RIGHT = b"\x1b[A", b"\x1b[B", b"\x1b[D", b"\x1b[C"


def test_arrow_keys_and_letters_decode_even_when_split_across_reads():
    dec = KeyDecoder()
    assert dec.feed(UP + DOWN + b" ") == ["speed_up", "slow_down", "stop"]
    assert dec.feed(b"\x1b") == []
    assert dec.feed(b"[") == []
    assert dec.feed(b"Dq") == ["steer_left"]  # q is no key
    assert dec.feed(RIGHT[:2]) == [] and dec.feed(RIGHT[2:] + b"wc") == [
        "steer_right",
        "speed_up",
        "straight",
    ]
    assert dec.feed(b"\x1b[Z" + b"x") == ["stop_steering"]  # unknown sequence skipped


class _Keys:
    def __init__(self, *chunks: bytes) -> None:
        self.chunks = list(chunks)

    def read_available(self) -> bytes:
        return self.chunks.pop(0) if self.chunks else b""


def test_the_keyboard_route_presses_the_keys_and_any_key_ends_the_steering_loop():
    ctl = DriveController(SimulatedDrive())
    route = KeyboardRoute(
        KeyboardRouteConfig(kind="keyboard", poll_s=0.05), _Keys(UP + UP, LEFT, UP)
    )
    pose = Pose2D(0, 0, 0)
    assert route.tick(0, pose, ctl) == ["speed_up", "speed_up"]
    assert ctl.speed_v == 3.1
    assert route.tick(10_000_000, pose, ctl) == []  # not polled again before poll_s
    assert route.tick(50_000_000, pose, ctl) == ["steer_left"]
    assert ctl.steering_target_deg == 115.0
    assert route.tick(100_000_000, pose, ctl) == ["stop_steering", "speed_up"]  # DRIVING.C
    assert ctl.steering_target_deg is None and ctl.speed_v == 3.7


def test_the_terminal_reader_is_silent_without_a_tty():
    r, w = os.pipe()
    try:
        os.write(w, UP)
        keys = TerminalKeys(r)
        assert not keys.active
        assert keys.read_available() == b""
        keys.restore()
    finally:
        os.close(r)
        os.close(w)


def test_script_route_takes_the_arrow_keys_names():
    cfg = ScriptRouteConfig.model_validate(
        {"kind": "script", "commands": [{"at_s": 0, "command": c} for c in
                                        ("faster", "faster", "left", "slower", "right", "stop")]}
    )  # fmt: skip
    ctl = DriveController(SimulatedDrive())
    done = ScriptRoute(cfg).tick(0, Pose2D(0, 0, 0), ctl)
    assert done == ["speed_up", "speed_up", "steer_left", "slow_down", "steer_right", "stop"]
    assert ctl.speed_v == 0.0 and ctl.steering_target_deg == 55.0
