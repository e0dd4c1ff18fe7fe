"""``gridfuse emulate ir-pentax``: a separate process serving a pty that the driver reads.

The emulator runs as its own process (``python -m plugins.ir_pentax.emulate_cli``, and the
``gridfuse`` console script once the plugin registers the command) in the thesis's hollow
cylinder (fig. 3.34) at the origin: every sensor sees the 1 m wall, nearer by its mounting
offset.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.plugin_manager import Plugins
from plugins.ir_pentax.calibration import default_calibration
from plugins.ir_pentax.driver import PentaxDriver
from plugins.ir_pentax.emulate_cli import COMMAND, configure, parse_pose
from tests.plugins.ir_pentax.test_emulator_driver import DIRECTIONS, ORIGINS

ROOT = Path(__file__).resolve().parents[3]
CYLINDER = ROOT / "pipelines" / "worlds" / "cylinder.yaml"
ARGS = ["ir-pentax", "--world", str(CYLINDER), "--pose", "0,0,0", "--duration-s", "3"]


def cylinder_ranges() -> np.ndarray:
    """Nearest of five rays across each 6-degree beam to the circle r = 1 m (pose 0)."""
    rays = DIRECTIONS[:, None] + np.radians(np.linspace(-3, 3, 5))[None, :]
    u = np.stack([np.cos(rays), np.sin(rays)], axis=-1)
    b = np.einsum("kd,krd->kr", ORIGINS, u)
    c = np.sum(ORIGINS**2, axis=1)[:, None] - 1.0
    return (-b + np.sqrt(b * b - c)).min(axis=1)


def read_first_line(proc: subprocess.Popen[str], timeout_s: float = 60.0) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    assert ready, "the emulator printed no pty path"
    return proc.stdout.readline().strip()


def scan_the_cylinder(cmd: list[str]) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(ROOT / ".numba_cache"))
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        path = read_first_line(proc)
        assert path.startswith("/dev/"), path
        with PentaxDriver(path) as drv:  # defaults: wall timing, like the real controller
            result = drv.scan()
        assert result is not None and (result.status == 0).all()
        ranges, _ = default_calibration().interpolate(np.arange(8), result.values.astype(float))
        print(f"\ncylinder from {path}: {np.round(ranges, 3)} m")
        np.testing.assert_allclose(ranges, cylinder_ranges(), atol=0.05)  # sigma 7 mm at 1 m
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "1 replies" in err


def test_module_entry_point_serves_a_scan() -> None:
    scan_the_cylinder([sys.executable, "-m", "plugins.ir_pentax.emulate_cli", *ARGS])


def test_console_script_serves_a_scan(plugins: Plugins) -> None:
    names = [c.name for c in plugins.registry.commands.commands()]
    script = shutil.which("gridfuse", path=str(Path(sys.executable).parent))
    assert "emulate" in names and script is not None
    scan_the_cylinder([script, "emulate", *ARGS])


def test_command_object_and_arguments() -> None:
    assert COMMAND.name == "emulate"
    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args(["ir-pentax", "--world", "w.yaml", "--pose=-1,2,90"])
    assert (args.pose.x, args.pose.y) == (-1.0, 2.0)
    assert args.pose.theta == pytest.approx(math.pi / 2)
    assert args.duration_s is None and args.line_timing == "wall"
    with pytest.raises(SystemExit):
        parser.parse_args(["sonar", "--world", "w.yaml"])
    with pytest.raises(argparse.ArgumentTypeError):
        parse_pose("1,2")


def test_bad_world_file_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args(["ir-pentax", "--world", str(tmp_path / "none.yaml")])
    assert COMMAND.run(args) == 2
    out = capsys.readouterr()
    assert out.out == "" and "none.yaml" in out.err
