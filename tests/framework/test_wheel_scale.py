"""``fusion.wheel_scale`` (framework/fusion/wheel_scale.py): the candidates' trajectories, the
conflict ledger's kernel against a brute-force sum, the choice of the least-conflict
candidate, the stacked maps against one plain global grid, and the scale error recovered
on a synthetic rectangular room from views that carry no ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from framework.blackboard import DropCounter
from framework.fusion.base import WheelScaleConfig
from framework.fusion.global_grid import GlobalGridConfig, GlobalGridFusion
from framework.fusion.opinion_pool import OpinionPoolConfig
from framework.fusion.wheel_scale import ScaledDeadReckoning, WheelScaleFusion, least_conflict
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels._evidence import flush_evidence
from framework.observations import RangeObservation
from framework.sensor_models import GaussianRangeModel

GEO = GridGeometry(0.1, 80, 70)  # 8 x 7 m
MODELS = {"r": GaussianRangeModel(0.05, 0.1)}
ROOM = (1.0, 1.0, 7.0, 6.0)  # x0, y0, x1, y1 of the walls' inner faces, metres


def _factory():
    return lambda: OccupancyGrid(GEO)


def _config(**fusion) -> GlobalGridConfig:
    return GlobalGridConfig(kind="global_grid", wheel_scale={}, **fusion)


# -- the candidates -----------------------------------------------------------------------------


def test_candidates_are_symmetric_about_zero_and_validated():
    errors = WheelScaleConfig().errors()
    assert len(errors) == 13 and errors[6] == 0.0
    assert np.allclose(errors, -errors[::-1]) and np.allclose(np.diff(errors), 0.0025)
    assert len(WheelScaleConfig(span=0.02, step=0.005).errors()) == 9
    with pytest.raises(ValidationError, match="larger than span"):
        WheelScaleConfig(span=0.01, step=0.02)
    for step in (0.0001, 1e-13, 1e-310):  # refused before anything is built
        with pytest.raises(ValidationError, match="more than 201 candidates"):
            WheelScaleConfig(span=0.2, step=step)


def _compose(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([p[0] + c * d[0] - s * d[1], p[1] + s * d[0] + c * d[1], p[2] + d[2]])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_each_candidate_undoes_its_own_scale_error_exactly():
    # an odometry track built from true increments scaled by 1 + e (headings wrapped to
    # [-pi, pi) as odometry reports them): candidate e recovers the true track, and the
    # zero candidate returns the odometry poses themselves
    rng = np.random.default_rng(3)
    errors = np.array([-0.01, 0.0, 0.008])
    true = [np.array([2.0, 3.0, 3.0])]
    for _ in range(300):
        d = np.array([rng.uniform(0, 0.1), rng.normal(0, 0.003), rng.normal(0.05, 0.05)])
        true.append(_compose(true[-1], d))
    for k, e in enumerate(errors):
        odo = [true[0]]
        for a, b in zip(true, true[1:], strict=False):
            c, s = math.cos(a[2]), math.sin(a[2])
            dx, dy = b[0] - a[0], b[1] - a[1]
            inc = np.array([c * dx + s * dy, -s * dx + c * dy, b[2] - a[2]]) * (1 + e)
            odo.append(_compose(odo[-1], inc))
        track = ScaledDeadReckoning(errors)
        for t, o in zip(true, odo, strict=True):
            got = track.advance(Pose2D(float(o[0]), float(o[1]), _wrap(float(o[2]))))
            assert np.allclose(got[k, :2], t[:2], atol=1e-9)
            assert abs(_wrap(got[k, 2] - t[2])) < 1e-9
            assert np.allclose(got[1, :2], o[:2], atol=1e-9)
            assert abs(_wrap(got[1, 2] - o[2])) < 1e-9


# -- the conflict ledger --------------------------------------------------------------------------


def test_flush_evidence_matches_a_brute_force_sum_and_zeroes_the_box():
    rng = np.random.default_rng(5)
    k, h, pad, w = 3, 6, 4, 7
    band = h + pad
    positive = rng.uniform(0, 2, (k * band, w)).astype(np.float32)
    negative = rng.uniform(0, 2, (k * band, w)).astype(np.float32)
    conflict = np.array([1.0, 2.0, 3.0])
    scratch = np.zeros((k * band, w), np.float32)
    y0, y1, x0, x1 = -3, h + 2, 1, 6
    for i in range(k):
        rows = slice(max(i * band + y0, 0), i * band + y1)
        scratch[rows, x0:x1] = rng.normal(0, 1, scratch[rows, x0:x1].shape)
    scratch[0, 0] = 9.0  # outside the box: left alone
    scratch[rng.uniform(size=scratch.shape) < 0.2] = 0.0
    p, n, s = positive.copy(), negative.copy(), scratch.copy()
    want = conflict.copy()
    for i in range(k):
        real = slice(i * band, i * band + h)
        d = s[real, x0:x1]
        before = np.minimum(p[real, x0:x1], n[real, x0:x1]).astype(np.float64).sum()
        p[real, x0:x1] += np.maximum(d, 0)
        n[real, x0:x1] -= np.minimum(d, 0)
        want[i] += np.minimum(p[real, x0:x1], n[real, x0:x1]).astype(np.float64).sum() - before
    flush_evidence(scratch, positive, negative, conflict, band, h, y0, y1, x0, x1)
    assert np.allclose(conflict, want, rtol=0, atol=1e-4)
    assert np.array_equal(positive, p) and np.array_equal(negative, n)
    expect = s.copy()
    for i in range(k):
        expect[max(i * band + y0, 0) : i * band + y1, x0:x1] = 0.0
    assert np.array_equal(scratch, expect) and scratch[0, 0] == 9.0


def test_least_conflict_prefers_zero_on_ties_and_follows_the_parabola():
    errors = WheelScaleConfig().errors()  # -1.5 % .. 1.5 % by 0.25 %
    assert least_conflict(errors, np.zeros(13)) == (6, 0.0)
    # a parabola with its vertex at +0.6 %, plus a little noise: candidate +0.5 % (index 8)
    rng = np.random.default_rng(1)
    conflict = 1e6 * (errors - 0.006) ** 2 + rng.normal(0, 0.5, 13)
    k, estimate = least_conflict(errors, conflict)
    assert k == 8 and abs(estimate - 0.006) < 0.0005
    # a minimum at the end of the span: the raw minimum, no parabola
    assert least_conflict(errors, -errors) == (12, 0.015)
    # no upward curvature around the minimum (a flat floor with one dip): the raw minimum
    flat = np.ones(13)
    flat[3] = 0.0
    assert least_conflict(errors, flat)[0] == 3


# -- the stacked maps ----------------------------------------------------------------------------


def _views(
    seed: int, n: int, beams: int = 8, far: float = 3.0
) -> list[tuple[RangeObservation, Pose2D]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        pose = Pose2D(*rng.uniform(1.5, 5.5, 2), rng.uniform(-math.pi, math.pi))
        obs = RangeObservation(
            i * 100_000_000,
            "r",
            origins_m=rng.uniform(-0.2, 0.2, (beams, 2)),
            angles_rad=rng.uniform(-math.pi, math.pi, beams),
            ranges_m=rng.uniform(0.2, far, beams),
            valid=rng.uniform(size=beams) < 0.85,
        )
        out.append((obs, pose))
    return out


def _against_plain(
    views, **fusion
) -> tuple[WheelScaleFusion, list[GlobalGridFusion], DropCounter, DropCounter]:
    drops = DropCounter()
    ws = WheelScaleFusion(_config(**fusion), _factory(), MODELS, drops)
    tracks = ScaledDeadReckoning(ws.errors)
    plain = [
        GlobalGridFusion(
            GlobalGridConfig(kind="global_grid", **fusion), _factory(), MODELS, DropCounter()
        )
        for _ in ws.errors
    ]
    plain_drops = DropCounter()
    for obs, pose in views:
        ws.integrate(obs, pose)
        poses = tracks.advance(pose)
        for k, fusion_k in enumerate(plain):
            fusion_k.drops = plain_drops if k == 0 else DropCounter()
            fusion_k.integrate(obs, Pose2D(*(float(v) for v in poses[k])))
    return ws, plain, drops, plain_drops


@pytest.mark.parametrize("rule", ["bayes", "thesis"])
def test_every_candidate_map_is_a_plain_global_grid_on_its_own_track(rule):
    # candidate k's map equals a global_grid fed the same views at candidate k's poses: views
    # in the middle go through the stacked bands, views near the top and bottom edges (and
    # the long beams leave the map there) candidate by candidate, clipped as a plain grid is
    views = _views(7, 30, far=1.0) + _views(8, 30, far=6.0)
    ws, plain, drops, plain_drops = _against_plain(views, rule=rule)
    assert ws.stacked_views > 5 and ws.views_one_by_one > 5
    for k, fusion in enumerate(plain):
        assert np.array_equal(ws.grids[k].observed, fusion.global_map.observed)
        assert np.allclose(ws.grids[k].log_odds, fusion.global_map.log_odds, atol=1e-5)
    assert ws.global_map is ws.grids[ws.chosen]
    assert drops.by_reason() == plain_drops.by_reason() and drops.total > 0  # counted once


def test_candidate_maps_follow_the_free_only_limit_as_a_plain_grid_does():
    # fusion.occupied_max_range_m: the stacked and the one-by-one paths fuse the far
    # readings as free space only, as a plain global grid does
    views = _views(7, 30, far=1.0) + _views(8, 30, far=6.0)
    ws, plain, _, _ = _against_plain(views, occupied_max_range_m={"r": 1.5})
    assert ws.stacked_views > 5 and ws.views_one_by_one > 5
    for k, fusion in enumerate(plain):
        assert np.array_equal(ws.grids[k].observed, fusion.global_map.observed)
        assert np.allclose(ws.grids[k].log_odds, fusion.global_map.log_odds, atol=1e-5)
    unlimited, _, _, _ = _against_plain(views)
    assert not np.array_equal(unlimited.grids[0].observed, ws.grids[0].observed)


def _conflict_by_brute_force(views, errors) -> np.ndarray:
    """Each candidate's conflict from plain grids: per view, the bayes evidence of the view
    alone (an unclamped grid from 0), positive and negative summed apart per cell."""
    tracks = ScaledDeadReckoning(errors)
    pos = np.zeros((len(errors), *GEO.shape))
    neg = np.zeros_like(pos)
    cfg = GlobalGridConfig(kind="global_grid", free_probability=0.3)
    for obs, pose in views:
        poses = tracks.advance(pose)
        for k in range(len(errors)):
            one = GlobalGridFusion(
                cfg, lambda: OccupancyGrid(GEO, 0.5, 1e-9, 1 - 1e-9), MODELS, DropCounter()
            )
            one.integrate(obs, Pose2D(*(float(v) for v in poses[k])))
            d = one.global_map.log_odds.astype(np.float64)
            pos[k] += np.maximum(d, 0)
            neg[k] -= np.minimum(d, 0)
    return np.minimum(pos, neg).sum(axis=(1, 2))


def test_sensors_outside_the_map_leave_other_candidates_alone():
    # a sensor 2.5 m below the map looking away from it, and a vehicle whose rear sensor is
    # off the map: a plain grid writes nothing there, nor may any candidate (into its own
    # band or a neighbour's); the ledgers match a brute-force sum over plain grids
    below = RangeObservation(0, "r", np.array([[0.0, -0.6]]), np.array([-math.pi / 2]),
                             np.array([2.0]), np.array([True]))  # fmt: skip
    # (no reading ends exactly on a cell boundary: there the bands' shifted coordinates may
    # round the other way, as the module docstring says)
    views = [
        (below, Pose2D(4.03, -2.01, 0.0)),
        (RangeObservation(100_000_000, "r", np.array([[-0.6, 0.0]]), np.array([math.pi]),
                          np.array([1.03]), np.array([True])), Pose2D(4.03, 6.87, math.pi / 2)),
    ] + _views(9, 20, far=4.0)  # fmt: skip
    ws, plain, _, _ = _against_plain(views)
    for k, fusion in enumerate(plain):
        assert np.array_equal(ws.grids[k].observed, fusion.global_map.observed), k
        assert np.allclose(ws.grids[k].log_odds, fusion.global_map.log_odds, atol=1e-5), k
    want = _conflict_by_brute_force(views, ws.errors)
    assert np.allclose(ws.conflict, want, rtol=1e-6, atol=1e-6)


def test_wheel_scale_needs_global_grid_and_bounded_memory():
    pool = OpinionPoolConfig(kind="opinion_pool", wheel_scale={})
    with pytest.raises(ValueError, match="needs kind: global_grid"):
        WheelScaleFusion(pool, _factory(), MODELS, DropCounter())
    big = lambda: OccupancyGrid(GridGeometry(0.1, 2600, 2600))  # noqa: E731  13 x 26 B x 6.8 M
    with pytest.raises(ValueError, match="MiB"):
        WheelScaleFusion(_config(), big, MODELS, DropCounter())


# -- the scale error recovered -------------------------------------------------------------------


def _cast(x: float, y: float, a: float) -> float:
    """Distance from (x, y) along heading ``a`` to the room's walls (inside the rectangle)."""
    x0, y0, x1, y1 = ROOM
    c, s = math.cos(a), math.sin(a)
    t = []
    if c > 1e-12:
        t.append((x1 - x) / c)
    if c < -1e-12:
        t.append((x0 - x) / c)
    if s > 1e-12:
        t.append((y1 - y) / s)
    if s < -1e-12:
        t.append((y0 - y) / s)
    return min(t)


