"""SIGINT and SIGTERM stop ``gridfuse run`` cleanly: the recording is flushed, closed (its
footer written) and readable up to the interruption (issue 8, item 5)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from framework.recording_checkpoints import parts_dir
from framework.recording_readback import entity_paths, footer_error, timeline_values
from tests.conftest import ROOT
from tests.long_room import long_room


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_closes_the_recording_cleanly(tmp_path: Path, sig: int):
    rrd = tmp_path / "run.rrd"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "framework.cli",
            "run",
            str(long_room(tmp_path)),
            "--rrd",
            str(rrd),
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120.0
        folder = parts_dir(rrd)  # written in checkpoint parts until the run closes it
        while sum(f.stat().st_size for f in folder.glob("*")) < 200_000:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the run wrote nothing"
            time.sleep(0.2)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted; recording" in err and "closed" in err
    # the run stopped after its current tick and summed up what it had done
    sim_s = float(out.split("simulated time")[1].split()[0])
    assert 1.0 < sim_s < 3600.0, out
    assert footer_error(rrd) is None  # complete: rerun's footer is there
    assert not parts_dir(rrd).exists()  # the parts were merged into it
    assert "/world/maps/global" in entity_paths(rrd)
    stamps = timeline_values(rrd, "world/vehicle")
    assert len(stamps) > 10 and max(stamps) > 1_000_000_000  # over a simulated second kept


def test_a_full_disk_is_reported_and_the_run_finishes(tmp_path: Path):
    """Writes past 300 kB fail (RLIMIT_FSIZE, as on a full disk): the run still maps to its
    end and prints its summary, then names the incomplete recording and exits 1."""
    import resource

    def limit() -> None:  # in the child: writes past the limit fail with EFBIG, no signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    rrd = tmp_path / "run.rrd"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(ROOT / ".numba_cache")}
    done = subprocess.run(
        [sys.executable, "-m", "framework.cli", "run", str(ROOT / "pipelines" / "room.yaml"),
         "--rrd", str(rrd)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, preexec_fn=limit,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert "simulated time   45.000 s" in done.stdout  # mapping went on to the end
    assert "map quality" in done.stdout
    assert "recording" in done.stderr and ("incomplete" in done.stderr or "parts" in done.stderr)
