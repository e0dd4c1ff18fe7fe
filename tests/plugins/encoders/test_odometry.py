"""The ``odometry`` logical sensor: its step against an independent augmented-state EKF,
noise-free straight lines and circles against the closed-form arc within the quantisation
bound, and the Monte Carlo check that the covariance it posts is the one its errors have."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.geometry import Pose2D, wrap_angle
from framework.observations import PoseObservation, seconds_to_ns
from plugins.encoders.observations import (
    TOPIC_STEERING,
    TOPIC_WHEEL,
    EncoderCounts,
    SteeringReading,
)
from plugins.encoders.odometry import (
    OdometryConfig,
    OdometrySensor,
    covariance,
    initial_state,
    propagate,
)
from plugins.encoders.steering import PotentiometerCalibration, SteeringPotConfig
from plugins.encoders.wheel import WheelEncoderConfig, metres_per_count
from tests.plugins.encoders import (
    WHEELBASE_M,
    ArcVehicle,
    ArcVehicleConfig,
    chi2_quantile,
    context,
    drive,
    make_sensors,
)

C = metres_per_count(0.20, 512)
CAL = PotentiometerCalibration()
LSB_RAD = math.radians(CAL.lsb_v * CAL.deg_per_volt)  # 6.73e-4 rad
QUIET_WHEEL = {"slip_sigma": 0.0, "slip_walk_sigma_m": 0.0}
QUIET_POT = {"noise_lsb": 0.0}


# -- the step against a slow, obvious reference ---------------------------------------------


def ref_step(p: np.ndarray, ds: float, delta: float, wheelbase: float) -> np.ndarray:
    """The rear axle after rolling ``ds`` on the circle of curvature tan(delta)/L."""
    x, y, th = p
    k = math.tan(delta) / wheelbase
    if k == 0.0:
        return np.array([x + ds * math.cos(th), y + ds * math.sin(th), th])
    h = 0.5 * k * ds
    chord = 2.0 * math.sin(h) / k
    return np.array([x + chord * math.cos(th + h), y + chord * math.sin(th + h), th + 2 * h])


def ref_jacobians(p, ds, delta, wheelbase, e=1e-6):  # type: ignore[no-untyped-def]
    """Central differences: F (3x3, in the pose), g_s (in ds), g_d (in delta)."""
    f = np.empty((3, 3))
    for i in range(3):
        dp = np.zeros(3)
        dp[i] = e
        f[:, i] = ref_step(p + dp, ds, delta, wheelbase) - ref_step(p - dp, ds, delta, wheelbase)
    f /= 2 * e
    g_s = (ref_step(p, ds + e, delta, wheelbase) - ref_step(p, ds - e, delta, wheelbase)) / (2 * e)
    g_d = (ref_step(p, ds, delta + e, wheelbase) - ref_step(p, ds, delta - e, wheelbase)) / (2 * e)
    return f, g_s, g_d


def augmented(s, var_eps: float, var_d: float, var_q: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The 6x6 covariance of [x, y, theta, eps, e_delta, q] a module state stands for."""
    p6 = np.zeros((6, 6))
    p6[:3, :3] = covariance(s)
    for j, col in enumerate((s[9:12], s[12:15], s[15:18])):
        p6[:3, 3 + j] = p6[3 + j, :3] = col
    p6[3, 3], p6[4, 4], p6[5, 5] = var_eps, var_d, var_q
    return p6


def ref_propagate(p6, pose, ds, delta, wheelbase, var_walk, var_q):  # type: ignore[no-untyped-def]
    """z' = A z + B n for z = [pose error, eps, e_delta, q_prev], n = [w, q_new]."""
    f, g_s, g_d = ref_jacobians(np.asarray(pose), ds, delta, wheelbase)
    a = np.zeros((6, 6))
    a[:3, :3], a[:3, 3], a[:3, 4], a[:3, 5] = f, g_s * ds, g_d, -g_s
    a[3, 3] = a[4, 4] = 1.0
    b = np.zeros((6, 2))
    b[:3, 0] = b[:3, 1] = g_s
    b[5, 1] = 1.0
    return a @ p6 @ a.T + b @ np.diag([var_walk, var_q]) @ b.T


finite = {"allow_nan": False, "allow_infinity": False}
unit = st.floats(-1.0, 1.0, **finite)


