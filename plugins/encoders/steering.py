"""``steering_pot``: the front-wheel angle, read by the absolute potentiometer encoder
through the LAB-PC card's 12-bit ADC (thesis 3.4.1-3.4.2, Appendix B DRIVING.C).

The thesis's calibration (DRIVING.C) maps the feedback voltage to the steering angle:

    angle_deg = (V - Vmin) * 60 / (Vmax - Vmin) + 55,   Vmin = 3.1 V, Vmax = 5.0 V

so the wheels turn over 55..115 degrees with 85 degrees straight ahead, i.e. 4.05 V. gridfuse
reads angles above 85 degrees as steering left (positive ``steering_rad``, the framework's
CCW convention, like the IR directions of THESIS-DATA where larger angles point left).
All five constants are configurable; the 60-degree span is ``angle_max_deg - angle_min_deg``.

The ADC (ACH0) converts 0..5 V to codes 0..4095: ``code = round(V / LSB)`` clipped to
0..4095, ``LSB = 5 V / 4095`` = 1.221 mV, i.e. 0.0386 degrees of steering. Backend ``sim``
inverts the calibration on the vehicle's true ``steering_rad``, adds Gaussian noise of
``noise_lsb`` LSB (default 2) before the conversion and posts :class:`SteeringReading` on
``encoders/steering``, with the calibrated angle and its declared 1-sigma error
``sqrt(noise_lsb^2 + 1/12) * LSB * (angle span / voltage span)`` (noise plus the uniform
rounding error of the ADC; with at least ~0.5 LSB of noise the rounding is dithered, so the
two are independent and unbiased).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from pydantic import Field, model_validator

from framework.sensors import LogicalSensor, Posting, SensorConfig, SensorContext
from plugins.encoders.observations import TOPIC_STEERING, SteeringReading

ADC_BITS = 12
ADC_MAX_CODE = (1 << ADC_BITS) - 1
THESIS_V_MIN_V = 3.1
THESIS_V_MAX_V = 5.0
THESIS_ANGLE_MIN_DEG = 55.0
THESIS_ANGLE_MAX_DEG = 115.0
THESIS_STRAIGHT_DEG = 85.0
DEFAULT_FULL_SCALE_V = 5.0
DEFAULT_NOISE_LSB = 2.0
DEFAULT_PERIOD_S = 0.02


@dataclass(frozen=True, slots=True)
class PotentiometerCalibration:
    """The thesis mapping between feedback volts and steering angle (DRIVING.C) and the ADC.

    ``v_min_v``/``v_max_v``: volts at ``angle_min_deg``/``angle_max_deg``; ``straight_deg``:
    the angle at which the vehicle drives straight; ``full_scale_v``: the ADC's input range.
    """

    v_min_v: float = THESIS_V_MIN_V
    v_max_v: float = THESIS_V_MAX_V
    angle_min_deg: float = THESIS_ANGLE_MIN_DEG
    angle_max_deg: float = THESIS_ANGLE_MAX_DEG
    straight_deg: float = THESIS_STRAIGHT_DEG
    full_scale_v: float = DEFAULT_FULL_SCALE_V

    @property
    def lsb_v(self) -> float:
        """One ADC step in volts: ``full_scale_v / 4095``."""
        return self.full_scale_v / ADC_MAX_CODE

    @property
    def deg_per_volt(self) -> float:
        return (self.angle_max_deg - self.angle_min_deg) / (self.v_max_v - self.v_min_v)

    def angle_deg(self, volts: float) -> float:
        """The thesis formula: potentiometer angle (degrees) from the feedback voltage."""
        return (volts - self.v_min_v) * self.deg_per_volt + self.angle_min_deg

    def volts(self, angle_deg: float) -> float:
        """The inverse of :meth:`angle_deg`: the feedback voltage at ``angle_deg``."""
        return (angle_deg - self.angle_min_deg) / self.deg_per_volt + self.v_min_v

    def steering_rad(self, volts: float) -> float:
        """Front-wheel angle in radians (0 straight, positive left) from volts."""
        return math.radians(self.angle_deg(volts) - self.straight_deg)

    def volts_for_steering(self, steering_rad: float) -> float:
        return self.volts(self.straight_deg + math.degrees(steering_rad))

    def adc_code(self, volts: float) -> int:
        """The 12-bit code of ``volts`` (rounded to the nearest step, clipped to 0..4095)."""
        return min(ADC_MAX_CODE, max(0, round(volts / self.lsb_v)))

    def code_volts(self, code: int) -> float:
        return code * self.lsb_v

    def angle_sigma_rad(self, noise_lsb: float) -> float:
        """Declared 1-sigma error of a reading's angle: noise and ADC rounding, radians."""
        lsb_rad = math.radians(self.lsb_v * self.deg_per_volt)
        return math.sqrt(noise_lsb * noise_lsb + 1.0 / 12.0) * lsb_rad