@pytest.mark.parametrize("error", [-0.009, 0.004, 0.011])
def test_the_drawn_scale_error_is_recovered_from_the_views_alone(error):
    # a vehicle drives two loops of radius 1.6 m in a 6 x 5 m room; its odometry's increments
    # are the true ones times 1 + error; 16 beams of noisy ranges every 0.3 s, fused with the
    # surface windows. The published candidate is the one nearest the drawn error, whose map
    # beats the zero candidate's. (With the thesis's whole windows the same views give
    # estimates 0.4 % too high: their evidence behind each wall is itself contradicted.)
    rng = np.random.default_rng(int(1000 * error) + 50)
    config = _config(inverse_model="surface")
    ws = WheelScaleFusion(config, _factory(), MODELS, DropCounter())
    centre, radius, dtheta = np.array([4.0, 3.5]), 1.6, 0.06
    odo = None
    true_prev = None
    for i in range(int(2 * 2 * math.pi / dtheta)):
        phi = i * dtheta
        true = np.array(
            [centre[0] + radius * math.sin(phi), centre[1] - radius * math.cos(phi), phi]
        )
        if odo is None:
            odo = true.copy()
        else:
            c, s = math.cos(true_prev[2]), math.sin(true_prev[2])
            dx, dy = true[0] - true_prev[0], true[1] - true_prev[1]
            inc = np.array([c * dx + s * dy, -s * dx + c * dy, true[2] - true_prev[2]])
            odo = _compose(odo, inc * (1 + error))
        true_prev = true
        angles = np.linspace(-math.pi / 2, math.pi / 2, 16)
        ranges = np.array([_cast(true[0], true[1], true[2] + a) for a in angles])
        ranges += rng.normal(0, 0.02, 16)
        obs = RangeObservation(
            i * 300_000_000, "r", np.zeros((16, 2)), angles, ranges, ranges < 5.0
        )
        ws.integrate(obs, Pose2D(float(odo[0]), float(odo[1]), _wrap(float(odo[2]))))
    nearest = int(np.argmin(np.abs(ws.errors - error)))
    print(
        f"\ndrawn {error:+.3%}: estimate {ws.estimate:+.3%}, published {ws.errors[ws.chosen]:+.2%}"
    )
    assert abs(ws.chosen - nearest) <= 1
    assert abs(ws.estimate - error) < 0.0015
    zero = int(np.argmin(np.abs(ws.errors)))
    assert ws.conflict[ws.chosen] < ws.conflict[zero]


