"""PoseTrack: interpolation, coverage, the hold tolerance, rejection policy and bounds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.blackboard import DropCounter
from framework.geometry import Pose2D, interpolate_pose, wrap_angle
from framework.pose_track import PoseTrack, PoseUnavailable

MS = 1_000_000


def angle_diff(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


def random_pose(rng: np.random.Generator, half_width_m: float) -> Pose2D:
    x, y = rng.uniform(-half_width_m, half_width_m, 2).tolist()
    return Pose2D(x, y, float(rng.uniform(-math.pi, math.pi)))


def make_track(n: int = 5, **kw: Any) -> PoseTrack:
    track = PoseTrack(**kw)
    for i in range(n):
        assert track.add(i * 100 * MS, Pose2D(float(i), 2.0 * i, 0.3 * i))
    return track


def test_exact_at_samples() -> None:
    rng = np.random.default_rng(1)
    track = PoseTrack()
    poses = [random_pose(rng, 5.0) for _ in range(20)]
    for i, p in enumerate(poses):
        track.add(1_000 + i * 37 * MS, p)
    for i, p in enumerate(poses):
        assert track.at(1_000 + i * 37 * MS) == p


def test_midpoint_between_two_poses() -> None:
    track = PoseTrack()
    track.add(0, Pose2D(0.0, 0.0, 0.0))
    track.add(2 * MS, Pose2D(2.0, -4.0, 1.0))
    mid = track.at(MS)
    assert mid.x == pytest.approx(1.0)
    assert mid.y == pytest.approx(-2.0)
    assert mid.theta == pytest.approx(0.5)
    quarter = track.at(MS // 2)
    assert (quarter.x, quarter.y, quarter.theta) == pytest.approx((0.5, -1.0, 0.25))


def test_heading_interpolates_across_the_pi_wrap() -> None:
    track = PoseTrack()
    track.add(0, Pose2D(0.0, 0.0, math.radians(170)))
    track.add(10, Pose2D(0.0, 0.0, math.radians(-170)))
    mid = track.at(5)
    assert angle_diff(mid.theta, math.pi) < 1e-12  # through 180 deg, not through 0
    assert -math.pi <= mid.theta < math.pi
    assert angle_diff(track.at(1).theta, math.radians(172)) < 1e-12
    assert angle_diff(track.at(9).theta, math.radians(-172)) < 1e-12
    many = track.at_many(np.array([1, 5, 9]))
    for th, want in zip(many[:, 2], (172.0, 180.0, -172.0), strict=True):
        assert angle_diff(th, math.radians(want)) < 1e-12


def test_unavailable_outside_the_track_names_stamp_and_interval() -> None:
    track = make_track(3)  # covers [0, 200 ms]
    with pytest.raises(PoseUnavailable, match=r"200000001 ns.*\[0, 200000000\]") as err:
        track.at(200 * MS + 1)
    assert isinstance(err.value, LookupError)
    assert err.value.stamp_ns == 200 * MS + 1 and err.value.interval == (0, 200 * MS)
    with pytest.raises(PoseUnavailable, match=r"-1 ns"):
        track.at(-1)
    with pytest.raises(PoseUnavailable, match="empty"):
        PoseTrack().at(0)
    with pytest.raises(PoseUnavailable, match=r"300000000 ns"):
        track.at_many(np.array([0, 300 * MS, 400 * MS]))
    assert not track.covers(-1) and not track.covers(200 * MS + 1) and track.covers(150 * MS)
    assert not PoseTrack().covers(0)


def test_single_sample_only_its_stamp() -> None:
    track = PoseTrack()
    track.add(50, Pose2D(1.0, 2.0, 3.0))
    assert track.at(50) == Pose2D(1.0, 2.0, 3.0)
    assert track.first_stamp == track.last_stamp == 50
    for s in (49, 51):
        with pytest.raises(PoseUnavailable):
            track.at(s)


def test_max_extrapolation_holds_the_end_poses() -> None:
    track = PoseTrack(max_extrapolation_ns=10 * MS)
    track.add(100 * MS, Pose2D(1.0, 1.0, 0.1), np.eye(3))
    assert track.at(110 * MS) == Pose2D(1.0, 1.0, 0.1)  # single sample, held both ways
    assert track.at(90 * MS) == Pose2D(1.0, 1.0, 0.1)
    track.add(200 * MS, Pose2D(3.0, 1.0, 0.2), 3 * np.eye(3))
    assert track.at(210 * MS) == Pose2D(3.0, 1.0, 0.2)
    assert track.at(90 * MS) == Pose2D(1.0, 1.0, 0.1)
    np.testing.assert_array_equal(track.covariance_at(205 * MS), 3 * np.eye(3))
    np.testing.assert_array_equal(
        track.at_many(np.array([90 * MS, 210 * MS])), [[1.0, 1.0, 0.1], [3.0, 1.0, 0.2]]
    )
    assert track.covers(210 * MS) and not track.covers(210 * MS + 1)
    with pytest.raises(PoseUnavailable, match="max_extrapolation_ns=10000000"):
        track.at(210 * MS + 1)
    with pytest.raises(PoseUnavailable):
        track.at(90 * MS - 1)


def test_out_of_order_and_duplicate_adds_are_rejected_and_counted() -> None:
    drops = DropCounter()
    track = PoseTrack(drops=drops, source="odometry")
    assert track.add(10, Pose2D(0.0, 0.0, 0.0))
    assert track.add(20, Pose2D(1.0, 0.0, 0.0))
    assert not track.add(20, Pose2D(9.0, 9.0, 0.0))
    assert not track.add(15, Pose2D(9.0, 9.0, 0.0))
    assert not track.add(5, Pose2D(9.0, 9.0, 0.0))
    assert track.rejected == {"duplicate": 1, "out_of_order": 2}
    assert drops.by_source() == {"odometry": {"duplicate": 1, "out_of_order": 2}}
    assert len(track) == 2 and track.at(15) == Pose2D(0.5, 0.0, 0.0)


def test_covariance_interpolation() -> None:
    track = PoseTrack()
    track.add(0, Pose2D(0.0, 0.0, 0.0), np.eye(3))
    track.add(10, Pose2D(1.0, 0.0, 0.0), 3 * np.eye(3))
    track.add(20, Pose2D(2.0, 0.0, 0.0))
    cov = track.covariance_at(5)
    assert cov is not None
    np.testing.assert_allclose(cov, 2 * np.eye(3))
    np.testing.assert_array_equal(track.covariance_at(10), 3 * np.eye(3))
    assert track.covariance_at(15) is None  # one side has no covariance
    assert make_track(2).covariance_at(50 * MS) is None
    with pytest.raises(ValueError, match="3x3"):
        track.add(30, Pose2D(0.0, 0.0, 0.0), np.eye(2))


def test_bounded_size_drops_the_oldest() -> None:
    track = PoseTrack(max_samples=3)
    for i in range(10):
        assert track.add(i, Pose2D(float(i), 0.0, 0.0))
        assert len(track) == min(i + 1, 3)
    assert track.evicted == 7
    assert (track.first_stamp, track.last_stamp) == (7, 9)
    assert track.at(8) == Pose2D(8.0, 0.0, 0.0)
    with pytest.raises(PoseUnavailable, match=r"\[7, 9\]"):
        track.at(6)


def test_long_run_beyond_capacity_stays_consistent() -> None:
    track = PoseTrack(max_samples=1500)
    for i in range(5000):
        track.add(i * 10, Pose2D(float(i), -float(i), 0.0))
    assert len(track) == 1500 and track.evicted == 3500
    assert track.first_stamp == 3500 * 10
    assert track.at(4321 * 10 + 5) == Pose2D(4321.5, -4321.5, 0.0)


def test_empty_track() -> None:
    track = PoseTrack()
    assert len(track) == 0 and track.first_stamp is None and track.last_stamp is None
    assert track.at_many(np.array([], dtype=np.int64)).shape == (0, 3)
    with pytest.raises(PoseUnavailable, match="empty"):
        track.at_many(np.array([0]))


def test_at_many_rejects_float_stamps() -> None:
    with pytest.raises(TypeError, match="integer"):
        make_track().at_many(np.array([1.5]))


def test_at_many_equals_at_seeded() -> None:
    rng = np.random.default_rng(7)
    track = PoseTrack()
    stamps = np.cumsum(rng.integers(1, 50 * MS, 200))
    for s in stamps:
        pose = random_pose(rng, 10.0)
        track.add(int(s), pose)
    query = np.concatenate([rng.integers(stamps[0], stamps[-1] + 1, 2000), stamps[::7]])
    got = track.at_many(query)
    for q, row in zip(query, got, strict=True):
        p = track.at(int(q))
        assert row[0] == pytest.approx(p.x, abs=1e-12)
        assert row[1] == pytest.approx(p.y, abs=1e-12)
        assert angle_diff(row[2], p.theta) < 1e-12


@settings(max_examples=60, deadline=None)
@given(
    gaps=st.lists(st.integers(1, 10**9), min_size=1, max_size=30),
    thetas=st.lists(st.floats(-math.pi, math.pi, exclude_max=True), min_size=30, max_size=30),
    fracs=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20),
)
def test_at_many_equals_at_hypothesis(
    gaps: list[int], thetas: list[float], fracs: list[float]
) -> None:
    track = PoseTrack(max_extrapolation_ns=3)
    stamps = np.cumsum([0, *gaps])
    for i, s in enumerate(stamps):
        track.add(int(s), Pose2D(float(i), 0.5 * i, thetas[i % len(thetas)]))
    lo, hi = int(stamps[0]) - 3, int(stamps[-1]) + 3
    query = np.array([lo + int(f * (hi - lo)) for f in fracs], dtype=np.int64)
    got = track.at_many(query)
    for q, row in zip(query, got, strict=True):
        p = track.at(int(q))
        assert row[:2] == pytest.approx([p.x, p.y], abs=1e-9)
        assert angle_diff(row[2], p.theta) < 1e-12


def test_at_and_covariance_at_are_the_reference_interpolation_seeded() -> None:
    """Bit for bit: ``at`` is :func:`interpolate_pose` of the bracketing samples and
    ``covariance_at`` is ``(1 - w) ca + w cb``, at random stamps, at the samples, held ends."""
    rng = np.random.default_rng(5)
    track = PoseTrack(max_extrapolation_ns=7 * MS)
    stamps = np.cumsum(rng.integers(1, 30 * MS, 300))
    poses, covs = [], []
    for s in stamps:
        poses.append(random_pose(rng, 20.0))
        m = rng.normal(size=(3, 3))
        covs.append(m @ m.T)
        track.add(int(s), poses[-1], covs[-1])
    lo, hi = int(stamps[0]) - 7 * MS, int(stamps[-1]) + 7 * MS
    for q in [*rng.integers(lo, hi + 1, 3000).tolist(), *stamps[::5].tolist(), lo, hi]:
        k = int(np.searchsorted(stamps, q))
        if k < len(stamps) and stamps[k] == q or k in (0, len(stamps)):
            i = min(k, len(stamps) - 1)
            want, want_cov = poses[i], covs[i]
        else:
            w = (q - int(stamps[k - 1])) / int(stamps[k] - stamps[k - 1])
            want = interpolate_pose(poses[k - 1], poses[k], w)
            want_cov = (1.0 - w) * covs[k - 1] + w * covs[k]
        for _ in range(2):  # the second call is answered from the remembered lookup
            assert track.at(q) == want
            got = track.covariance_at(q)
            assert got is not None and np.array_equal(got, want_cov)
        assert not np.shares_memory(got, track.covariance_at(q))


def test_a_new_sample_renews_the_lookup_of_a_held_stamp() -> None:
    """A stamp past the last sample is held; once a later sample arrives it interpolates."""
    track = PoseTrack(max_extrapolation_ns=20)
    track.add(0, Pose2D(0.0, 0.0, 0.0), np.eye(3))
    track.add(100, Pose2D(1.0, 0.0, 0.0), np.eye(3))
    assert track.at(110) == Pose2D(1.0, 0.0, 0.0)
    np.testing.assert_array_equal(track.covariance_at(110), np.eye(3))
    track.add(200, Pose2D(2.0, 0.0, 0.0), 3 * np.eye(3))
    assert track.at(110) == Pose2D(1.1, 0.0, 0.0)
    np.testing.assert_allclose(track.covariance_at(110), 1.2 * np.eye(3), rtol=1e-15)


def test_add_checks_the_covariance_like_numpy() -> None:
    """Non-finite entries anywhere, other dtypes and layouts, nested lists."""
    track = PoseTrack()
    for i in range(9):
        bad = np.eye(3)
        bad.flat[i] = np.inf if i % 2 else np.nan
        with pytest.raises(ValueError, match="finite 3x3"):
            track.add(i, Pose2D(0.0, 0.0, 0.0), bad)
    assert len(track) == 0
    assert track.add(1, Pose2D(0.0, 0.0, 0.0), np.eye(3, dtype=np.float32))
    assert track.add(2, Pose2D(0.0, 0.0, 0.0), np.asfortranarray(2 * np.eye(3)))
    assert track.add(3, Pose2D(0.0, 0.0, 0.0), [[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])  # type: ignore[arg-type]
    assert track.add(4, Pose2D(1e308, 1e308, 0.0), np.full((3, 3), 1e308))  # finite, huge
    with pytest.raises(ValueError, match="not finite"):
        track.add(5, Pose2D(np.nan, 0.0, 0.0))
    np.testing.assert_array_equal(track.covariance_at(2), 2 * np.eye(3))
