"""Recordings written in checkpoint parts (framework/recording_checkpoints.py): every closed
part loads on its own, only the part being written is incomplete, and a clean close leaves
the one file asked for, holding everything."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from framework.recording import Recorder
from framework.recording_checkpoints import PARTIAL, parts_dir
from framework.recording_readback import footer_error, timeline_values
from tests.conftest import ROOT
from tests.long_room import long_room

N_STEPS = 12


def _log_steps(rec: Recorder, steps: range, check=None) -> None:
    for k in steps:
        rec.set_time(k * 100_000_000)
        rec.set_step(k)  # may start a new part
        rec.log_scalars({"k": float(k)})
        if check is not None:
            check(k)


def test_parts_each_load_and_the_close_merges_them(tmp_path: Path):
    path = tmp_path / "run.rrd"
    folder = parts_dir(path)
    rec = Recorder("t", path=path, checkpoint_s=1e-9)  # a new part at every step

    def check(k: int) -> None:
        names = sorted(p.name for p in folder.iterdir())
        partial = [n for n in names if n.endswith(PARTIAL)]
        assert len(partial) == 1  # only the part being written is incomplete
        for name in names:
            if not name.endswith(PARTIAL):
                assert footer_error(folder / name) is None, name  # every closed part loads

    _log_steps(rec, range(N_STEPS), check)
    assert len(list(folder.glob("*.rrd"))) >= N_STEPS - 1
    rec.close()
    assert rec.write_error is None
    assert not folder.exists() and footer_error(path) is None
    stamps = timeline_values(path, "metrics/k")
    assert stamps == [k * 100_000_000 for k in range(N_STEPS)]  # nothing lost in the merge


def test_a_run_shorter_than_the_interval_is_one_renamed_part(tmp_path: Path):
    path = tmp_path / "run.rrd"
    rec = Recorder("t", path=path, checkpoint_s=3600.0)
    _log_steps(rec, range(3))
    assert (parts_dir(path) / f"part-0000.rrd{PARTIAL}").exists()
    rec.close()
    assert rec.write_error is None and not parts_dir(path).exists()
    assert timeline_values(path, "metrics/k") == [0, 100_000_000, 200_000_000]


def test_sigkill_leaves_parts_that_all_load(tmp_path: Path):
    """A run killed with SIGKILL: every ``.rrd`` part verifies and reads back, the steps they
    hold run without a gap from the start, and only the last, partial part is lost."""
    rrd = tmp_path / "run.rrd"
    folder = parts_dir(rrd)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    cmd = [sys.executable, "-m", "framework.cli", "run", str(long_room(tmp_path, 0.5))]
    proc = subprocess.Popen([*cmd, "--rrd", str(rrd)], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 120.0
        while len(list(folder.glob("*.rrd"))) < 3:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not rrd.exists()
    parts = sorted(folder.glob("*.rrd"))
    assert len(parts) >= 3 and len(list(folder.glob(f"*{PARTIAL}"))) <= 1
    steps: list[int] = []
    for part in parts:
        assert footer_error(part) is None, part
        verify = subprocess.run(
            [str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(part)],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        assert verify.returncode == 0, verify.stderr
        steps += timeline_values(part, "world/vehicle", "step")
    assert steps and sorted(set(steps)) == list(range(min(steps), max(steps) + 1))
    print(f"\nSIGKILL: {len(parts)} parts kept, steps {min(steps)}..{max(steps)} readable")
