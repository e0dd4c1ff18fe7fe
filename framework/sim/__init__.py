"""Simulation (DESIGN "Simulation"): worlds from YAML, an exact ray caster, ground truth."""

from framework.sim.ground_truth import cell_sample_offsets, free_space_raster, ground_truth_raster
from framework.sim.raycast import cast_rays, points_inside
from framework.sim.world import (
    Annulus,
    BoxObstacle,
    CircleObstacle,
    Obstacle,
    Polygon,
    PolygonObstacle,
    WallObstacle,
    World,
    WorldConfig,
    load_world,
)

__all__ = [
    "Annulus",
    "BoxObstacle",
    "CircleObstacle",
    "Obstacle",
    "Polygon",
    "PolygonObstacle",
    "WallObstacle",
    "World",
    "WorldConfig",
    "cast_rays",
    "cell_sample_offsets",
    "free_space_raster",
    "ground_truth_raster",
    "load_world",
    "points_inside",
]
