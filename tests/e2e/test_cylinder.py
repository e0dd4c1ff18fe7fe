"""Fig. 3.34: the rotary IR sensor inside a hollow cylinder of radius 1 m, run end to end
through the real pipeline file (pipelines/cylinder.yaml), for both update rules."""

from __future__ import annotations

import numpy as np
import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.metrics import RadialProfile
from framework.recording import Recorder
from framework.runner import Runner
from tests.conftest import PIPELINES

CYLINDER = PIPELINES / "cylinder.yaml"


def run_cylinder(plugins, rule: str) -> Runner:
    cfg = load_pipeline(CYLINDER, plugins.registry)
    cfg = cfg.model_copy(update={"fusion": cfg.fusion.model_copy(update={"rule": rule})})
    runner = Runner(assemble(cfg, plugins.registry, CYLINDER), Recorder("t", path=None))
    runner.run()
    return runner


@pytest.fixture(scope="module", params=["bayes", "thesis"])
def cylinder(request, plugins) -> tuple[str, Runner]:
    return request.param, run_cylinder(plugins, request.param)


def cell_distances(runner: Runner) -> np.ndarray:
    xs, ys = runner.asm.geometry.cell_centers()
    return np.hypot(xs, ys)


def test_profile_after_2_and_10_turns(cylinder):
    rule, runner = cylinder
    two: RadialProfile = runner.profiles["2 turns"]
    ten: RadialProfile = runner.profiles["10 turns"]
    print(f"\n{rule}: ring  2 turns  10 turns")
    for r, a, b in zip(two.inner_m, two.mean_p, ten.mean_p, strict=True):
        print(f"  {r:4.2f}  {a:.3f}  {b:.3f}")
    peak_r, peak_p = ten.peak()
    assert 1.0 <= peak_r <= 1.25, peak_r
    assert peak_p > (0.65 if rule == "bayes" else 0.55), peak_p
    assert np.all(np.abs(ten.mean_within(1.5, 2.0) - 0.5) <= 0.02)
    if rule == "bayes":
        assert ten.peak()[1] > two.peak()[1]
        inside_two, inside_ten = two.mean_within(0.0, 0.8), ten.mean_within(0.0, 0.8)
        assert inside_ten.mean() < inside_two.mean()


def test_every_cell_within_0_8_m_is_empty_and_beyond_1_5_m_unknown(cylinder):
    rule, runner = cylinder
    p = runner.asm.fusion.global_map.probabilities()
    d = cell_distances(runner)
    assert p[d < 0.8].max() < 0.1, rule
    assert np.all(np.abs(p[(d > 1.5) & (d < 2.0)] - 0.5) <= 0.02)


def test_counts_are_consistent(cylinder):
    _, runner = cylinder
    c = runner.counters
    assert c.steps == 720 and c.beams == 720
    assert c.observations["ir"] == {"range": 720, "raw": 720}
    assert runner.asm.drops.total == 0
