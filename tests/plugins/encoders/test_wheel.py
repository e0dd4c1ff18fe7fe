"""The ``wheel_encoder`` sensor and the odometry's reading of its 16-bit counter: quantisation,
wraparound both ways, implausible jumps flagged, and the slip model's statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.observations import NS_PER_S, seconds_to_ns
from plugins.encoders.observations import (
    TOPIC_STEERING,
    TOPIC_WHEEL,
    EncoderCounts,
    SteeringReading,
)
from plugins.encoders.odometry import OdometryConfig, OdometrySensor
from plugins.encoders.wheel import (
    COUNTER_MODULUS,
    WheelEncoderConfig,
    WheelEncoderSensor,
    metres_per_count,
    signed_count_difference,
)
from tests.plugins.encoders import (
    ArcVehicle,
    ArcVehicleConfig,
    chi2_quantile,
    context,
    drive,
    make_sensors,
)

C = metres_per_count(0.20, 512)  # 1.227 mm
QUIET = {"slip_sigma": 0.0, "slip_walk_sigma_m": 0.0}


def wheel(vehicle: ArcVehicle | None, seed: int = 0, **cfg: object) -> WheelEncoderSensor:
    config = WheelEncoderConfig(name="wheel", kind="wheel_encoder", **cfg)  # type: ignore[arg-type]
    return WheelEncoderSensor(config, context(vehicle, "wheel", seed))


def line(speed_m_s: float) -> ArcVehicle:
    return ArcVehicle(ArcVehicleConfig(kind="test_arc", speed_m_s=speed_m_s))


def test_defaults_are_documented_values():
    cfg = WheelEncoderConfig(name="w", kind="wheel_encoder")
    assert (cfg.counts_per_rev, cfg.wheel_diameter_m, cfg.period_s) == (512, 0.20, 0.02)
    assert C == pytest.approx(math.pi * 0.2 / 512) and C == pytest.approx(1.2272e-3, rel=1e-4)


def test_counter_is_the_floor_of_the_true_wheel_angle_in_counts():
    sensor = wheel(line(0.37), **QUIET)
    for k in range(200):
        stamp = seconds_to_ns(0.02 * k)
        ((topic, obs),) = sensor.poll(stamp)
        assert topic == TOPIC_WHEEL and isinstance(obs, EncoderCounts)
        assert obs.counter == math.floor(0.37 * stamp / NS_PER_S / C) % COUNTER_MODULUS
        assert obs.counts_per_rev == 512


@pytest.mark.parametrize(
    ("new", "old", "diff"),
    [
        (5, 65530, 11),
        (65530, 5, -11),
        (0, 65535, 1),
        (65535, 0, -1),
        (100, 100, 0),
        (32767, 0, 32767),
        (32768, 0, -32768),
        (40000, 0, -25536),
    ],
)
def test_signed_16_bit_difference(new, old, diff):
    assert signed_count_difference(new, old) == diff


@pytest.mark.parametrize(("speed", "initial"), [(2.0, 65000), (-2.0, 500)])
def test_wraparound_both_ways_gives_the_signed_distance(speed, initial):
    """Forward from 65000 (across 65535 -> 0) and backward from 500 (across 0 -> 65535):
    the raw counter wraps, the odometry's travel is the true signed travel to one count."""
    vehicle = line(speed)
    w, s, o = make_sensors(
        vehicle, wheel={**QUIET, "initial_count": initial}, steering={"noise_lsb": 0.0}
    )
    raw: list[int] = []
    poll = w.poll

    def tap(stamp):  # type: ignore[no-untyped-def]
        out = poll(stamp)
        raw.append(out[0][1].counter)
        return out

    w.poll = tap  # type: ignore[method-assign]
    poses = drive([s, w], [o], 51)  # 1 s, 2 m, 1630 counts
    jumps = [b - a for a, b in zip(raw, raw[1:], strict=False)]
    assert max(abs(j) for j in jumps) > COUNTER_MODULUS // 2  # the register did wrap
    assert w.counters()["counter_wraps"] == 1
    travel = poses[-1].pose.x - poses[0].pose.x
    assert travel == pytest.approx(speed * 1.0, abs=C)
    assert o.counters()["counter_jumps"] == 0