def test_the_map_pose_carries_the_published_track_on_between_views():
    # between views the vehicle pose drawn over the map (and planned from) is the published
    # candidate's pose at the last view plus the increment since, scaled like its track
    ws = WheelScaleFusion(_config(), _factory(), MODELS, DropCounter())
    start = Pose2D(3.0, 3.0, 0.5)
    assert ws.map_pose(start) == start  # before the first view
    obs = RangeObservation(0, "r", np.zeros((1, 2)), np.zeros(1), np.ones(1), np.ones(1, bool))
    ws.integrate(obs, start)
    ws.chosen = 0  # publish the -1.5 % candidate
    later = Pose2D(3.0 + 0.2 * math.cos(0.5), 3.0 + 0.2 * math.sin(0.5), 0.6)
    got = ws.map_pose(later)
    f = 1.0 / (1.0 + ws.errors[0])
    assert math.isclose(math.hypot(got.x - 3.0, got.y - 3.0), 0.2 * f, rel_tol=1e-12)
    assert math.isclose(math.atan2(got.y - 3.0, got.x - 3.0), 0.5, rel_tol=1e-12)
    assert math.isclose(got.theta, 0.5 + 0.1 * f, rel_tol=1e-12)


def test_a_beam_far_off_the_vehicle_is_dropped_under_every_candidate_scale():
    # its registration under the candidates overflowed and BeamBatch stopped the run
    from framework.blackboard import DropCounter
    from framework.fusion.global_grid import GlobalGridConfig
    from framework.fusion.wheel_scale import WheelScaleFusion
    from framework.grid import GridGeometry, OccupancyGrid
    from framework.observations import RangeObservation
    from framework.sensor_models import GaussianRangeModel

    drops = DropCounter()
    fusion = WheelScaleFusion(
        GlobalGridConfig(kind="global_grid", wheel_scale={}),
        lambda: OccupancyGrid(GridGeometry(0.1, 41, 41, -2.05, -2.05)),
        {"s": GaussianRangeModel(0.05, 0.1)}, drops,
    )  # fmt: skip
    origins = np.array([[1.7e308, 1.7e308], [0.0, 0.0]])
    for t in range(2):
        obs = RangeObservation(t * 10**8, "s", origins, np.zeros(2), np.ones(2), np.ones(2, bool))
        step = fusion.integrate(obs, Pose2D(0.01 * t, 0.0, 0.5))
        assert step.beams == 1 and step.fused is not None and step.fused.tolist() == [False, True]
    assert drops.by_source() == {"s": {"invalid_geometry": 2}}
