"""The three backends of ``ir_pentax`` post the same kind of views of the same world: ``sim``
(no line), ``emulator`` (in-process pty) and ``serial`` (the driver on a port given by path:
here an emulator's pty, the code path of real hardware), plus the YAML mounting override."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.geometry import Pose2D
from framework.recording import Recorder
from framework.runner import Runner
from framework.sim.world import load_world
from plugins.ir_pentax.emulator import PentaxEmulator
from plugins.ir_pentax.mounting import DEFAULT_MOUNTING

WORLD = (
    "name: w\nbounds_m: [-5, -5, 5, 5]\nobstacles:\n"
    "  - {kind: wall, points_m: [[2.05, -4.0], [2.05, 4.0]], thickness_m: 0.1}\n"
)


def write_pipeline(tmp_path: Path, ir: str) -> Path:
    (tmp_path / "w.yaml").write_text(WORLD)
    path = tmp_path / "p.yaml"
    path.write_text(
        textwrap.dedent(
            """\
            name: p
            world: w.yaml
            grid: {resolution_m: 0.1, width_cells: 80, height_cells: 80, origin_m: [-4, -4]}
            sensors:
              - {name: pose, kind: true_pose, period_s: 0.3}
              - IR
            fusion: {kind: global_grid}
            run: {duration_s: 3.0}
            """
        ).replace("IR", ir)
    )
    return path


def mean_ranges(plugins, path: Path) -> tuple[np.ndarray, Runner]:
    cfg = load_pipeline(path, plugins.registry)
    asm = assemble(cfg, plugins.registry, path)
    views = []
    integrate = asm.fusion.integrate

    def spy(obs, pose):  # type: ignore[no-untyped-def]
        views.append(obs.ranges_m.reshape(-1, 5)[:, 2])  # the boresight ray of each reading
        return integrate(obs, pose)

    asm.fusion.integrate = spy  # type: ignore[method-assign]
    runner = Runner(asm, Recorder("t", path=None), None)
    runner.run()
    return np.mean(views, axis=0), runner


def wall_ranges() -> np.ndarray:
    """Nearest return over each 6-degree beam from the vehicle at the origin (x = 2.0)."""
    origins, headings = DEFAULT_MOUNTING
    out = []
    for o, h in zip(origins, headings, strict=True):
        best = min((2.0 - o[0]) / math.cos(h + d) for d in np.radians(np.linspace(-3, 3, 5)))
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("backend", ["sim", "emulator"])
def test_sim_and_emulator_backends_read_the_wall(plugins, tmp_path, backend):
    path = write_pipeline(tmp_path, f"{{name: ir, kind: ir_pentax, backend: {backend}}}")
    means, runner = mean_ranges(plugins, path)
    assert runner.counters.observations["ir"]["raw"] == 10
    # ten noisy scans, Table 3.1: sigma 7-66 mm over 2-2.9 m; readings quantised to counts
    np.testing.assert_allclose(means, wall_ranges(), atol=0.06)


def test_serial_backend_drives_a_port_given_by_path(plugins, tmp_path):
    world = load_world(write_pipeline(tmp_path, "{name: x, kind: true_pose}").parent / "w.yaml")
    emulator = PentaxEmulator(world, lambda: Pose2D(0.0, 0.0, 0.0), seed=3)
    port = emulator.start()
    try:
        serial = f"{{port: '{port}', timeout_s: 0.5}}"
        ir = f"{{name: ir, kind: ir_pentax, backend: serial, serial: {serial}}}"
        means, runner = mean_ranges(plugins, write_pipeline(tmp_path, ir))
    finally:
        emulator.stop()
    sensor_counters = runner.asm.sensors[1].counters()
    assert sensor_counters["driver.scans_ok"] == 10 and sensor_counters["failed_scans"] == 0
    np.testing.assert_allclose(means, wall_ranges(), atol=0.06)


def test_mounting_override_from_yaml(plugins, tmp_path):
    mounts = ", ".join("{position_m: [0.0, 0.0], direction_deg: 90}" for _ in range(8))
    path = write_pipeline(tmp_path, f"{{name: ir, kind: ir_pentax, mounting: [{mounts}]}}")
    means, _ = mean_ranges(plugins, path)
    np.testing.assert_allclose(means, 2.0, atol=0.06)  # all eight straight ahead, 2 m


@pytest.mark.parametrize("url", ["socket://192.0.2.1:4001", "rfc2217://host:2217", "loop://"])
def test_a_serial_url_is_refused_unless_allowed(plugins, tmp_path, url):
    """A pyserial URL could reach the network from a config: refused by default, naming the
    field, accepted with ``allow_url: true`` (the pipeline validates, nothing is opened)."""
    from framework.config.errors import ConfigError
    from framework.config.pipeline import load_pipeline

    ir = f"{{name: ir, kind: ir_pentax, backend: serial, serial: {{port: '{url}'}}}}"
    with pytest.raises(ConfigError, match=r"sensors\.1\.serial.*is a URL, not a device path"):
        load_pipeline(write_pipeline(tmp_path, ir), plugins.registry)
    allowed = ir.replace(f"port: '{url}'", f"port: '{url}', allow_url: true")
    config = load_pipeline(write_pipeline(tmp_path, allowed), plugins.registry)
    assert config.sensors[1].serial.port == url
