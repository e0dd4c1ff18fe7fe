"""The operator's views in the recording (issue 5): map paths of both fusion strategies, the
local map in the vehicle frame, vehicle speed and steering, the objects as outlines and wire
frames, buffered poses, bulk pdf windows and the blueprint. Each recorded thing is read back
from the .rrd and its content checked."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from framework import recording_readback as rb
from framework.beam_update import rasterize_beam
from framework.decisions import EMPTY, OCCUPIED
from framework.fusion.opinion_pool import local_map_name
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.objects import extrude_wireframe, find_objects
from framework.recording import (
    FLUSH_ROWS,
    OPERATOR_FROM_VEHICLE,
    UNKNOWN_GREY,
    Recorder,
    map_path,
    probability_grey,
)
from framework.recording_blueprint import blueprint
from framework.recording_views import VehicleWindow, object_wireframes, window_cells

GEO = GridGeometry(resolution_m=0.1, width=30, height=40, origin_x_m=0.0, origin_y_m=0.0)
POSE = Pose2D(1.02, 1.53, math.pi / 2)  # facing world +y
WINDOW = VehicleWindow(depth_m=3.0, half_width_m=1.0, resolution_m=0.1)
N_POSES = 2 * FLUSH_ROWS + 7  # crosses two flushes and leaves a remainder for close()


def _grid() -> OccupancyGrid:
    grid = OccupancyGrid(GEO)
    grid.observed[:, :] = True
    grid.observed[:, 19:] = False  # world x >= 1.9 m never observed
    grid.log_odds[:, :] = -1.0  # P = 0.27, grey 186 (P = 0.5 would be grey 128 = unknown)
    grid.log_odds[35, 10] = 3.0  # world (1.0-1.1, 3.5-3.6): 2 m ahead of POSE, just right
    grid.log_odds[20, 5] = -3.0  # world (0.5-0.6, 2.0-2.1): ~0.5 m ahead, ~0.5 m left
    return grid


def _labels() -> np.ndarray:
    lab = np.full(GEO.shape, EMPTY, np.uint8)
    lab[2:5, 2:6] = OCCUPIED  # a 0.4 x 0.3 m box
    lab[10:20, 10:20] = OCCUPIED  # a square ring with a hole
    lab[12:18, 12:18] = EMPTY
    return lab


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp("op") / "run.rrd"
    objects = find_objects(_labels(), GEO)
    with Recorder("gridfuse_test", path=path) as rec:
        for k in range(N_POSES):
            rec.set_time(20_000_000 * k)
            rec.set_step(k)
            rec.log_vehicle_pose(Pose2D(0.01 * k, -0.02 * k, 0.05 * k - 2.0))
            rec.log_vehicle_state(0.003 * k, math.radians(0.5 * k - 20.0))
        rec.log_map("global", _grid())
        rec.log_map(local_map_name("ir"), _grid())
        rec.log_map("robot_view", _grid())
        rec.log_local_map(_grid(), POSE, WINDOW)
        rec.log_map_objects("global", objects, 0.5)
        rec.send_blueprint()
    assert rec.write_error is None
    return path, objects


def test_map_paths_of_both_fusions() -> None:
    assert map_path("global") == "world/maps/global"
    assert map_path("robot_view", "probability") == "world/maps/robot_view/probability"
    assert map_path(local_map_name("ir")) == "world/maps/sensor/ir"
    assert map_path(local_map_name("ir.front"), "decision") == "world/maps/sensor/ir.front/decision"
    for bad in ("sensor", "a/b", "sensor.a/b", "sensor.", ""):
        with pytest.raises(ValueError):
            map_path(bad)


def test_maps_are_recorded_under_world_maps_sensor(recorded) -> None:
    path, _ = recorded
    paths = rb.entity_paths(path)
    for entity in ("global", "robot_view", "sensor/ir"):
        assert f"/world/maps/{entity}" in paths and f"/world/maps/{entity}/probability" in paths
    assert not [p for p in paths if "sensor." in p]
    ((_, buf),) = rb.component_rows(path, "world/maps/sensor/ir/probability", "Image:buffer")
    grey = np.array(buf[0], np.uint8).reshape(GEO.shape)
    np.testing.assert_array_equal(grey, probability_grey(_grid()))


def _reference_local_map(grid: OccupancyGrid, pose: Pose2D, window: VehicleWindow) -> np.ndarray:
    """One pixel at a time: the cell under each pixel centre of the vehicle-frame window."""
    grey = probability_grey(grid)
    rows, cols = window.shape
    out = np.full((rows, cols), UNKNOWN_GREY, np.uint8)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    for j in range(rows):
        for i in range(cols):
            xv = (i + 0.5) * window.resolution_m
            yv = -window.half_width_m + (j + 0.5) * window.resolution_m
            wx, wy = pose.x + c * xv - s * yv, pose.y + s * xv + c * yv
            ix, iy = math.floor(wx / GEO.resolution_m), math.floor(wy / GEO.resolution_m)
            if 0 <= ix < GEO.width and 0 <= iy < GEO.height:
                out[j, i] = grey[iy, ix]
    return out


def test_local_map_is_the_map_seen_from_the_vehicle(recorded) -> None:
    path, _ = recorded
    ((_, buf),) = rb.component_rows(path, "world/vehicle/local_map", "Image:buffer")
    image = np.array(buf[0], np.uint8).reshape(WINDOW.shape)
    assert WINDOW.shape == (20, 30)  # 2 m across (rows, growing to the left), 3 m ahead
    np.testing.assert_array_equal(image, _reference_local_map(_grid(), POSE, WINDOW))
    # the occupied cell 2 m ahead, 0.05 m to the right: row 9 (y in [-0.1, 0)), column 20
    assert list(zip(*np.nonzero(image < 50), strict=True)) == [(9, 20)]
    # the empty cell 0.47-0.57 m ahead, 0.42-0.52 m to the left: row 14, column 5
    assert list(zip(*np.nonzero(image > 200), strict=True)) == [(14, 5)]
    # world x >= 1.9 m is unobserved: more than 0.88 m to the right (row 0, y = -0.95 m);
    # world y >= 4.0 m is off the grid: more than 2.47 m ahead (columns 25.., x >= 2.55 m)
    unknown = image == UNKNOWN_GREY
    assert unknown[0].all() and unknown[:, 25:].all() and not unknown[1:, :25].any()
    place = "world/vehicle/local_map"
    np.testing.assert_allclose(
        rb.static_value(path, place, "Transform3D:translation"), [[0, -1, 0]]
    )
    np.testing.assert_allclose(rb.static_value(path, place, "Transform3D:scale"), [[0.1, 0.1, 1]])
    eye = rb.static_value(path, "world/vehicle/operator", "Transform3D:mat3x3")
    np.testing.assert_allclose(np.reshape(eye, (3, 3)), OPERATOR_FROM_VEHICLE)


def test_buffered_poses_keep_every_row_and_time(recorded) -> None:
    path, _ = recorded
    stamps = [20_000_000 * k for k in range(N_POSES)]
    assert rb.timeline_values(path, "world/vehicle") == stamps
    assert rb.timeline_values(path, "world/vehicle", "step") == list(range(N_POSES))
    moves = rb.component_rows(path, "world/vehicle", "Transform3D:translation")
    turns = rb.component_rows(path, "world/vehicle", "Transform3D:quaternion")
    for k, ((t, xyz), (_, q)) in enumerate(zip(moves, turns, strict=True)):
        assert t == stamps[k]
        np.testing.assert_allclose(xyz[0], [0.01 * k, -0.02 * k, 0.0], atol=1e-6)
        qx, qy, qz, qw = q[0]
        assert qx == qy == 0.0
        theta = 2.0 * math.atan2(qz, qw)
        assert math.remainder(theta - (0.05 * k - 2.0), 2 * math.pi) == pytest.approx(0, abs=1e-6)


def test_speed_and_steering_are_time_series_in_m_s_and_degrees(recorded) -> None:
    path, _ = recorded
    speed = rb.component_rows(path, "vehicle/speed_m_s", "Scalars:scalars")
    steer = rb.component_rows(path, "vehicle/steering_deg", "Scalars:scalars")
    assert [t for t, _ in speed] == [20_000_000 * k for k in range(N_POSES)]
    np.testing.assert_allclose([v[0] for _, v in speed], 0.003 * np.arange(N_POSES))
    np.testing.assert_allclose([v[0] for _, v in steer], 0.5 * np.arange(N_POSES) - 20.0)
    assert rb.timeline_values(path, "vehicle/steering_deg", "step") == list(range(N_POSES))
    names = rb.static_value(path, "vehicle/speed_m_s", "SeriesLines:names")
    assert names == ["speed (m/s)"]


def test_objects_outlines_and_wireframes(recorded) -> None:
    path, objects = recorded
    assert len(objects) == 2 and len(objects[1].holes_m) == 1
    entity = "world/maps/global/objects"
    ((_, centres),) = rb.component_rows(path, entity, "Points2D:positions")
    np.testing.assert_allclose(centres, [o.centre_m for o in objects], atol=1e-6)
    for key, want in (
        ("centre_x_m", [o.centre_m[0] for o in objects]),
        ("length_m", [o.size_m[0] for o in objects]),
        ("width_m", [o.size_m[1] for o in objects]),
    ):
        ((_, got),) = rb.component_rows(path, entity, key)
        np.testing.assert_allclose(got, want)
    assert objects[0].size_m == pytest.approx((0.4, 0.3))
    ((_, labels),) = rb.component_rows(path, entity, "Points2D:labels")
    assert labels[0] == "#0 0.40 x 0.30 m"
    ((_, outline),) = rb.component_rows(path, entity, "LineStrips2D:strips")
    rings = [objects[0].outline_m, objects[1].outline_m, objects[1].holes_m[0]]
    assert len(outline) == sum(len(r) for r in rings)  # one segment per edge
    ((_, frames),) = rb.component_rows(path, "world/maps/global/wireframes", "LineStrips3D:strips")
    frames = np.array(frames)
    assert frames.shape == (3 * len(outline), 2, 3)
    k = len(rings[0])  # the box: k bottom edges, k top edges, k verticals
    np.testing.assert_allclose(frames[:k, :, :2], np.array(outline[:k]), atol=1e-6)
    assert np.all(frames[:k, :, 2] == 0.0) and np.allclose(frames[k : 2 * k, :, 2], 0.5)
    np.testing.assert_allclose(frames[2 * k : 3 * k, 0, :2], rings[0], atol=1e-6)
    np.testing.assert_allclose(frames[2 * k : 3 * k, :, 2], [[0.0, 0.5]] * k, atol=1e-6)


@pytest.mark.parametrize("rasterizer", ["center_point", "exhaustive"])
def test_bulk_window_cells_equal_the_kernel_per_beam(rasterizer: str) -> None:
    geo = GridGeometry(0.1, 30, 20, origin_x_m=-1.0, origin_y_m=-0.5)
    rng = np.random.default_rng(1994)
    for _ in range(60):
        n = 30
        origins = rng.uniform([-1.5, -1.0], [2.5, 1.8], (n, 2))  # some off the grid
        angles = rng.uniform(-math.pi, math.pi, n)
        n_bins = rng.integers(1, 12, n)
        masses = rng.uniform(0.0, 1.0, (n, 12))
        starts = rng.uniform(0.0, 3.0, n)
        q = float(rng.choice([0.1, 0.05, 0.13]))
        cells, mass = window_cells(geo, origins, angles, starts, masses, n_bins, q, rasterizer)
        ref = [
            rasterize_beam(geo, origins[k], angles[k], starts[k], masses[k, : n_bins[k]], q,
                           rasterizer)
            for k in range(n)
        ]  # fmt: skip
        np.testing.assert_array_equal(cells, np.concatenate([c for c, _ in ref]))
        np.testing.assert_allclose(mass, np.concatenate([m for _, m in ref]), rtol=0, atol=1e-12)


def _views(container) -> list:
    if hasattr(container, "kind"):
        return [v for c in container.contents for v in _views(c)]
    return [container]


def test_blueprint_has_the_operator_views() -> None:
    names = ["global", "robot_view", local_map_name("ir")]
    views = {v.name: v for v in _views(blueprint(names, map_path).root_container)}
    operator = views["local map (vehicle frame, forward up)"]
    assert str(operator.origin) == "/world/vehicle/operator"
    assert str(views["speed (m/s)"].origin) == "/vehicle/speed_m_s"
    assert str(views["steering angle (deg)"].origin) == "/vehicle/steering_deg"
    assert {"robot_view", "sensor/ir"} <= set(views)
    world2d = views["global map"].contents
    assert "- /world/maps/sensor/ir/probability" in world2d
    assert "- /world/maps/global/probability" not in world2d
    world3d = views["world 3D (GridMap, objects)"].contents
    assert "- /world/maps/global/probability" in world3d
    assert not any("wireframes" in c for c in world3d)  # the wire frames are drawn in 3D


def test_wireframe_segments_are_the_extruded_prisms() -> None:
    objects = find_objects(_labels(), GEO)
    segments, owner = object_wireframes(objects, 0.7)

    def edges(strips: list[np.ndarray]) -> set[tuple]:
        out = set()
        for strip in strips:
            for a, b in zip(strip[:-1], strip[1:], strict=True):
                out.add(tuple(sorted((tuple(np.round(a, 9)), tuple(np.round(b, 9))))))
        return out

    for i, obj in enumerate(objects):
        want = set()
        for ring in (obj.outline_m, *obj.holes_m):
            want |= edges(extrude_wireframe(ring, 0.7))
        assert edges(list(segments[owner == i])) == want
