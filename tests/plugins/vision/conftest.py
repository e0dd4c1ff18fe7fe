"""Shared fixtures of the vision tests: the room world and the default rig."""

from __future__ import annotations

import pytest

from framework.sim.world import World, load_world
from plugins.vision.camera import CameraModel
from plugins.vision.projector import LightPlaneProjector
from plugins.vision.rig import RigConfig
from tests.conftest import PIPELINES


@pytest.fixture(scope="session")
def room_world() -> World:
    return load_world(PIPELINES / "worlds" / "room.yaml")


@pytest.fixture(scope="session")
def rig() -> tuple[CameraModel, LightPlaneProjector]:
    return RigConfig().build()
