"""The hot-path constructors of framework.observations build exactly what the dataclasses'
own constructors build, and stay valid only while those classes have nothing else to run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from framework.geometry import Pose2D
from framework.observations import PoseObservation, make_pose, make_pose_observation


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