@st.composite
def states(draw):  # type: ignore[no-untyped-def]
    """A valid state: pose error = M n + u with nuisances n independent, so that
    C, D, Q = M[:, j] var_j and P = M diag(var) M' + U."""
    pose = (draw(st.floats(-50, 50, **finite)), draw(st.floats(-50, 50, **finite)))
    theta = draw(st.floats(-math.pi, math.pi, **finite))
    var = np.array([draw(st.floats(1e-6, 1e-2, **finite)) for _ in range(3)])
    m = np.array([[draw(unit) for _ in range(3)] for _ in range(3)])
    lo = np.array([[draw(unit) if j <= i else 0.0 for j in range(3)] for i in range(3)])
    p = m @ np.diag(var) @ m.T + 1e-2 * lo @ lo.T
    cross = m * var[None, :]
    flat = (p[0, 0], p[0, 1], p[0, 2], p[1, 1], p[1, 2], p[2, 2])
    s = (*pose, theta, *flat, *cross[:, 0], *cross[:, 1], *cross[:, 2])
    return tuple(float(v) for v in s), var


steering = st.one_of(st.just(0.0), st.floats(0.01, 0.55), st.floats(-0.55, -0.01))


@settings(max_examples=300, deadline=None)
@given(states(), st.floats(-0.3, 0.3, **finite), steering, st.floats(0.5, 2.0, **finite))
def test_step_matches_the_augmented_state_ekf(state, ds, delta, wheelbase):
    s, (var_eps, var_d, var_q) = state
    var_walk = 2.5e-5 * abs(ds)
    new = propagate(s, ds, delta, wheelbase, var_walk, var_q, var_eps, var_d)
    np.testing.assert_allclose(
        new[:3], ref_step(np.array(s[:3]), ds, delta, wheelbase), rtol=0, atol=1e-12
    )
    want = ref_propagate(
        augmented(s, var_eps, var_d, var_q), s[:3], ds, delta, wheelbase, var_walk, var_q
    )
    got = augmented(new, var_eps, var_d, var_q)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-8)


