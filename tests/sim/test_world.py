"""World YAML models, conversion to primitives, containment and outlines."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pydantic
import pytest
import yaml

from framework.sim import Annulus, Polygon, World, WorldConfig, load_world

REPO = Path(__file__).resolve().parents[2]
CYLINDER = REPO / "pipelines" / "worlds" / "cylinder.yaml"

EXAMPLE = """
name: example
description: "one of each kind"
bounds_m: [-4.0, -4.0, 4.0, 4.0]
obstacles:
  - kind: circle
    center_m: [0.0, 0.0]
    radius_m: 1.0
    thickness_m: 0.05
  - kind: circle
    center_m: [-2.5, 2.5]
    radius_m: 0.4
  - kind: box
    center_m: [2.0, 1.0]
    size_m: [0.5, 0.3]
    angle_deg: 30
  - kind: polygon
    vertices_m: [[-3, -3], [-2, -3], [-2, -2], [-2.5, -2.6], [-3, -2]]
  - kind: wall
    points_m: [[1.5, -3.5], [3.5, -3.5], [3.5, -1.5]]
    thickness_m: 0.1
"""


def example_world() -> World:
    return World.from_config(WorldConfig.model_validate(yaml.safe_load(EXAMPLE)))


def validate(text: str) -> WorldConfig:
    return WorldConfig.model_validate(yaml.safe_load(text))


def with_obstacle(obstacle: str) -> str:
    return f"name: t\nbounds_m: [-1, -1, 1, 1]\nobstacles:\n  - {obstacle}\n"


def test_cylinder_world_file():
    cfg = validate(CYLINDER.read_text())
    world = World.from_config(cfg)
    assert world.name == "cylinder" and world.bounds_m == (-3.0, -3.0, 3.0, 3.0)
    assert len(world.circles) == 1 and not world.polygons
    c = world.circles[0]
    assert (c.center, c.r_in, c.r_out) == ((0.0, 0.0), 1.0, 1.05)


def test_conversion_to_primitives():
    w = example_world()
    assert [(c.r_in, c.r_out) for c in w.circles] == [(1.0, 1.05), (0.0, 0.4)]
    assert len(w.polygons) == 1 + 1 + 2  # box, polygon, two wall segments
    box = w.polygons[0].vertices
    np.testing.assert_allclose(box.mean(axis=0), [2.0, 1.0], atol=1e-12)
    a = math.radians(30)
    np.testing.assert_allclose(box[1] - box[0], [0.5 * math.cos(a), 0.5 * math.sin(a)], atol=1e-12)
    assert w.segments.shape == (4 + 5 + 4 + 4, 4)


@pytest.mark.parametrize(
    "obstacle, message",
    [
        ("{kind: circle, center_m: [0, 0], radius_m: 0}", "greater than 0"),
        ("{kind: circle, center_m: [0, 0], radius_m: -1}", "greater than 0"),
        ("{kind: circle, center_m: [0, 0], radius_m: 1, thickness_m: 0}", "greater than 0"),
        ("{kind: circle, center_m: [0, 0], radius_m: .nan}", "finite"),
        ("{kind: circle, center_m: [.inf, 0], radius_m: 1}", "finite"),
        ("{kind: circle, center_m: [0, 0], radius_m: 1, colour: red}", "Extra inputs"),
        ("{kind: cylinder, center_m: [0, 0], radius_m: 1}", "does not match any of the expected"),
        ("{center_m: [0, 0], radius_m: 1}", "Unable to extract tag"),
        ("{kind: box, center_m: [0, 0], size_m: [0.5, 0]}", "greater than 0"),
        ("{kind: box, center_m: [0, 0], size_m: [0.5]}", "size_m"),
        ("{kind: polygon, vertices_m: [[0, 0], [1, 0]]}", "at least 3"),
        ("{kind: polygon, vertices_m: [[0, 0], [1, 1], [2, 2]]}", "degenerate"),
        ("{kind: polygon, vertices_m: [[0, 0], [1, 0], [1, 0], [0, 1]]}", "repeated"),
        ("{kind: polygon, vertices_m: [[0, 0], [1, 1], [1, 0], [0, 1]]}", "not simple"),
        ("{kind: polygon, vertices_m: [[0, 0], [2, 0], [2, 1], [1, 0], [0, 1]]}", "not simple"),
        ("{kind: wall, points_m: [[0, 0]], thickness_m: 0.1}", "at least 2"),
        ("{kind: wall, points_m: [[0, 0], [0, 0]], thickness_m: 0.1}", "zero-length"),
        ("{kind: wall, points_m: [[0, 0], [1, 0]], thickness_m: -0.1}", "greater than 0"),
    ],
)
def test_invalid_obstacles_raise(obstacle, message):
    with pytest.raises(pydantic.ValidationError, match=message):
        validate(with_obstacle(obstacle))


@pytest.mark.parametrize(
    "text",
    [
        "name: t\nbounds_m: [1, -1, -1, 1]\n",
        "name: t\nbounds_m: [-1, 1, 1, 1]\n",
        "name: t\nbounds_m: [-1, -1, 1]\n",
        "name: ''\nbounds_m: [-1, -1, 1, 1]\n",
        "bounds_m: [-1, -1, 1, 1]\n",
        "name: t\nbounds_m: [-1, -1, 1, 1]\nsize: 3\n",
    ],
)
def test_invalid_world_raises(text):
    with pytest.raises(pydantic.ValidationError):
        validate(text)


def test_closed_polygon_ring_is_accepted():
    cfg = validate(with_obstacle("{kind: polygon, vertices_m: [[0, 0], [1, 0], [0, 1], [0, 0]]}"))
    assert len(cfg.obstacles[0].vertices_m) == 3


def test_every_field_has_a_description():
    from framework.sim import world as world_module

    models = [WorldConfig, world_module.CircleObstacle, world_module.BoxObstacle]
    models += [world_module.PolygonObstacle, world_module.WallObstacle]
    for model in models:
        assert model.model_config["extra"] == "forbid"
        for name, field in model.model_fields.items():
            assert field.description, f"{model.__name__}.{name}"


def test_contains_matches_analytic():
    w = example_world()
    rng = np.random.default_rng(7)
    pts = rng.uniform(-4, 4, (200_000, 2))
    x, y = pts[:, 0], pts[:, 1]
    r0 = np.hypot(x, y)
    annulus = (r0 >= 1.0) & (r0 <= 1.05)
    disc = np.hypot(x + 2.5, y - 2.5) <= 0.4
    a = math.radians(30)
    u = (x - 2.0) * math.cos(a) + (y - 1.0) * math.sin(a)
    v = -(x - 2.0) * math.sin(a) + (y - 1.0) * math.cos(a)
    box = (np.abs(u) <= 0.25) & (np.abs(v) <= 0.15)
    # the pentagon with a notch: a square minus the triangle (-3,-2), (-2.5,-2.6), (-2,-2)
    square = (x >= -3) & (x <= -2) & (y >= -3) & (y <= -2)
    notch_left = (y - -2.6) > (x - -2.5) * (-2 - -2.6) / (-3 - -2.5)
    notch_right = (y - -2.6) > (x - -2.5) * (-2 - -2.6) / (-2 - -2.5)
    polygon = square & ~(notch_left & notch_right)
    # the walls, with the outer corner closed by the joint extension
    wall = ((x >= 1.5) & (x <= 3.55) & (np.abs(y + 3.5) <= 0.05)) | (
        (y >= -3.55) & (y <= -1.5) & (np.abs(x - 3.5) <= 0.05)
    )
    want = annulus | disc | box | polygon | wall
    got = w.contains(pts)
    assert np.count_nonzero(got != want) == 0
    assert w.contains(np.array([3.54, -3.54])).tolist() == [True]  # closed wall corner
    assert w.contains(np.empty((0, 2))).shape == (0,)


def test_overlapping_polygons_stay_solid():
    sq = np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    w = World("o", (-1, -1, 3, 3), [], [Polygon(sq), Polygon(sq + 0.5)])
    assert w.contains(
        np.array([(0.75, 0.75), (0.25, 0.25), (1.25, 1.25), (1.25, 0.25)])
    ).tolist() == [
        True,
        True,
        True,
        False,
    ]


def test_outlines():
    w = example_world()
    lines = w.outlines()
    assert len(lines) == 2 + 1 + 4  # annulus rims, disc, polygons
    for line in lines:
        assert line.ndim == 2 and line.shape[1] == 2
        np.testing.assert_array_equal(line[0], line[-1])
    np.testing.assert_allclose(np.hypot(*lines[0].T), 1.05)
    np.testing.assert_allclose(np.hypot(*lines[1].T), 1.0)
    assert len(lines[0]) == 73


def test_primitives_bbox():
    assert Annulus((1.0, 2.0), 0.5, 1.0).bbox == (0.0, 1.0, 2.0, 3.0)
    p = Polygon(np.array([(0.0, 1.0), (2.0, -1.0), (1.0, 3.0)]))
    assert p.bbox == (0.0, -1.0, 2.0, 3.0)


def test_load_world_file():
    world = load_world(CYLINDER)
    assert world.name == "cylinder" and world.circles[0].r_out == pytest.approx(1.05)


def test_load_world_error_names_file_and_line(tmp_path):
    from framework.config.errors import ConfigError

    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: bad\nbounds_m: [-1, -1, 1, 1]\nobstacles:\n"
        "  - kind: circle\n    center_m: [0, 0]\n    radius_m: -1\n"
    )
    with pytest.raises(ConfigError, match=r"bad\.yaml:6"):
        load_world(bad)
    bad.write_text("name: bad\nbounds_m: [-1, -1, 1, 1]\nobstacles:\n  - kind: tree\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:4"):
        load_world(bad)
