"""The cylinder run's .rrd read back: the README's entity paths exist, one map row per
recorded step, static data static, stamps on the sim_time timeline, the operator's views
(local map, speed and steering) at their configured rates."""

from __future__ import annotations

import re

import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.recording import Recorder
from framework.recording_readback import (
    entity_paths,
    is_static,
    read_entity_rows,
    timeline_values,
)
from framework.runner import Runner
from tests.conftest import PIPELINES, ROOT

CYLINDER = PIPELINES / "cylinder.yaml"


@pytest.fixture(scope="module")
def recorded(plugins, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "cylinder.rrd"
    cfg = load_pipeline(CYLINDER, plugins.registry)
    rec = Recorder("gridfuse-cylinder", path=path)
    runner = Runner(assemble(cfg, plugins.registry, CYLINDER), rec)
    try:
        runner.run()
    finally:
        rec.close()
    return path, runner


def readme_entity_paths() -> list[str]:
    """Entity paths in the README's table, with the cylinder's names substituted."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Recorded entity paths", 1)[1].split("\n## ", 1)[0]
    paths = re.findall(r"^\| `([^`]+)` \|", section, flags=re.M)
    assert len(paths) >= 10, "the README's entity table is missing"
    subst = {"<sensor>": "ir", "<name>": "global", "<key>": "observed_cells"}
    out = []
    for p in paths:
        for k, v in subst.items():
            p = p.replace(k, v)
        if "<" not in p:
            out.append(p)
    return out


def test_readme_entity_paths_exist(recorded):
    path, _ = recorded
    present = entity_paths(path)
    for entity in readme_entity_paths():
        if entity == "world/vehicle/footprint":
            continue  # the static vehicle has no footprint
        if entity in ("world/maps/robot_view", "world/maps/sensor/ir"):
            continue  # opinion_pool only: tests/e2e/test_room_recording.py
        if entity.startswith("world/cameras/"):
            continue  # a camera's: tests/plugins/vision/test_room_vision.py
        if entity.startswith("world/navigation/"):
            continue  # the explore route's: tests/e2e/test_explore.py reads all four
        if entity == "metrics/<key>":
            entity = "metrics/observed_cells"
        assert "/" + entity.lstrip("/") in present or entity in present, entity


def test_one_map_row_per_recorded_step(recorded):
    path, runner = recorded
    steps, every = runner.counters.steps, runner.asm.config.recording.maps_every_n_steps
    expected = steps // every + (1 if steps % every else 0)
    assert runner.counters.recorded_steps == expected == 90
    assert read_entity_rows(path, "world/maps/global") == expected
    assert read_entity_rows(path, "world/maps/global/probability") == expected
    assert read_entity_rows(path, "world/maps/global/decision") == expected
    assert read_entity_rows(path, "metrics/observed_cells") == expected


def test_static_and_timed_data(recorded):
    path, _ = recorded
    assert is_static(path, "world/objects")
    assert is_static(path, "world/vehicle/ir/mount")
    stamps = timeline_values(path, "world/sensors/ir/beams")
    assert len(stamps) == 720
    assert stamps[:3] == [0, 10_000_000, 20_000_000]


def test_operator_views_at_their_rates(recorded):
    path, runner = recorded
    steps, cfg = runner.counters.steps, runner.asm.config.recording
    assert read_entity_rows(path, "vehicle/speed_m_s", static=False) == steps  # each step
    assert read_entity_rows(path, "vehicle/steering_deg", static=False) == steps
    every = cfg.local_map_every_n_steps
    # the first step (step 1) already has a pose: the sensor at the cylinder's centre
    assert read_entity_rows(path, "world/vehicle/local_map", "Image:buffer") == steps // every
    assert timeline_values(path, "world/vehicle/local_map", "step")[:2] == [
        every - 1,
        2 * every - 1,
    ]
