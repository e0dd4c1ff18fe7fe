"""``opinion_pool`` (fig. 3.7): the pools against slow references, the equality with
``global_grid``, sensing positions and the registration blurs (3.3.3 d)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from framework.blackboard import DropCounter
from framework.fusion.blur import blur_covariance_parts, blur_log_odds
from framework.fusion.global_grid import GlobalGridConfig, GlobalGridFusion
from framework.fusion.opinion_pool import OpinionPoolConfig, OpinionPoolFusion
from framework.fusion.pool import (
    DEFAULT_CLAMP_LOG_ODDS,
    independent_pool,
    linear_pool,
    log_odds_from_probabilities,
)
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.observations import RangeObservation
from framework.sensor_models import HistogramRangeModel

# -- the pools -----------------------------------------------------------------------------


def _logit(p: float) -> float:
    if p == 0.0:
        return -math.inf
    if p == 1.0:
        return math.inf
    return math.log(p / (1.0 - p))


def _slow_independent(probs, weights, l0, clamp):
    """Per cell: product of the clipped odds ratios to the prior, times the prior odds."""
    lo, hi = clamp
    h, w = probs[0].shape
    out = np.empty((h, w))
    for iy in range(h):
        for ix in range(w):
            total = l0
            for p, wt in zip(probs, weights, strict=True):
                li = min(max(_logit(float(p[iy, ix])), lo), hi)
                total += wt * (li - l0)
            out[iy, ix] = min(max(total, lo), hi)
    return out


def _slow_linear(probs, weights, observed, fill):
    h, w = probs[0].shape
    out = np.empty((h, w))
    for iy in range(h):
        for ix in range(w):
            num = den = 0.0
            for p, wt, m in zip(probs, weights, observed, strict=True):
                if m[iy, ix]:
                    num += wt * float(p[iy, ix])
                    den += wt
            out[iy, ix] = num / den if den > 0 else fill
    return out


def _probability_maps(rng: np.random.Generator, n: int, shape=(7, 9)) -> list[np.ndarray]:
    maps = [rng.uniform(0, 1, shape) for _ in range(n)]
    for m in maps:  # certainties in every map
        m[rng.uniform(size=shape) < 0.15] = 0.0
        m[rng.uniform(size=shape) < 0.15] = 1.0
    maps[0][0, 0], maps[1][0, 0] = 0.0, 1.0  # a certain contradiction
    return maps


def test_independent_pool_matches_the_slow_reference_with_weights_and_certainties():
    rng = np.random.default_rng(7)
    probs = _probability_maps(rng, 3)
    weights = [1.0, 0.5, 2.0]
    l0 = _logit(0.4)
    with np.errstate(divide="ignore"):
        log_odds = [np.log(p) - np.log1p(-p) for p in probs]  # +-inf at 0 and 1
    got = independent_pool(log_odds, weights, l0)
    ref = _slow_independent(probs, weights, l0, DEFAULT_CLAMP_LOG_ODDS)
    assert np.isfinite(got).all()
    assert np.allclose(got, ref, rtol=0, atol=1e-12)


def test_a_certain_contradiction_cancels_to_the_prior():
    lo, hi = DEFAULT_CLAMP_LOG_ODDS
    maps = [np.array([[-np.inf, 0.0]]), np.array([[np.inf, 0.0]])]
    assert independent_pool(maps, [1.0, 1.0], 0.0)[0, 0] == pytest.approx(0.0, abs=1e-12)
    # with a prior off the clamps' centre the cancellation is lo + hi - L0 (module doc)
    l0 = _logit(0.3)
    assert independent_pool(maps, [1.0, 1.0], l0)[0, 0] == pytest.approx(lo + hi - l0)
    # unequal weights: the heavier certainty wins, clipped to the clamp
    assert independent_pool(maps, [1.0, 3.0], 0.0)[0, 0] == pytest.approx(hi)
    assert linear_pool([np.array([[0.0]]), np.array([[1.0]])])[0, 0] == 0.5


def test_linear_pool_matches_the_slow_reference_with_weights_and_masks():
    rng = np.random.default_rng(8)
    probs = _probability_maps(rng, 3)
    weights = [1.0, 0.25, 3.0]
    observed = [rng.uniform(size=probs[0].shape) < 0.7 for _ in probs]
    observed[0][1, 1] = observed[1][1, 1] = observed[2][1, 1] = False
    got = linear_pool(probs, weights, observed=observed, fill=0.4)
    ref = _slow_linear(probs, weights, observed, 0.4)
    assert np.isfinite(got).all() and got[1, 1] == 0.4
    assert np.allclose(got, ref, rtol=0, atol=1e-12)
    unmasked = linear_pool(probs, weights)
    assert np.allclose(
        unmasked, sum(w * p for w, p in zip(weights, probs, strict=True)) / sum(weights)
    )


def test_pools_reject_nan_and_bad_weights():
    with pytest.raises(ValueError, match="NaN"):
        independent_pool([np.array([np.nan])], [1.0], 0.0)
    with pytest.raises(ValueError, match="weights"):
        linear_pool([np.zeros(2), np.ones(2)], [1.0, -1.0])
    with pytest.raises(ValueError, match="one weight per map"):
        independent_pool([np.zeros(2)], [1.0, 1.0], 0.0)
    assert np.isfinite(log_odds_from_probabilities(np.array([0.0, 1.0]), 1e-3, 1 - 1e-3)).all()


# -- the strategy --------------------------------------------------------------------------

GEO = GridGeometry(0.05, 100, 100)
MODELS = {
    "a": HistogramRangeModel([0.1, 0.2, 0.4, 0.2, 0.1], 0.05),
    "b": HistogramRangeModel([0.05, 0.25, 0.4, 0.25, 0.05], 0.04),
}
WIDE = (1e-15, 1.0 - 1e-7)  # log-odds clamps -34.5 / +16.1: they never bind below


def _grid_factory(prior=0.5, clamp=WIDE):
    return lambda: OccupancyGrid(GEO, prior, clamp[0], clamp[1])


def _views(seed: int, n: int, beams: int = 6) -> list[tuple[RangeObservation, Pose2D]]:
    """Random sensor views from sensors ``a`` and ``b`` inside the 5 m x 5 m grid, 0.1 s apart
    (sometimes two at one stamp), with a few invalid readings."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        stamp = int(round(0.1 * (i - (i % 5 == 1)) * 1e9))
        pose = Pose2D(*rng.uniform(1.0, 4.0, 2), rng.uniform(-math.pi, math.pi))
        obs = RangeObservation(
            stamp,
            "a" if rng.uniform() < 0.5 else "b",
            origins_m=rng.uniform(-0.1, 0.1, (beams, 2)),
            angles_rad=rng.uniform(-math.pi, math.pi, beams),
            ranges_m=rng.uniform(0.2, 1.5, beams),
            valid=rng.uniform(size=beams) < 0.9,
        )
        out.append((obs, pose))
    return out


