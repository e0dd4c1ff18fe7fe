"""The hot-path constructors of framework.observations build exactly what the dataclasses'
own constructors build, and stay valid only while those classes have nothing else to run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from framework.geometry import Pose2D
from framework.observations import (
    PoseObservation,
    RangeObservation,
    make_pose,
    make_pose_observation,
)


def test_make_pose_is_pose2d() -> None:
    p = make_pose(1.5, -2.0, 0.25)
    assert type(p) is Pose2D and p == Pose2D(1.5, -2.0, 0.25)
    assert hash(p) == hash(Pose2D(1.5, -2.0, 0.25)) and repr(p) == repr(Pose2D(1.5, -2.0, 0.25))
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.x = 0.0  # type: ignore[misc]


def test_make_pose_observation_is_pose_observation() -> None:
    cov = np.eye(3)
    o = make_pose_observation(7, "odo", 1.0, 2.0, 3.0, cov)
    assert type(o) is PoseObservation
    assert o == PoseObservation(7, "odo", Pose2D(1.0, 2.0, 3.0), cov)
    assert o.covariance is cov and type(o.pose) is Pose2D
    assert make_pose_observation(7, "odo", 1.0, 2.0, 3.0, None).covariance is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.stamp_ns = 8  # type: ignore[misc]


def test_the_shortcut_sets_every_field_and_skips_nothing() -> None:
    """If a field or a __post_init__ is added to either class, the constructors above must
    be revisited (they set the slots directly)."""
    assert [f.name for f in dataclasses.fields(Pose2D)] == ["x", "y", "theta"]
    assert [f.name for f in dataclasses.fields(PoseObservation)] == [
        "stamp_ns",
        "source",
        "pose",
        "covariance",
    ]
    for cls in (Pose2D, PoseObservation):
        assert not hasattr(cls, "__post_init__")
        assert cls.__init__.__code__.co_filename == "<string>"  # made by dataclasses


def test_a_beam_whose_registration_overflows_is_dropped_not_fused():
    # finite in the sensor's frame, infinite in the world's (1.7e308 rotated by 0.5 rad): an
    # origin farther than MAX_BEAM_OFFSET_M from the vehicle is dropped before registration
    from framework.blackboard import DropCounter
    from framework.fusion.base import FusionConfig
    from framework.fusion.global_grid import update_with_view
    from framework.grid import GridGeometry, OccupancyGrid
    from framework.sensor_models import GaussianRangeModel

    obs = RangeObservation(0, "s", np.array([[1.7e308, 1.7e308], [0.0, 0.0]]), np.zeros(2),
                           np.ones(2), np.ones(2, bool))  # fmt: skip
    drops = DropCounter()
    grid = OccupancyGrid(GridGeometry(0.1, 41, 41, -2.05, -2.05))
    step = update_with_view(grid, GaussianRangeModel(0.05, 0.1), obs, Pose2D(0.0, 0.0, 0.5),
                            FusionConfig(), drops)  # fmt: skip
    assert step.beams == 1 and step.fused is not None and step.fused.tolist() == [False, True]
    assert drops.by_source() == {"s": {"invalid_geometry": 1}}
    assert step.cell_updates > 0
