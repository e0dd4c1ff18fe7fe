"""``gridfuse emulate ir-pentax``: the IR array's controller emulated on a pseudo-terminal.

Starts a :class:`~plugins.ir_pentax.emulator.PentaxEmulator` seeing ``--world`` from the
fixed ``--pose`` and prints the pty's path (``/dev/pts/N``) as the first line on stdout, so
a driver, a terminal program or another process can open it like a serial port. Runs for
``--duration-s`` seconds, or until Ctrl-C. Timing is ``wall`` by default (replies take the
controller's scan time and the line's wire time, like the real device); fault flags inject
line errors (see ``plugins/ir_pentax/faults.py``). The plugin hands the command to the
framework as :data:`COMMAND`; :func:`emulate_main` (``python -m
plugins.ir_pentax.emulate_cli``) runs it stand-alone.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
from collections.abc import Sequence

from framework.config.errors import ConfigError
from framework.geometry import Pose2D
from framework.registry import Command
from framework.sim.world import load_world
from plugins.ir_pentax.emulator import SENSOR_TIME_S, PentaxEmulator
from plugins.ir_pentax.faults import FaultConfig

HELP = "emulate a device on a pseudo-terminal (ir-pentax: the IR array's controller)"
DEVICES = ("ir-pentax",)


def parse_pose(text: str) -> Pose2D:
    """``X,Y,THETA_DEG`` (metres, metres, degrees CCW from +x) -> :class:`Pose2D`."""
    parts = text.split(",")
    try:
        x, y, theta_deg = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"pose {text!r}: need X,Y,THETA_DEG numbers") from None
    if not all(math.isfinite(v) for v in (x, y, theta_deg)):
        raise argparse.ArgumentTypeError(f"pose {text!r}: numbers must be finite")
    return Pose2D(x, y, math.radians(theta_deg))


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"probability {text} outside 0..1")
    return value


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("device", choices=DEVICES, help="the device to emulate")
    parser.add_argument("--world", required=True, metavar="FILE", help="world YAML file")
    parser.add_argument(
        "--pose",
        type=parse_pose,
        default=Pose2D(0.0, 0.0, 0.0),
        metavar="X,Y,THETA_DEG",
        help="the vehicle's fixed pose in the world (m, m, deg; default 0,0,0; "
        "write --pose=-1,0,90 when X is negative)",
    )
    parser.add_argument("--baud", type=int, default=9600, help="line rate for the timing")
    parser.add_argument("--seed", type=int, default=0, help="seed of the range noise")
    parser.add_argument(
        "--line-timing",
        choices=("wall", "simulated"),
        default="wall",
        help="wall: replies take scan + wire time (default); simulated: at once",
    )
    parser.add_argument(
        "--sensor-time-s",
        type=float,
        default=SENSOR_TIME_S,
        help=f"multiplex time per sensor sampled (default {SENSOR_TIME_S} s)",
    )
    parser.add_argument("--link", metavar="PATH", help="also publish the pty as this symlink")
    parser.add_argument(
        "--duration-s", type=float, default=None, help="exit after this long (default: Ctrl-C)"
    )
    f = parser.add_argument_group("fault injection (probabilities per reply)")
    f.add_argument("--garbage-p", type=_probability, default=0.0, help="garbage before a frame")
    f.add_argument("--bit-flip-p", type=_probability, default=0.0, help="one bit flipped")
    f.add_argument("--drop-byte-p", type=_probability, default=0.0, help="one byte dropped")
    f.add_argument("--delay-p", type=_probability, default=0.0, help="reply delayed")
    f.add_argument("--delay-s", type=float, default=0.5, help="delay of a delayed reply, s")
    f.add_argument("--stalled-sensor", type=int, default=None, help="sensor 0..7 always STALLED")
    f.add_argument("--disconnect-after", type=int, default=None, help="unplug after N replies")
    f.add_argument("--replug-after-s", type=float, default=None, help="replug this much later")
    f.add_argument("--fault-seed", type=int, default=0, help="seed of the fault draws")


def _faults(args: argparse.Namespace) -> FaultConfig:
    return FaultConfig(
        garbage_p=args.garbage_p,
        bit_flip_p=args.bit_flip_p,
        drop_byte_p=args.drop_byte_p,
        delay_p=args.delay_p,
        delay_s=args.delay_s,
        stalled_sensor=args.stalled_sensor,
        disconnect_after=args.disconnect_after,
        replug_after_s=args.replug_after_s,
        seed=args.fault_seed,
    )


def run(args: argparse.Namespace) -> int:
    try:
        world = load_world(args.world)
        faults = _faults(args)
        pose: Pose2D = args.pose
        emulator = PentaxEmulator(
            world,
            lambda: pose,
            seed=args.seed,
            baud=args.baud,
            line_timing=args.line_timing,
            sensor_time_s=args.sensor_time_s,
            faults=faults,
            link_path=args.link,
        )
        path = emulator.start()
    except (ConfigError, OSError, ValueError) as exc:
        print(f"gridfuse emulate: {exc}", file=sys.stderr)
        return 2
    try:
        print(path, flush=True)
        print(
            f"gridfuse emulate: {args.device} on {path} (link {emulator.link_path}), world "
            f"{world.name!r}, pose ({pose.x:g} m, {pose.y:g} m, "
            f"{math.degrees(pose.theta):g} deg), {args.baud} baud, {args.line_timing} timing",
            file=sys.stderr,
            flush=True,
        )
        threading.Event().wait(args.duration_s)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
        injected = {k: n for k, n in emulator.faults_injected.items() if n}
        print(
            f"gridfuse emulate: {emulator.replies_sent} replies, faults {injected or 'none'}",
            file=sys.stderr,
        )
    return 0


COMMAND = Command("emulate", HELP, configure, run)


def emulate_main(argv: Sequence[str] | None = None) -> int:
    """Run the command stand-alone: ``python -m plugins.ir_pentax.emulate_cli ir-pentax ...``."""
    parser = argparse.ArgumentParser(prog="gridfuse emulate", description=HELP)
    configure(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(emulate_main())
