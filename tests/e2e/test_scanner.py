"""The dense-sensor pipeline (issue 7): a 360-beam scanning rangefinder at 10 Hz in the room."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.map_quality import assembly_map_quality
from framework.recording import Recorder
from framework.runner import Runner
from framework.sim.scanner import ScannerConfig, ScannerSensor
from tests.conftest import PIPELINES


@pytest.fixture(scope="module")
def scanner_run(plugins):
    path = PIPELINES / "scanner.yaml"
    config = load_pipeline(path, plugins.registry)
    config = config.model_copy(update={"run": config.run.model_copy(update={"duration_s": 10.0})})
    runner = Runner(assemble(config, plugins.registry, path), Recorder("t", path=None), None)
    return runner, runner.run()


def test_every_ray_of_every_scan_is_fused_or_counted(scanner_run):
    runner, summary = scanner_run
    scans = summary.observations["scan"]["range"]
    assert scans == 100  # 10 s at 10 Hz
    no_return = summary.drops["by_source"]["scan"]["no_return"]
    assert summary.beams + no_return == 360 * scans
    assert no_return > 0  # the door and the far corners are beyond 5 m


def test_the_scanner_maps_the_room(scanner_run):
    runner, _ = scanner_run
    q = assembly_map_quality(runner.asm)
    print(f"\nscanner, 10 s: accuracy {q.accuracy_observed:.4f}, coverage {q.coverage:.4f}")
    assert q.accuracy_observed > 0.85
    assert q.coverage_occupied > 0.5  # most of the walls are seen within 10 s


def test_scan_geometry_and_noise(plugins):
    from framework.geometry import Pose2D
    from framework.sensors import SensorContext
    from framework.sim.world import load_world

    world = load_world(PIPELINES / "worlds" / "room.yaml")
    cfg = ScannerConfig(name="s", kind="scanner", beams=8, noise_sigma_m=0.0)
    ctx = SensorContext(world, lambda t: Pose2D(12.5, 10.0, 0.0), np.random.default_rng(0), 0.1,
                        PIPELINES)  # fmt: skip
    ((_, obs),) = ScannerSensor(cfg, ctx).poll(0)
    np.testing.assert_allclose(obs.angles_rad, np.arange(8) * math.pi / 4)  # no repeated ray
    # east wall's inner face at x 15.6: 3.1 m from the centre, straight ahead
    assert obs.ranges_m[0] == pytest.approx(3.1, abs=1e-9) and obs.valid[0]