def _odometry() -> OdometrySensor:
    cfg = OdometryConfig(name="odo", kind="odometry")
    odo = OdometrySensor(cfg, context(None, "odo"))
    odo.consume(TOPIC_STEERING, SteeringReading(0, "steer", 3317, 4.05, 0.0, 1e-3))
    return odo


def _feed(odo: OdometrySensor, counts: list[int]) -> list[float]:
    xs = []
    for k, c in enumerate(counts):
        out = odo.consume(TOPIC_WHEEL, EncoderCounts(seconds_to_ns(0.02 * k), "wheel", c, 512))
        xs.append(out[0][1].pose.x if out else math.nan)
    return xs


@pytest.mark.parametrize("jump", [32768, 40000, -40000, 32769, -32767, 1000])
def test_an_implausible_jump_is_flagged_not_misread(jump):
    """A change of more than half the counter in one sample reads, modulo 2^16, as some
    other signed change; the odometry cannot know which, so any change faster than
    ``max_speed_m_s`` (10 m/s: 163 counts per 20 ms) is counted as a ``counter_jump`` drop,
    not integrated, and the counter resynchronised on its new value."""
    odo = _odometry()
    start = 60000
    glitch = (start + 100 + jump) % COUNTER_MODULUS
    xs = _feed(odo, [start, start + 100, glitch, glitch + 100])
    assert math.isnan(xs[2])  # no pose posted for the anomalous sample
    assert odo.counters()["counter_jumps"] == 1
    assert odo.context.drops.count(source="odo", reason="counter_jump") == 1
    assert xs[1] == pytest.approx(100 * C) and xs[3] == pytest.approx(200 * C)


def test_a_jump_within_the_speed_limit_is_integrated():
    odo = _odometry()
    xs = _feed(odo, [65500, 65500 + 160 - COUNTER_MODULUS])  # 160 counts: 9.8 m/s
    assert xs[1] == pytest.approx(160 * C)
    assert odo.counters()["counter_jumps"] == 0


def test_wheel_samples_before_any_steering_reading_are_counted():
    odo = OdometrySensor(OdometryConfig(name="odo", kind="odometry"), context(None, "odo"))
    assert odo.consume(TOPIC_WHEEL, EncoderCounts(0, "wheel", 7, 512)) == []
    assert odo.context.drops.count(reason="no_steering") == 1


def test_slip_scale_is_drawn_once_per_run_with_the_configured_sigma():
    """eps over 400 seeds: sample variance within the chi-square 99.9 % band, and constant
    through a run."""
    n, sigma = 400, 0.01
    eps = np.array([wheel(line(1.0), seed, slip_sigma=sigma).scale - 1.0 for seed in range(n)])
    lo, hi = _chi2_band(n, 0.001)
    assert lo < float(np.sum(eps**2)) / sigma**2 < hi
    sensor = wheel(line(1.0), 3, slip_sigma=sigma, slip_walk_sigma_m=0.0)
    assert sensor.measured_travel_m(1.0) == pytest.approx(sensor.scale)
    assert sensor.measured_travel_m(2.0) == pytest.approx(2.0 * sensor.scale)


def test_random_walk_slip_grows_as_sqrt_of_distance():
    """After 2 m in 100 steps the walk has variance k_d * 2 m (k_d = sigma_walk^2 / 1 m)."""
    n, sigma_walk = 400, 0.01
    ends = []
    for seed in range(n):
        sensor = wheel(line(1.0), seed, slip_sigma=0.0, slip_walk_sigma_m=sigma_walk)
        for k in range(101):
            end = sensor.measured_travel_m(0.02 * k)
        ends.append(end - 2.0)
    lo, hi = _chi2_band(n, 0.001)
    assert lo < float(np.sum(np.square(ends))) / (sigma_walk**2 * 2.0) < hi


def test_same_seed_same_counts_and_sim_needs_a_vehicle():
    a, b = wheel(line(1.0), 5), wheel(line(1.0), 5)
    stamps = [seconds_to_ns(0.02 * k) for k in range(50)]
    assert [a.poll(t)[0][1] for t in stamps] == [b.poll(t)[0][1] for t in stamps]
    with pytest.raises(ValueError, match="needs a simulated vehicle"):
        wheel(None)


def _chi2_band(n: int, alpha: float) -> tuple[float, float]:
    return chi2_quantile(alpha / 2, n), chi2_quantile(1 - alpha / 2, n)