class SteeringPotConfig(SensorConfig):
    kind: Literal["steering_pot"] = Field(description="Steering potentiometer via 12-bit ADC.")
    backend: Literal["sim"] = Field("sim", description="sim: the simulated vehicle's steering.")
    period_s: float = Field(
        DEFAULT_PERIOD_S, gt=0, description="Time between two ADC reads, seconds (50 Hz)."
    )
    v_min_v: float = Field(THESIS_V_MIN_V, description="Feedback volts at angle_min_deg.")
    v_max_v: float = Field(THESIS_V_MAX_V, description="Feedback volts at angle_max_deg.")
    angle_min_deg: float = Field(THESIS_ANGLE_MIN_DEG, description="Angle at v_min_v, deg.")
    angle_max_deg: float = Field(THESIS_ANGLE_MAX_DEG, description="Angle at v_max_v, deg.")
    straight_deg: float = Field(THESIS_STRAIGHT_DEG, description="Angle driving straight, deg.")
    full_scale_v: float = Field(DEFAULT_FULL_SCALE_V, gt=0, description="ADC input range, V.")
    noise_lsb: float = Field(
        DEFAULT_NOISE_LSB, ge=0, description="1-sigma Gaussian noise before the ADC, in LSB."
    )

    @model_validator(mode="after")
    def _ordered_limits(self) -> SteeringPotConfig:
        if not 0 <= self.v_min_v < self.v_max_v <= self.full_scale_v:
            raise ValueError(
                f"need 0 <= v_min_v < v_max_v <= full_scale_v, got {self.v_min_v}, "
                f"{self.v_max_v}, {self.full_scale_v}"
            )
        if not self.angle_min_deg < self.straight_deg < self.angle_max_deg:
            raise ValueError(
                f"need angle_min_deg < straight_deg < angle_max_deg, got {self.angle_min_deg}, "
                f"{self.straight_deg}, {self.angle_max_deg}"
            )
        return self

    def calibration(self) -> PotentiometerCalibration:
        return PotentiometerCalibration(
            self.v_min_v,
            self.v_max_v,
            self.angle_min_deg,
            self.angle_max_deg,
            self.straight_deg,
            self.full_scale_v,
        )


class SteeringPotSensor(LogicalSensor):
    """Posts :class:`SteeringReading` on ``encoders/steering`` every period."""

    kind = "steering_pot"
    Config = SteeringPotConfig
    posts = (TOPIC_STEERING,)

    def __init__(self, config: SteeringPotConfig, context: SensorContext) -> None:
        super().__init__(config, context)
        if context.vehicle is None:
            raise ValueError(
                f"sensor {config.name!r}: backend 'sim' needs a simulated vehicle to read"
            )
        self._vehicle = context.vehicle
        self.calibration = config.calibration()
        self.angle_sigma_rad = self.calibration.angle_sigma_rad(config.noise_lsb)
        self._noise_v = config.noise_lsb * self.calibration.lsb_v
        self._samples = 0
        self._saturated = 0

    def read(self, steering_rad: float) -> tuple[int, float, float]:
        """The ADC code, its volts and the calibrated angle (rad) for a true front-wheel
        angle ``steering_rad``, with noise drawn from the sensor's generator."""
        cal = self.calibration
        volts = cal.volts_for_steering(steering_rad)
        if self._noise_v > 0.0:
            volts += self._noise_v * float(self.context.rng.standard_normal())
        code = cal.adc_code(volts)
        if code == 0 or code == ADC_MAX_CODE:
            self._saturated += 1
        v = cal.code_volts(code)
        return code, v, cal.steering_rad(v)

    def poll(self, stamp_ns: int) -> list[Posting]:
        code, volts, angle = self.read(self._vehicle.state(stamp_ns).steering_rad)
        self._samples += 1
        obs = SteeringReading(stamp_ns, self.name, code, volts, angle, self.angle_sigma_rad)
        return [(TOPIC_STEERING, obs)]

    def counters(self) -> dict[str, int]:
        """``samples``; ``adc_saturated``: reads at code 0 or 4095 (the angle is a bound)."""
        return {"samples": self._samples, "adc_saturated": self._saturated}