def _pool(factory, **cfg) -> OpinionPoolFusion:
    config = OpinionPoolConfig(kind="opinion_pool", **cfg)
    return OpinionPoolFusion(config, factory, MODELS, DropCounter())


def _run(fusion, views, covs=None) -> None:
    for k, (obs, pose) in enumerate(views):
        if covs is not None:
            fusion.set_pose_covariance(covs[k])
        fusion.integrate(obs, pose)
    if isinstance(fusion, OpinionPoolFusion):
        fusion.close_sensing_position()


@pytest.mark.parametrize("rasterizer", ["center_point", "exhaustive"])
@pytest.mark.parametrize("prior", [0.5, 0.35])
def test_global_map_equals_global_grid_without_clamping(rasterizer, prior):
    views = _views(11, 60)
    factory = _grid_factory(prior)
    gg = GlobalGridFusion(
        GlobalGridConfig(kind="global_grid", rasterizer=rasterizer), factory, MODELS, DropCounter()
    )
    op = _pool(factory, rasterizer=rasterizer, sensing_position={"every_s": 0.35})
    _run(gg, views)
    _run(op, views)
    ref, got = gg.global_map, op.global_map
    lo, hi = ref.clamp_log_odds
    assert op.sensing_positions > 10
    assert ref.log_odds.min() > 0.5 * lo and ref.log_odds.max() < 0.5 * hi  # clamps never bind
    assert np.abs(ref.log_odds - ref.prior_log_odds).max() > 3.0  # and the maps carry evidence
    assert np.array_equal(got.observed, ref.observed)
    print(f"unclamped, prior {prior}: max |dL| {np.abs(got.log_odds - ref.log_odds).max():.2e}")
    assert np.allclose(got.log_odds, ref.log_odds, rtol=0, atol=1e-5)


