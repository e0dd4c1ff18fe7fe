"""The room run's .rrd read back (issue 5): the maps of both fusion strategies under
``world/maps/global``, ``world/maps/robot_view`` and ``world/maps/sensor/<name>``, the local
map in the vehicle frame agreeing with the global map, speed and steering every step, and
the objects of the summary as outlines and wire frames."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from framework.assembly import assemble
from framework.config.pipeline import load_pipeline
from framework.recording import Recorder, occupancy_percent
from framework.recording_readback import component_rows, entity_paths, timeline_values
from framework.runner import Runner
from tests.conftest import PIPELINES

DURATION_S = 12.0


def _pipeline(tmp: Path, fusion: str) -> Path:
    text = (PIPELINES / "room.yaml").read_text()
    text = text.replace("world: worlds/", f"world: {PIPELINES}/worlds/")
    text = re.sub(r"duration_s: [0-9.]+", f"duration_s: {DURATION_S}", text)
    text = text.replace("kind: global_grid", f"kind: {fusion}")
    if fusion != "global_grid":  # the wheel-scale calibration stacks global grids only
        text = re.sub(r"\n  wheel_scale: .*", "", text)
    path = tmp / f"room_{fusion}.yaml"
    path.write_text(text)
    return path


def _run(plugins, tmp: Path, fusion: str):
    path = _pipeline(tmp, fusion)
    cfg = load_pipeline(path, plugins.registry)
    rrd = tmp / f"{fusion}.rrd"
    rec = Recorder("gridfuse-room-test", path=rrd)
    runner = Runner(assemble(cfg, plugins.registry, path), rec, progress=None)
    try:
        summary = runner.run()
    finally:
        rec.close()
    assert rec.write_error is None
    return rrd, runner, summary


@pytest.fixture(scope="module")
def global_grid(plugins, tmp_path_factory):
    return _run(plugins, tmp_path_factory.mktemp("room_gg"), "global_grid")


@pytest.fixture(scope="module")
def opinion_pool(plugins, tmp_path_factory):
    return _run(plugins, tmp_path_factory.mktemp("room_op"), "opinion_pool")


def _last(rrd: Path, entity: str, component: str):
    return component_rows(rrd, entity, component)[-1][1]


def _gridmap(rrd: Path, entity: str, shape: tuple[int, int]) -> np.ndarray:
    return np.array(_last(rrd, entity, "GridMap:data")[0], np.uint8).reshape(shape)[::-1]


def test_map_paths_of_both_fusions(global_grid, opinion_pool) -> None:
    gg, op = entity_paths(global_grid[0]), entity_paths(opinion_pool[0])
    assert "/world/maps/global" in gg and "/world/maps/robot_view" not in gg
    for entity in ("global", "robot_view", "sensor/ir"):
        for leaf in ("", "/probability"):
            assert f"/world/maps/{entity}{leaf}" in op
    assert not [p for p in op if "sensor." in p]


def test_recorded_maps_are_the_fusions_last_maps(opinion_pool) -> None:
    rrd, runner, _ = opinion_pool
    shape = runner.asm.geometry.shape
    maps = runner.asm.fusion.maps()
    for name, entity in (("global", "global"), ("robot_view", "robot_view"),
                         ("sensor.ir", "sensor/ir")):  # fmt: skip
        got = _gridmap(rrd, f"world/maps/{entity}", shape)
        np.testing.assert_array_equal(got, occupancy_percent(maps[name]), err_msg=entity)
    assert (occupancy_percent(maps["global"]) != 255).sum() > 1000  # the room was mapped


def test_local_map_agrees_with_the_global_map(global_grid) -> None:
    rrd, runner, _ = global_grid
    cfg, geo = runner.asm.config.recording, runner.asm.geometry
    local = dict(component_rows(rrd, "world/vehicle/local_map", "Image:buffer"))
    maps = dict(component_rows(rrd, "world/maps/global", "GridMap:data"))
    poses = component_rows(rrd, "world/vehicle", "Transform3D:translation")
    turns = dict(component_rows(rrd, "world/vehicle", "Transform3D:quaternion"))
    rows = round(2 * cfg.local_map_half_width_m / geo.resolution_m)
    cols = round(cfg.depth_of_view_m / geo.resolution_m)
    both = sorted(set(local) & set(maps))  # steps where the local map and the maps were logged
    assert len(both) >= 5
    checked = 0
    for stamp in both:
        image = np.array(local[stamp][0], np.uint8).reshape(rows, cols)
        grid = np.array(maps[stamp][0], np.uint8).reshape(geo.shape)[::-1]  # [iy, ix]
        t, xyz = max((p for p in poses if p[0] <= stamp), key=lambda p: p[0])
        qz, qw = turns[t][0][2], turns[t][0][3]
        x, y, theta = xyz[0][0], xyz[0][1], 2.0 * math.atan2(qz, qw)
        for j, i in [(rows // 2, cols // 4), (rows // 3, cols // 2), (rows - 2, cols - 3)]:
            xv = (i + 0.5) * geo.resolution_m
            yv = -cfg.local_map_half_width_m + (j + 0.5) * geo.resolution_m
            wx = x + math.cos(theta) * xv - math.sin(theta) * yv
            wy = y + math.sin(theta) * xv + math.cos(theta) * yv
            ix, iy = math.floor(wx / geo.resolution_m), math.floor(wy / geo.resolution_m)
            percent, grey = int(grid[iy, ix]), int(image[j, i])
            if percent == 255:
                assert grey == 128
                continue
            # the same P(occ): 100 P rounded vs 255 (1 - P) rounded
            assert abs(percent / 100 - (1 - grey / 255)) <= 0.0071, (stamp, j, i)
            checked += 1
    assert checked >= 5


def test_speed_and_steering_every_step(global_grid) -> None:
    rrd, runner, summary = global_grid
    steps = summary.steps
    assert timeline_values(rrd, "vehicle/speed_m_s", "step") == list(range(steps))
    speed = np.array([v[0] for _, v in component_rows(rrd, "vehicle/speed_m_s", "Scalars:scalars")])
    steer = [v[0] for _, v in component_rows(rrd, "vehicle/steering_deg", "Scalars:scalars")]
    assert len(speed) == len(steer) == steps
    route_speed = runner.asm.config.vehicle.route.speed_m_s
    assert speed.max() == pytest.approx(route_speed, rel=0.05) and speed.min() >= -1e-9
    assert 2.0 < max(abs(s) for s in steer) < 45.0  # degrees, not radians: the loop turns


def test_objects_are_the_summarys_objects(global_grid) -> None:
    rrd, _, summary = global_grid
    objects = summary.metrics["objects"]
    assert objects, "the room's walls and furniture make objects"
    entity = "world/maps/global/objects"
    np.testing.assert_allclose(
        _last(rrd, entity, "centre_x_m"), [o["centre_m"][0] for o in objects]
    )
    np.testing.assert_allclose(
        _last(rrd, entity, "centre_y_m"), [o["centre_m"][1] for o in objects]
    )
    np.testing.assert_allclose(_last(rrd, entity, "length_m"), [o["size_m"][0] for o in objects])
    frames = np.array(_last(rrd, "world/maps/global/wireframes", "LineStrips3D:strips"))
    outline = _last(rrd, entity, "LineStrips2D:strips")
    assert frames.shape == (3 * len(outline), 2, 3)
    height = 0.5
    assert set(np.round(frames[..., 2], 6).ravel()) == {0.0, height}


@pytest.mark.parametrize(("name", "surface"), [("room", True), ("room_thesis", False)])
def test_the_recorded_windows_are_the_ones_fused(plugins, tmp_path, monkeypatch, name, surface):
    # room.yaml fuses the surface windows (each ends right after its reading's bin): the pdf
    # cells recorded beside each view are those windows, not Appendix A's whole ones
    import framework.runner as runner_module

    seen = []
    original = runner_module.window_cells

    def capture(geo, origins, angles, starts, masses, n_bins, q, rasterizer):
        seen.append((np.asarray(starts) + np.asarray(n_bins) * q, q))
        return original(geo, origins, angles, starts, masses, n_bins, q, rasterizer)

    monkeypatch.setattr(runner_module, "window_cells", capture)
    ranges = []
    original_view = Recorder.log_sensor_view

    def log_view(self, source, origins, angles, ranges_m, valid):
        ranges.append(np.asarray(ranges_m)[np.asarray(valid, dtype=bool)])
        return original_view(self, source, origins, angles, ranges_m, valid)

    monkeypatch.setattr(Recorder, "log_sensor_view", log_view)
    text = (PIPELINES / f"{name}.yaml").read_text()
    text = text.replace("world: worlds/", f"world: {PIPELINES}/worlds/")
    text = re.sub(r"duration_s: [0-9.]+", "duration_s: 3.0", text)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    rec = Recorder("t", path=tmp_path / "w.rrd")
    try:
        Runner(assemble(load_pipeline(path, plugins.registry), plugins.registry, path), rec,
               progress=None).run()  # fmt: skip
    finally:
        rec.close()
    assert len(seen) == len(ranges) > 5
    beyond = np.concatenate([end - (r + q) for (end, q), r in zip(seen, ranges, strict=True)])
    if surface:
        assert beyond.max() < 1e-9  # no window reaches past its reading's bin
    else:
        assert beyond.max() > 0.1  # the thesis's windows go on behind the reading
