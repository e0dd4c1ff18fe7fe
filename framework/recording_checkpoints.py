"""A recording written in checkpoints, so that a killed run loses one interval at the most.

rerun writes an .rrd file's footer only when its sink closes, and ``rerun rrd verify`` and
``RrdReader.store()`` refuse a file without one: a run killed with SIGKILL would leave an
unreadable file. So a long run is written as parts: ``<name>.rrd.parts/part-0000.rrd``,
``part-0001.rrd``, ... The recording switches to a new part every ``every_s`` seconds of
wall time; switching closes the previous part (footer written) and renames it from
``.rrd.partial`` to ``.rrd``. Only the part being written is ever incomplete, and it keeps
the ``.partial`` suffix, so every ``.rrd`` in the folder loads. On a clean close, the last
part is closed the same way and the parts become the one file asked for: renamed when there
is only one, else merged with ``rerun rrd merge`` (the parts share the recording id; static
data such as the world lives in part 0) and the folder removed. After a kill the folder
stays: open it with ``rerun <name>.rrd.parts/*.rrd``; what is lost is the last partial
part, at most ``every_s`` seconds of wall time.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import rerun as rr

__all__ = ["CheckpointedFile", "parts_dir"]

PARTIAL = ".partial"


def parts_dir(path: Path) -> Path:
    """Where the parts of the recording ``path`` are written: ``<path>.parts``."""
    return path.with_name(path.name + ".parts")


def _rerun_cli() -> str | None:
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")


class CheckpointedFile:
    """The file sinks of one recording at ``path``, rotated every ``every_s`` wall seconds."""

    def __init__(self, path: Path, every_s: float) -> None:
        if not every_s > 0:
            raise ValueError(f"checkpoint interval must be positive, got {every_s} s")
        self.path, self.every_s = Path(path), float(every_s)
        self.folder = parts_dir(self.path)
        self.parts: list[Path] = []  # finished parts, in order
        self._current: Path | None = None
        self._opened = 0
        self._since = self._last_call = time.monotonic()

    def start(self, rec: rr.RecordingStream) -> None:
        """Clear a stale parts folder and attach the first part's sink."""
        if self.folder.exists():
            shutil.rmtree(self.folder)
        self.folder.mkdir(parents=True)
        self._open(rec)

    def _open(self, rec: rr.RecordingStream) -> None:
        self._current = self.folder / f"part-{self._opened:04d}.rrd{PARTIAL}"
        self._opened += 1
        rec.set_sinks(rr.FileSink(str(self._current)))  # closes the previous part's sink
        self._since = time.monotonic()

    def _seal(self, part: Path) -> None:
        """``part`` is closed (its footer written): drop its ``.partial`` suffix."""
        done = part.with_name(part.name[: -len(PARTIAL)])
        part.rename(done)
        self.parts.append(done)

    def maybe_rotate(self, rec: rr.RecordingStream) -> bool:
        """Start a new part when ``every_s`` would pass before the next call (judged by the
        time since the previous call), so that no part is open longer; ``True`` if it did."""
        now = time.monotonic()
        step = now - self._last_call
        self._last_call = now
        if now + step - self._since < self.every_s:
            return False
        rec.flush()
        previous = self._current
        assert previous is not None
        self._open(rec)
        self._seal(previous)
        return True

    def finish(self) -> str | None:
        """After the stream disconnected: seal the last part and make the one file; an error
        message naming the parts folder if the parts could not be merged (they are kept)."""
        if self._current is not None:
            self._seal(self._current)
            self._current = None
        if len(self.parts) == 1:
            self.parts[0].replace(self.path)
            self.folder.rmdir()
            return None
        cli = _rerun_cli()
        if cli is None:
            return f"recording left in parts in {self.folder}: no rerun CLI found to merge them"
        done = subprocess.run(
            [cli, "rrd", "merge", *map(str, self.parts), "-o", str(self.path)],
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            tail = done.stderr.strip().splitlines()[-1:] or ["no message"]
            return f"recording left in parts in {self.folder}: rerun rrd merge failed: {tail[0]}"
        shutil.rmtree(self.folder)
        return None
