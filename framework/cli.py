"""The ``gridfuse`` command line: ``run``, ``validate``, ``plugins``, ``compare``, and the
subcommands plugins add (``emulate``, ``calibrate``)."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

_STARTED = time.perf_counter()  # before framework's imports: their cost is part of start-up

from framework.config.paths import PathPolicy, add_path_option  # noqa: E402
from framework.plugin_manager import PluginLoadError, Plugins, load_plugins  # noqa: E402


def _load(strict: bool) -> Plugins:
    plugins = load_plugins(strict=strict)
    for failure in plugins.failures:
        print(f"gridfuse: warning: {failure}", file=sys.stderr)
    return plugins


def _read_config(path: str, plugins: Plugins):  # type: ignore[no-untyped-def]
    from framework.config.errors import ConfigError
    from framework.config.pipeline import load_pipeline

    try:
        return load_pipeline(path, plugins.registry)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return None


def cmd_validate(args: argparse.Namespace) -> int:
    config = _read_config(args.pipeline, args.plugins)
    if config is None:
        return 2
    print(f"{args.pipeline}: ok (pipeline {config.name!r}, {len(config.sensors)} sensors)")
    return 0


def _report_interrupt(rrd: Path | None, write_error: str | None) -> None:
    done = "" if rrd is None else f"; recording {rrd} closed"
    if write_error:
        done += f" ({write_error})"
    print(f"gridfuse run: interrupted{done}", file=sys.stderr)


def _paths(args: argparse.Namespace) -> PathPolicy:
    """The path policy of ``args.pipeline`` (confined unless ``--allow-outside-paths``)."""
    return PathPolicy.for_config(Path(args.pipeline), confine=not args.allow_outside_paths)


def _output_problem(flag: str, path: str | None, folder: bool) -> str | None:
    """Why ``path`` (``flag``'s value) cannot take a run's output, a file or (``folder``) a
    folder of files, or None; checked before the run, so that a typo costs no run."""
    if path is None:
        return None
    p = Path(path)
    if folder and p.exists() and not p.is_dir():
        return f"{flag} {p}: exists and is not a folder"
    if not folder and p.is_dir():
        return f"{flag} {p}: is a folder, not a file"
    # the nearest existing ancestor must be a folder (the run creates the rest)
    up = p if folder else p.parent
    while not up.exists() and up != up.parent:
        up = up.parent
    if not up.is_dir():
        return f"{flag} {p}: {up} is not a folder"
    return None


def cmd_run(args: argparse.Namespace) -> int:
    from framework.assembly import AssemblyError, assemble
    from framework.config.errors import ConfigError
    from framework.outputs import write_pngs
    from framework.recording import Recorder
    from framework.recording_checkpoints import parts_dir
    from framework.runner import Runner

    plugins: Plugins = args.plugins
    imported = time.perf_counter()
    config = _read_config(args.pipeline, plugins)
    if config is None:
        return 2
    for problem in (_output_problem("--json", args.json, False),
                    _output_problem("--png", args.png, True)):  # fmt: skip
        if problem is not None:
            print(f"gridfuse run: {problem}", file=sys.stderr)
            return 2
    rrd = None if args.no_record else Path(args.rrd or Path("runs") / f"{config.name}.rrd")
    if rrd is not None and not args.overwrite:
        for existing in (rrd, parts_dir(rrd)):
            if existing.exists():
                print(f"{existing}: exists; pass --overwrite to replace it", file=sys.stderr)
                return 2
    try:
        asm = assemble(config, plugins.registry, Path(args.pipeline), paths=_paths(args))
    except (AssemblyError, ConfigError, OSError, ValueError) as exc:
        print(f"{args.pipeline}: {exc}", file=sys.stderr)
        return 2
    try:
        recorder = Recorder(
            f"gridfuse-{config.name}",
            path=rrd,
            spawn=args.spawn,
            checkpoint_s=config.recording.checkpoint_every_s,
        )
    except OSError as exc:
        print(f"gridfuse run: {exc}", file=sys.stderr)
        return 2
    runner = Runner(asm, recorder, progress=sys.stderr)
    assembled = time.perf_counter()

    def stop(signum: int, frame: object) -> None:
        """First SIGINT/SIGTERM: finish the current tick, then close as at the end; a second
        one interrupts at once (the recording is still closed)."""
        if runner.stop.is_set():
            raise KeyboardInterrupt
        runner.stop.set()

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        summary = runner.run()
    except KeyboardInterrupt:
        recorder.close()  # flushes: the file is complete up to the interruption
        _report_interrupt(rrd, recorder.write_error)
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        recorder.close()
    print(summary.format())
    print(
        f"start-up         imports and plugins {imported - _STARTED:.3f} s, config and assembly "
        f"{assembled - imported:.3f} s, kernels {summary.startup_s:.3f} s (numba cache load or "
        "compile)"
    )
    if rrd is not None:
        print(f"recording        {rrd}  (open with: .venv/bin/rerun {rrd})")
    failed = False  # an output that could not be written: the others still are
    if args.json:
        try:
            summary.write_json(args.json)
        except OSError as exc:
            print(f"gridfuse run: --json: {exc}", file=sys.stderr)
            failed = True
    if args.png:
        try:
            for p in write_pngs(asm, Path(args.png)):
                print(f"png              {p}")
        except OSError as exc:
            print(f"gridfuse run: --png: {exc}", file=sys.stderr)
            failed = True
    if runner.stop.is_set():
        _report_interrupt(rrd, recorder.write_error)
        return 130
    if recorder.write_error:  # e.g. the disk filled up: the map is done, the recording is not
        print(f"gridfuse run: {recorder.write_error}", file=sys.stderr)
        return 1
    return 1 if failed else 0


def cmd_plugins(args: argparse.Namespace) -> int:
    plugins: Plugins = args.plugins
    provided = plugins.registry.provided_by()
    for name in sorted(plugins.names()):
        kinds = provided.get(name, {})
        desc = "; ".join(f"{cat}: {', '.join(ks)}" for cat, ks in sorted(kinds.items()))
        print(f"{name:<12} {desc or '(no kinds)'}")
    for failure in plugins.failures:
        print(f"{failure.name:<12} FAILED: {failure.error}")
    return 1 if plugins.failures and args.strict_plugins else 0


def build_parser(plugins: Plugins | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gridfuse", description=__doc__)
    parser.add_argument(
        "--strict-plugins", action="store_true", help="fail if any plugin fails to load"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a pipeline and print its summary")
    run.add_argument("pipeline", help="pipeline YAML file")
    out = run.add_mutually_exclusive_group()
    out.add_argument("--rrd", help="recording path (default runs/<pipeline name>.rrd)")
    out.add_argument("--no-record", action="store_true", help="write no recording")
    run.add_argument("--spawn", action="store_true", help="also open the rerun viewer")
    run.add_argument("--png", metavar="DIR", help="write the final maps as PNG files")
    run.add_argument("--json", metavar="PATH", help="write the summary as JSON")
    run.add_argument("--overwrite", action="store_true", help="replace an existing recording file")
    add_path_option(run)
    run.set_defaults(func=cmd_run)
    val = sub.add_parser("validate", help="check a pipeline file; constructs nothing")
    val.add_argument("pipeline")
    val.set_defaults(func=cmd_validate)
    plug = sub.add_parser("plugins", help="list the plugins found and the kinds they provide")
    plug.set_defaults(func=cmd_plugins)
    from framework import compare

    cmp = sub.add_parser(
        "compare", help="run pipelines on identical raw data, metrics side by side"
    )
    compare.configure(cmp)
    cmp.set_defaults(func=compare.run)
    if plugins is not None:
        for command in plugins.registry.commands.commands():
            p = sub.add_parser(command.name, help=command.help)
            command.configure(p)
            p.set_defaults(func=command.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    strict = "--strict-plugins" in argv
    try:
        plugins = _load(strict)  # plugin commands must exist before parsing
    except PluginLoadError as exc:
        print(f"gridfuse: {exc}", file=sys.stderr)
        return 2
    args = build_parser(plugins).parse_args(argv)
    args.plugins = plugins
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
