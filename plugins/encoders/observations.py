"""Observations of the encoder plugin: the raw wheel-encoder register and the steering
potentiometer read through the 12-bit ADC of the LAB-PC card (thesis 3.4.2)."""

from __future__ import annotations

from dataclasses import dataclass

from framework.observations import Observation

TOPIC_WHEEL = "encoders/wheel"
TOPIC_STEERING = "encoders/steering"


@dataclass(frozen=True, slots=True)
class EncoderCounts(Observation):
    """The incremental wheel encoder's 16-bit counter register at ``stamp_ns``.

    ``counter``: the raw register value, 0..65535 (it wraps both ways, like the hardware);
    ``counts_per_rev``: counts per wheel revolution, so that a consumer can turn count
    differences into wheel angle without knowing the device.
    """

    counter: int = 0
    counts_per_rev: int = 512


@dataclass(frozen=True, slots=True)
class SteeringReading(Observation):
    """The steering potentiometer through the ADC at ``stamp_ns``.

    ``adc_counts``: the 12-bit code, 0..4095; ``volts``: that code in volts (0..5 V);
    ``angle_rad``: the front-wheel angle from the thesis calibration (0 = straight, positive
    left); ``angle_sigma_rad``: the declared 1-sigma error of ``angle_rad`` (ADC noise and
    quantisation), what the odometry's error model uses unless configured otherwise.
    """

    adc_counts: int = 0
    volts: float = 0.0
    angle_rad: float = 0.0
    angle_sigma_rad: float = 0.0
