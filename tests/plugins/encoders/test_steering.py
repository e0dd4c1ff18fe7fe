"""The ``steering_pot`` sensor: the thesis calibration (DRIVING.C, THESIS-DATA "Vehicle")
through the 12-bit ADC, its sign convention, saturation and declared noise."""

from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest

from framework.observations import seconds_to_ns
from plugins.encoders.observations import TOPIC_STEERING, SteeringReading
from plugins.encoders.steering import (
    ADC_MAX_CODE,
    PotentiometerCalibration,
    SteeringPotConfig,
    SteeringPotSensor,
)
from tests.plugins.encoders import ArcVehicle, ArcVehicleConfig, chi2_quantile, context

CAL = PotentiometerCalibration()
LSB_V = 5.0 / 4095
HALF_LSB_DEG = 0.5 * LSB_V * 60.0 / (5.0 - 3.1)  # 0.0193 degrees


def through_adc(volts: float) -> float:
    """Degrees the calibration gives for ``volts`` after the ADC."""
    return CAL.angle_deg(CAL.code_volts(CAL.adc_code(volts)))


def pot(steering_deg: float, seed: int = 0, **cfg: object) -> SteeringPotSensor:
    vehicle = ArcVehicle(ArcVehicleConfig(kind="test_arc", steering_deg=steering_deg))
    config = SteeringPotConfig(name="steer", kind="steering_pot", **cfg)  # type: ignore[arg-type]
    return SteeringPotSensor(config, context(vehicle, "steer", seed))


def test_thesis_constants_through_the_adc():
    """3.1 V -> 55 deg, 5.0 V -> 115 deg (code 4095, exact), 4.05 V -> 85 deg = straight;
    the ADC rounds to the nearest code, so at most half an LSB (0.0193 deg) off."""
    assert LSB_V == pytest.approx(1.221e-3, rel=1e-3)
    assert CAL.adc_code(5.0) == ADC_MAX_CODE and through_adc(5.0) == pytest.approx(115.0)
    assert CAL.adc_code(4.05) == 3317 and CAL.adc_code(3.1) == 2539
    assert through_adc(3.1) == pytest.approx(55.0, abs=HALF_LSB_DEG)
    assert through_adc(4.05) == pytest.approx(85.0, abs=HALF_LSB_DEG)
    assert CAL.volts(85.0) == pytest.approx(4.05)
    assert CAL.steering_rad(4.05) == pytest.approx(0.0, abs=1e-15)
    for v in np.linspace(3.1, 5.0, 97):
        assert CAL.angle_deg(v) == pytest.approx((v - 3.1) * 60 / (5.0 - 3.1) + 55)
        assert abs(through_adc(v) - CAL.angle_deg(v)) <= HALF_LSB_DEG + 1e-12


@pytest.mark.parametrize(
    ("steering_deg", "code", "angle_deg"),
    [(0.0, 3317, 85.0), (30.0, 4095, 115.0), (-30.0, 2539, 55.0)],
)
def test_sim_reads_straight_and_both_limits_left_positive(steering_deg, code, angle_deg):
    sensor = pot(steering_deg, noise_lsb=0.0)
    ((topic, obs),) = sensor.poll(seconds_to_ns(0.5))
    assert topic == TOPIC_STEERING and isinstance(obs, SteeringReading)
    assert obs.stamp_ns == seconds_to_ns(0.5) and obs.source == "steer"
    assert obs.adc_counts == code and obs.volts == pytest.approx(code * LSB_V)
    assert math.degrees(obs.angle_rad) == pytest.approx(angle_deg - 85.0, abs=HALF_LSB_DEG)
    assert math.degrees(obs.angle_rad) == pytest.approx(steering_deg, abs=HALF_LSB_DEG)


def test_adc_clips_and_counts_saturation():
    assert CAL.adc_code(6.0) == ADC_MAX_CODE and CAL.adc_code(-1.0) == 0
    sensor = pot(45.0, noise_lsb=0.0)  # beyond the pot's 115 degrees: 5.79 V, clipped
    assert sensor.poll(0)[0][1].adc_counts == ADC_MAX_CODE
    assert sensor.counters() == {"samples": 1, "adc_saturated": 1}


def test_limits_are_configurable():
    sensor = pot(
        10.0,
        noise_lsb=0.0,
        v_min_v=1.0,
        v_max_v=4.0,
        angle_min_deg=60.0,
        angle_max_deg=120.0,
        straight_deg=90.0,
    )
    volts = 1.0 + (100.0 - 60.0) * 3.0 / 60.0  # 100 degrees: 3.0 V
    obs = sensor.poll(0)[0][1]
    assert obs.volts == pytest.approx(volts, abs=LSB_V / 2)
    assert math.degrees(obs.angle_rad) == pytest.approx(10.0, abs=0.5 * LSB_V * 20.0)
    with pytest.raises(pydantic.ValidationError, match="v_min_v < v_max_v"):
        SteeringPotConfig(name="s", kind="steering_pot", v_min_v=5.0, v_max_v=3.0)
    with pytest.raises(pydantic.ValidationError, match="straight_deg"):
        SteeringPotConfig(name="s", kind="steering_pot", straight_deg=120.0)


def test_noise_matches_the_declared_sigma():
    """The declared sigma sqrt(noise^2 + 1/12) LSB in radians is the reading's real error
    (noise plus dithered rounding): 2000 reads, chi-square 99.9 % band; the mean error is
    zero within 4 standard errors."""
    n = 2000
    sensor = pot(7.3, seed=11)
    errors = np.array([sensor.poll(0)[0][1].angle_rad for _ in range(n)]) - math.radians(7.3)
    sigma = sensor.angle_sigma_rad
    assert sigma == pytest.approx(math.sqrt(4 + 1 / 12) * math.radians(LSB_V * 60 / 1.9))
    assert abs(errors.mean()) < 4 * sigma / math.sqrt(n)
    stat = float(np.sum(errors**2)) / sigma**2
    assert chi2_quantile(0.0005, n) < stat < chi2_quantile(0.9995, n)


def test_sim_needs_a_vehicle():
    with pytest.raises(ValueError, match="needs a simulated vehicle"):
        SteeringPotSensor(SteeringPotConfig(name="s", kind="steering_pot"), context(None, "s"))