@pytest.mark.parametrize("clamp", [(0.001, 0.999), (0.1, 0.9)])
def test_with_clamping_the_two_strategies_differ_and_by_how_much(clamp):
    views = _views(12, 400, beams=10)
    factory = _grid_factory(0.5, clamp)
    gg = GlobalGridFusion(GlobalGridConfig(kind="global_grid"), factory, MODELS, DropCounter())
    op = _pool(factory, sensing_position={"every_s": 1.0})
    _run(gg, views)
    _run(op, views)
    diff = np.abs(op.global_map.log_odds - gg.global_map.log_odds)
    pd = np.abs(op.global_map.probabilities() - gg.global_map.probabilities())
    at_clamp = np.isclose(np.abs(gg.global_map.log_odds), gg.global_map.clamp_log_odds[1])
    labels_differ = (op.global_map.log_odds > 0) != (gg.global_map.log_odds > 0)
    print(
        f"clamped {clamp}: {int((diff > 1e-4).sum())} of {int(gg.global_map.observed.sum())}"
        f" observed cells differ; max |dL| {diff.max():.3f}, mean |dL| over them "
        f"{diff[diff > 1e-4].mean():.3f}; max |dP| {pd.max():.4f}; "
        f"{int(at_clamp.sum())} global_grid cells at a clamp; "
        f"{int((labels_differ & gg.global_map.observed).sum())} MAP labels differ"
    )
    assert diff.max() > 0.1


def test_maps_are_global_robot_view_then_sensor_maps():
    op = _pool(_grid_factory())
    assert list(op.maps()) == ["global", "robot_view", "sensor.a", "sensor.b"]
    assert op.global_map is op.maps()["global"]


def test_weights_scale_a_sensors_evidence():
    views = [v for v in _views(13, 30) if v[0].source == "a"]
    single = _pool(_grid_factory())
    double = _pool(_grid_factory(), weights={"a": 2.0, "b": 1.0})
    _run(single, views)
    _run(double, views)
    assert np.allclose(double.global_map.log_odds, 2.0 * single.global_map.log_odds, atol=1e-4)
    with pytest.raises(ValueError, match="unknown sensors"):
        _pool(_grid_factory(), weights={"c": 1.0})


def test_linear_pool_averages_the_sensors_in_the_robot_view():
    views = _views(14, 6)
    op = _pool(_grid_factory(), pool="linear", sensing_position={"every_s": 100.0})
    for obs, pose in views:
        op.integrate(obs, pose)
    local = {n: op.maps()[f"sensor.{n}"].copy() for n in ("a", "b")}
    op.close_sensing_position()
    ref = _slow_linear(
        [local[n].probabilities() for n in ("a", "b")],
        [1.0, 1.0],
        [local[n].observed for n in ("a", "b")],
        0.5,
    )
    got = op.maps()["robot_view"].probabilities()
    assert np.allclose(got, ref, atol=1e-6)
    assert np.allclose(op.global_map.log_odds, op.maps()["robot_view"].log_odds)


def _still(stamp_s: float, source: str, pose: Pose2D) -> tuple[RangeObservation, Pose2D]:
    obs = RangeObservation(
        int(round(stamp_s * 1e9)),
        source,
        origins_m=np.zeros((1, 2)),
        angles_rad=np.zeros(1),
        ranges_m=np.array([0.5]),
        valid=np.ones(1, bool),
    )
    return obs, pose


