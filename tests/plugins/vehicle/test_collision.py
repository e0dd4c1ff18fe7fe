"""The footprint contact test: the broad phase never changes the exact answer."""

from __future__ import annotations

import math

import numpy as np

from framework.geometry import Pose2D
from framework.sim.world import load_world
from plugins.vehicle.collision import FootprintContact
from tests.conftest import PIPELINES

RECT = (-0.25, 1.05, -0.36, 0.36)  # metres, vehicle frame: a 1.30 x 0.72 footprint


def _exact(contact: FootprintContact, pose: Pose2D) -> str | None:
    """Every obstacle through the exact test (no broad phase)."""
    every_circle = list(range(len(contact.world.circles)))
    every_polygon = list(range(len(contact.world.polygons)))
    return contact._circle(pose, every_circle) or contact._polygon(pose, every_polygon)


def test_broad_phase_gives_the_exact_answer_in_the_room():
    world = load_world(PIPELINES / "worlds" / "room.yaml")
    contact = FootprintContact(world, RECT)
    assert math.isclose(contact.reach_m, math.hypot(1.05, 0.36))
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(3000):
        x, y = rng.uniform(8.5, 16.5), rng.uniform(6.5, 13.5)
        pose = Pose2D(x, y, rng.uniform(-math.pi, math.pi))
        got = contact(pose)
        assert got == _exact(contact, pose)
        hits += got is not None
    assert 300 < hits < 2700  # both answers were exercised


def test_inside_a_hollow_cylinder_nothing_is_touched_until_the_ring():
    world = load_world(PIPELINES / "worlds" / "cylinder.yaml")
    contact = FootprintContact(world, (-0.2, 0.2, -0.2, 0.2))
    ring = world.circles[0]
    c = ring.center
    assert contact(Pose2D(c[0], c[1], 0.3)) is None
    edge = ring.r_in - 0.1  # the corner at 0.28 m from the pose crosses r_in
    pose = Pose2D(c[0] + edge, c[1], 0.0)
    assert contact(pose) == _exact(contact, pose)
    assert contact(pose) is not None