def test_propagate_checks_its_arguments():
    s = initial_state(Pose2D(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="18 finite"):
        propagate(s[:5], 0.1, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        propagate(s, math.nan, 0.0, 0.9, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="pi/2"):
        propagate(s, 0.1, 2.0, 0.9, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="wheelbase"):
        propagate(s, 0.1, 0.0, -0.9, 0.0, 0.0, 0.0, 0.0)


def test_sensor_holds_and_resets_the_steering_error_like_the_reference():
    """Through the sensor: 60 wheel samples, a new steering reading only every 4th one
    (its error held in between), against the 6x6 reference with the reset on each reading."""
    rng = np.random.default_rng(7)
    odo = OdometrySensor(
        OdometryConfig(
            name="odo",
            kind="odometry",
            start=(1.0, 2.0, 30.0),
            start_sigma=(0.01, 0.02, 1.0),
            steering_interpolation="hold",  # the reference steps at the held reading
        ),
        context(None, "odo"),
    )
    var_eps, var_q, k_d = 0.005**2, C * C / 12, 0.005**2
    sigma_d = 2e-3
    count, delta, p6, pose = 1000, 0.0, None, None
    for k in range(60):
        stamp = seconds_to_ns(0.02 * k)
        if k % 4 == 0:
            delta = float(rng.uniform(-0.5, 0.5))
            odo.consume(TOPIC_STEERING, SteeringReading(stamp, "steer", 0, 0.0, delta, sigma_d))
            if p6 is not None:
                p6[:3, 4] = p6[4, :3] = 0.0
        diff = int(rng.integers(-40, 120))
        old_count, count = count, (count + diff) % 65536
        ((_, obs),) = odo.consume(TOPIC_WHEEL, EncoderCounts(stamp, "wheel", count, 512))
        if p6 is None:
            p6 = np.diag([0.01**2, 0.02**2, math.radians(1.0) ** 2, var_eps, sigma_d**2, var_q])
            pose = np.array([1.0, 2.0, math.radians(30.0)])
        elif count != old_count:
            ds = diff * C
            p6 = ref_propagate(p6, pose, ds, delta, 0.9, k_d * abs(ds), var_q)
            pose = ref_step(pose, ds, delta, 0.9)
        np.testing.assert_allclose(obs.covariance, p6[:3, :3], rtol=1e-6, atol=1e-12)
        assert obs.pose.x == pytest.approx(pose[0], abs=1e-12)
        assert obs.pose.theta == pytest.approx(wrap_angle(pose[2]), abs=1e-12)


# -- noise off: the closed-form arc within the quantisation bound -----------------------------


def quantisation_bound(s_m: float, steering_rad: float, d_delta: float) -> tuple[float, float]:
    """Position and heading bounds of noise-free odometry after ``s_m`` of arc: the counter
    is within one count ``c`` of the true travel (floor at both ends; differences telescope),
    the steering within ``d_delta`` (half an ADC LSB, 3.37e-4 rad, at most), so curvature is
    within ``dk = d_delta (1 + tan^2(|delta| + d_delta)) / L``. Pose at arc length s and
    curvature k: |dp/ds| = 1 and |dp/dk| <= s^2 / 2, so |dp| <= c + s^2 dk / 2; theta = k s,
    so |dtheta| = |k' s' - k s| <= |k| c + (s + c) dk (each + 1e-9 for rounding)."""
    dk = d_delta * (1 + math.tan(abs(steering_rad) + d_delta) ** 2) / WHEELBASE_M
    k = abs(math.tan(steering_rad)) / WHEELBASE_M
    return C + 0.5 * s_m * s_m * dk + 1e-9, k * C + (s_m + C) * dk + 1e-9


@pytest.mark.parametrize(
    ("steering_deg", "speed", "seconds", "heading_deg"),
    [
        (0.0, 1.0, 6.0, 30.0),
        (0.0, -0.8, 4.0, -100.0),
        (20.0, 2.0, 8.0, 0.0),
        (-27.0, 1.5, 6.0, 90.0),
    ],
)
def test_noise_free_line_and_circle_match_the_closed_form(
    steering_deg, speed, seconds, heading_deg
):
    vehicle = ArcVehicle(
        ArcVehicleConfig(
            kind="test_arc",
            speed_m_s=speed,
            steering_deg=steering_deg,
            start=(0.5, -1.0, heading_deg),
        )
    )
    w, s, o = make_sensors(vehicle, wheel=QUIET_WHEEL, steering=QUIET_POT)
    poses = drive([s, w], [o], round(seconds / 0.02) + 1)
    delta = math.radians(steering_deg)
    reading = CAL.steering_rad(CAL.code_volts(CAL.adc_code(CAL.volts_for_steering(delta))))
    actual_dd = abs(reading - delta)
    assert actual_dd <= LSB_RAD / 2
    worst = [0.0, 0.0]
    for p in poses:
        true = vehicle.true_pose(p.stamp_ns)
        travel = abs(vehicle.travel_m(p.stamp_ns))
        pos_err = math.hypot(p.pose.x - true.x, p.pose.y - true.y)
        th_err = abs(wrap_angle(p.pose.theta - true.theta))
        pos_bound, th_bound = quantisation_bound(travel, delta, LSB_RAD / 2)
        assert pos_err <= pos_bound and th_err <= th_bound
        tight_pos, tight_th = quantisation_bound(travel, delta, actual_dd)
        assert pos_err <= tight_pos and th_err <= tight_th
        worst = [max(worst[0], pos_err), max(worst[1], th_err)]
    print(
        f"delta {steering_deg} deg: worst |dp| {worst[0] * 1e3:.3f} mm "
        f"(bound {pos_bound * 1e3:.2f} mm), |dtheta| {worst[1]:.2e} rad"
    )


def test_circle_of_radius_l_over_tan_delta_closes():
    """Steering 20 deg: R = 0.9 / tan(20 deg) = 2.473 m; after 2 pi R of travel the
    odometry is back at its start within the bound."""
    delta = math.radians(20.0)
    radius = WHEELBASE_M / math.tan(delta)
    period_s = 2 * math.pi * radius / 2.0
    vehicle = ArcVehicle(ArcVehicleConfig(kind="test_arc", speed_m_s=2.0, steering_deg=20.0))
    w, s, o = make_sensors(vehicle, wheel=QUIET_WHEEL, steering=QUIET_POT)
    poses = drive([s, w], [o], 400)
    ts = np.array([p.stamp_ns * 1e-9 for p in poses])
    xy = np.array([(p.pose.x, p.pose.y) for p in poses])
    centre = np.array([0.0, radius])
    radii = np.hypot(*(xy - centre).T)
    pos_bound, _ = quantisation_bound(2 * math.pi * radius, delta, LSB_RAD / 2)
    assert np.all(np.abs(radii - radius) <= pos_bound)
    k = int(np.argmin(np.abs(ts - period_s)))
    back = vehicle.true_pose(poses[k].stamp_ns)  # where the truth is at that sample
    assert math.hypot(xy[k, 0] - back.x, xy[k, 1] - back.y) <= pos_bound
    assert abs(ts[k] - period_s) <= 0.01 and math.hypot(back.x, back.y) < 2.0 * 0.01


# -- Monte Carlo: the posted covariance is the covariance of the errors ----------------------

N_RUNS, N_STEPS = 200, 300
ALPHA = 0.05 / 7  # Bonferroni: 3 variances, 3 correlations and the NEES, family-wise 5 %


def monte_carlo(steering: dict, n_runs: int = N_RUNS):  # type: ignore[no-untyped-def,type-arg]
    """Final errors (odometry - truth) and posted covariances over ``n_runs`` seeds, for the
    default odometry and for a ``naive`` one that ignores the scale error (slip_sigma 0)."""
    vehicle = ArcVehicle(ArcVehicleConfig(kind="test_arc", speed_m_s=1.0, steering_deg=15.0))
    out: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {"odo": ([], []), "naive": ([], [])}
    for seed in range(n_runs):
        w, s, o = make_sensors(vehicle, seed=seed, steering=steering)
        naive = OdometrySensor(
            OdometryConfig(name="naive", kind="odometry", start="true_pose", slip_sigma=0.0),
            context(vehicle, "naive", seed),
        )
        poses = drive([s, w], [o, naive], N_STEPS + 1)
        for name in out:
            last: PoseObservation = [p for p in poses if p.source == name][-1]
            true = vehicle.true_pose(last.stamp_ns)
            e = (
                last.pose.x - true.x,
                last.pose.y - true.y,
                wrap_angle(last.pose.theta - true.theta),
            )
            out[name][0].append(np.array(e))
            out[name][1].append(last.covariance)
    return {k: (np.array(e), np.array(c)) for k, (e, c) in out.items()}


def chi2_band(dof: int, alpha: float = ALPHA) -> tuple[float, float]:
    return chi2_quantile(alpha / 2, dof), chi2_quantile(1 - alpha / 2, dof)


def nees(errors: np.ndarray, covs: np.ndarray) -> np.ndarray:
    return np.einsum("ni,ni->n", errors, np.linalg.solve(covs, errors[..., None])[..., 0])


def check_consistent(errors: np.ndarray, covs: np.ndarray, label: str) -> None:
    """Each variance: sum_runs e_i^2 / P_ii ~ chi2(n); each correlation: Fisher z of the
    sample correlation (known zero mean) ~ N(atanh(rho), 1/(n-3)); NEES: sum ~ chi2(3n)."""
    n = len(errors)
    lo, hi = chi2_band(n)
    z = NormalDist().inv_cdf(1 - ALPHA / 2)
    s = errors.T @ errors / n
    p = covs.mean(axis=0)
    names = ("x", "y", "theta")
    print(f"\n{label}: n = {n} runs of {N_STEPS} steps, chi2({n}) band [{lo:.1f}, {hi:.1f}]")
    for i in range(3):
        stat = float(np.sum(errors[:, i] ** 2 / covs[:, i, i]))
        print(f"  var {names[i]:<5}: sample/posted {stat / n:.3f}  (sigma {p[i, i] ** 0.5:.2e})")
        assert lo < stat < hi, (names[i], stat)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        r = s[i, j] / math.sqrt(s[i, i] * s[j, j])
        rho = p[i, j] / math.sqrt(p[i, i] * p[j, j])
        dz = (math.atanh(r) - math.atanh(rho)) * math.sqrt(n - 3)
        print(f"  corr {names[i]},{names[j]}: sample {r:+.4f} posted {rho:+.4f} (z {dz:+.2f})")
        assert abs(dz) < z
    total = float(nees(errors, covs).sum())
    lo3, hi3 = chi2_band(3 * n)
    print(f"  mean NEES {total / n:.3f}, band [{lo3 / n:.3f}, {hi3 / n:.3f}]")
    assert lo3 < total < hi3


@pytest.mark.parametrize(
    ("label", "steering"),
    [
        ("pot at 50 Hz, 2 LSB", {}),
        ("pot at 10 Hz (held 5 steps), 20 LSB", {"period_s": 0.1, "noise_lsb": 20.0}),
    ],
)
def test_monte_carlo_posted_covariance_is_honest(label, steering):
    """200 seeded runs of 300 wheel steps (6 m of a 3.36 m-radius arc) with the simulated
    encoders' default noise (plus a held, noisier pot): the default odometry's posted
    covariance passes every check; one that ignores the scale error fails its NEES."""
    runs = monte_carlo(steering)
    check_consistent(*runs["odo"], label)
    errors, covs = runs["naive"]
    naive = float(nees(errors, covs).mean())
    print(f"  naive odometry (slip_sigma 0): mean NEES {naive:.1f}")
    assert naive > chi2_band(3 * N_RUNS)[1] / N_RUNS


# -- configuration and bookkeeping ------------------------------------------------------------


def test_default_error_model_is_the_simulated_encoders_noise():
    odo = OdometryConfig(name="o", kind="odometry")
    wheel = WheelEncoderConfig(name="w", kind="wheel_encoder")
    assert (odo.slip_sigma, odo.slip_walk_sigma_m) == (wheel.slip_sigma, wheel.slip_walk_sigma_m)
    assert odo.wheel_diameter_m == wheel.wheel_diameter_m and odo.wheelbase_m == 0.90
    assert odo.steering_sigma_deg is None  # the one each reading declares
    assert SteeringPotConfig(name="s", kind="steering_pot").noise_lsb == 2.0


def _line_odometry(**cfg) -> OdometrySensor:  # type: ignore[no-untyped-def]
    odo = OdometrySensor(OdometryConfig(name="odo", kind="odometry", **cfg), context(None, "odo"))
    odo.consume(TOPIC_STEERING, SteeringReading(0, "steer", 3317, 4.05, 0.0, 1e-3))
    return odo


def test_start_pose_sigma_offset_and_sources():
    odo = _line_odometry(
        start=(1.0, 2.0, 90.0), start_sigma=(0.1, 0.2, 3.0), rear_axle_offset_m=0.5
    )
    ((_, first),) = odo.consume(TOPIC_WHEEL, EncoderCounts(0, "wheel", 0, 512))
    assert (first.pose.x, first.pose.y) == pytest.approx((1.0, 2.0))
    assert first.pose.theta == pytest.approx(math.pi / 2)
    # the origin is 0.5 m ahead of the axle: heading noise moves it sideways (here along x)
    s_th = math.radians(3.0)
    np.testing.assert_allclose(
        first.covariance,
        [[0.01 + 0.25 * s_th**2, 0, -0.5 * s_th**2], [0, 0.04, 0], [-0.5 * s_th**2, 0, s_th**2]],
        atol=1e-15,
    )
    ((_, second),) = odo.consume(TOPIC_WHEEL, EncoderCounts(seconds_to_ns(0.02), "wheel", 10, 512))
    assert second.pose.y == pytest.approx(2.0 + 10 * C)
    assert odo.consume(TOPIC_WHEEL, EncoderCounts(seconds_to_ns(0.04), "other", 99, 512)) == []
    odo.consume(TOPIC_STEERING, SteeringReading(0, "other_pot", 0, 0.0, 0.3, 1e-3))
    assert odo.counters() == {
        "steps": 1,
        "poses": 2,
        "counter_jumps": 0,
        "no_steering": 0,
        "ignored": 2,
    }


def test_no_count_change_posts_the_same_pose():
    odo = _line_odometry()
    a = odo.consume(TOPIC_WHEEL, EncoderCounts(0, "wheel", 5, 512))[0][1]
    b = odo.consume(TOPIC_WHEEL, EncoderCounts(seconds_to_ns(0.02), "wheel", 5, 512))[0][1]
    assert a.pose == b.pose and np.array_equal(a.covariance, b.covariance)
    assert b.stamp_ns == seconds_to_ns(0.02) and odo.counters()["steps"] == 0


def test_posted_poses_are_propagate_and_the_offset_jacobian_seeded():
    """Through the sensor, 3000 wheel samples (counter wraps, standstills, reversing, a new
    steering reading every third sample) against the public :func:`propagate` and the
    vehicle-frame origin ``J P J'`` in numpy; every posted covariance keeps its value after
    later samples (they are views of preallocated chunks, of 1024 each)."""
    rng = np.random.default_rng(11)
    off = 0.35
    cfg = OdometryConfig(
        name="odo",
        kind="odometry",
        start=(2.0, -1.0, 40.0),
        start_sigma=(0.01, 0.02, 0.5),
        rear_axle_offset_m=off,
        steering_interpolation="hold",  # the reference steps at the held reading
    )
    odo = OdometrySensor(cfg, context(None, "odo"))
    var_eps, var_q, k_d = 0.005**2, C * C / 12, 0.005**2
    count, delta, sigma_d, s, new = 65_000, 0.0, 1e-3, None, False
    posted, want = [], []
    for k in range(3000):
        stamp = seconds_to_ns(0.02 * k)
        if k % 3 == 0:
            delta = float(rng.uniform(-0.45, 0.45))
            odo.consume(TOPIC_STEERING, SteeringReading(stamp, "steer", 0, 0.0, delta, sigma_d))
            new = True
        diff = int(rng.choice([0, *range(-20, 60)]))
        count = (count + diff) % 65536
        ((_, obs),) = odo.consume(TOPIC_WHEEL, EncoderCounts(stamp, "wheel", count, 512))
        if s is None:
            axle = Pose2D(2.0, -1.0, math.radians(40.0)).compose(Pose2D(-off, 0.0, 0.0))
            s = initial_state(axle, (0.01, 0.02, math.radians(0.5)))
        elif diff:
            if new:
                s = s[:12] + (0.0, 0.0, 0.0) + s[15:]
                new = False
            ds = diff * C
            s = propagate(s, ds, delta, 0.9, k_d * abs(ds), var_q, var_eps, sigma_d**2)
        th = wrap_angle(s[2])
        c, sn = math.cos(th), math.sin(th)
        j = np.array(((1.0, 0.0, -off * sn), (0.0, 1.0, off * c), (0.0, 0.0, 1.0)))
        want.append(((s[0] + off * c, s[1] + off * sn, th), j @ covariance(s) @ j.T))
        posted.append((obs, obs.covariance.copy()))
    assert odo.state == pytest.approx(s, rel=0, abs=0)
    for (obs, at_post), ((x, y, th), cov) in zip(posted, want, strict=True):
        assert (obs.pose.x, obs.pose.y, obs.pose.theta) == pytest.approx((x, y, th), abs=1e-12)
        np.testing.assert_allclose(obs.covariance, cov, rtol=1e-12, atol=1e-18)
        assert np.array_equal(obs.covariance, at_post)
    assert odo.counters()["poses"] == 3000 and odo.counters()["counter_jumps"] == 0


def test_the_mean_steering_takes_the_hold_error_out_of_a_steering_ramp():
    # the steering turns at a constant rate (0 to 25 deg in 1 s) while the car rolls
    # 0.3 m/s; wheel samples and steering readings every 20 ms, as in the pipelines. The true
    # heading is the integral of tan(delta(s)) / L ds; the held reading steps at each
    # interval's end angle (too much turn going up, too little coming down, not cancelling
    # once the car stops or backs up between): the mean of the two ends is the trapezoid
    # rule, exact up to the tan's curvature. (With the steering read only every third
    # wheel sample the angles in effect are stale at both ends and the mean is no better:
    # the module doc's figures are for readings at the wheel's rate.)
    period_samples = 1
    L, v, dt, rate = 0.9, 0.3, 0.02, math.radians(25.0)

    def steer(t: float) -> float:
        return rate * t

    got = {}
    for how in ("hold", "mean"):
        odo = OdometrySensor(
            OdometryConfig(name="odo", kind="odometry", steering_interpolation=how),
            context(None, "odo"),
        )
        count = 0
        for k in range(51):  # 0 .. 1.0 s
            stamp = seconds_to_ns(dt * k)
            if k % period_samples == 0:
                reading = SteeringReading(stamp, "steer", 0, 0.0, steer(dt * k), 1e-3)
                odo.consume(TOPIC_STEERING, reading)
            count = round(v * dt * k / C)
            odo.consume(TOPIC_WHEEL, EncoderCounts(stamp, "wheel", count, 512))
        got[how] = odo.state[2]
    travelled = count * C
    ts = np.linspace(0.0, 1.0, 20001)
    exact = float(np.trapezoid(np.tan(rate * ts) / L, ts)) * travelled  # ds = travelled dt
    hold_err, mean_err = abs(got["hold"] - exact), abs(got["mean"] - exact)
    assert hold_err > 5 * mean_err, (hold_err, mean_err)