def test_sensing_positions_by_time_distance_and_stops():
    p = Pose2D(2.0, 2.0, 0.0)
    every_s = _pool(_grid_factory(), sensing_position={"every_s": 1.0})
    _run(every_s, [_still(0.1 * i, "a", p) for i in range(30)])  # 0.0 .. 2.9 s
    assert every_s.sensing_positions == 3

    moving = [_still(0.1 * i, "a", Pose2D(1.0 + 0.02 * i, 2.0, 0.0)) for i in range(30)]
    every_m = _pool(_grid_factory(), sensing_position={"every_s": None, "every_m": 0.1})
    _run(every_m, moving)  # 0.58 m in steps of 0.02 m: a position per 0.1 m
    assert every_m.sensing_positions == 6

    stop = [*moving[:10], *[_still(1.0 + 0.1 * i, "b", moving[9][1]) for i in range(10)]]
    stop += [_still(2.0 + 0.1 * i, "a", Pose2D(1.2 + 0.03 * i, 2.0, 0.0)) for i in range(10)]
    on_stop = _pool(_grid_factory(), sensing_position={"every_s": None, "on_stop": True})
    _run(on_stop, stop)  # moving, resting, moving
    assert on_stop.sensing_positions == 3

    each = _pool(_grid_factory(), sensing_position={"every_s": 0})
    each.integrate(*_still(0.0, "a", p))
    assert each.sensing_positions == 1 and each.global_map.observed.any()
    with pytest.raises(ValidationError, match="needs every_s"):
        OpinionPoolConfig(kind="opinion_pool", sensing_position={"every_s": None})


# -- registration: pose uncertainty as a blur ---------------------------------------------

COV1 = np.diag([0.004, 0.002, math.radians(2.0) ** 2])
COV2 = np.diag([0.012, 0.008, math.radians(5.0) ** 2])


def _two_positions(registration: str):
    """Two sensing positions of a single sensor at two poses, covariance growing."""
    v1 = [v for v in _views(21, 20) if v[0].source == "a"][:4]
    v2 = [v for v in _views(22, 20) if v[0].source == "a"][:4]
    op = _pool(_grid_factory(0.5, (0.001, 0.999)), registration=registration)
    steps = []
    for cov, views in ((COV1, v1), (COV2, v2)):
        op.set_pose_covariance(cov)
        for obs, pose in views:
            op.integrate(obs, pose)
        op.close_sensing_position()
        steps.append(
            (op.global_map.log_odds.copy(), op.maps()["robot_view"].log_odds.copy(), views[-1][1])
        )
    return steps


def _blurred(lo: np.ndarray, cov3: np.ndarray, pose: Pose2D) -> np.ndarray:
    xy, hv = blur_covariance_parts(cov3)
    return blur_log_odds(lo, 0.0, xy, hv, GEO.resolution_m, (pose.x, pose.y))


def test_global_registration_blurs_each_new_robot_view():
    none = _two_positions("none")
    glob = _two_positions("global")
    (g1, rv1, pose1), (g2, rv2, pose2) = glob
    (n1, nrv1, _), (n2, nrv2, _) = none
    # view 1 blurred by COV1, view 2 by COV2 (around their evidence only: equal to the whole
    # grid's blur up to the heading blur's resampling, measured 7.5e-4 in log-odds)
    assert np.allclose(rv1, _blurred(nrv1, COV1, pose1), atol=2e-3)
    assert np.allclose(rv2, _blurred(nrv2, COV2, pose2), atol=2e-3)
    assert np.allclose(g1, rv1, atol=1e-6)
    # the old map is not blurred again: the new view's evidence is added to it
    assert np.allclose(g2, np.clip(g1 + rv2, -6.9068, 6.9068), atol=1e-5)
    assert np.abs(g2 - n2).max() > 0.5
    # blurring spreads the evidence over more cells and softens the peaks
    assert (np.abs(rv2) > 1e-3).sum() > (np.abs(nrv2) > 1e-3).sum()
    assert np.abs(rv2).max() < np.abs(nrv2).max()


def test_robot_centric_registration_blurs_the_old_map_by_the_recent_motion():
    none = _two_positions("none")
    rc = _two_positions("robot_centric")
    (r1, rv1, _), (r2, rv2, pose2) = rc
    (n1, nrv1, _), (_, nrv2, _) = none
    assert np.allclose(r1, n1, atol=1e-6)  # nothing before the first position to blur
    assert np.allclose(rv2, nrv2, atol=1e-6)  # the new view stays sharp
    motion = COV2 - COV1
    expected = np.clip(_blurred(r1, motion, pose2) + rv2, -6.9068, 6.9068)
    assert np.allclose(r2, expected, atol=1e-4)
    old_only = np.abs(nrv2) < 1e-9  # cells only the first position saw: blurred, not sharp
    assert np.abs(r2 - (n1 + nrv2))[old_only].max() > 0.3
