"""``wheel_encoder``: the incremental encoder on the driven rear wheels (thesis 3.4.1).

The thesis's vehicle recovers its position by dead reckoning from "an incremental wheel
encoder" on the rear (driven) wheels; the thesis gives neither its resolution nor its
counter width, so gridfuse chooses and documents them: ``counts_per_rev`` = 512 on a wheel of
``wheel_diameter_m`` = 0.20 m (1.227 mm per count) and a 16-bit up/down counter register that
wraps both ways (65535 + 1 -> 0, 0 - 1 -> 65535). Each sample posts the raw register value,
as the hardware would present it, on ``encoders/wheel``.

Backend ``sim`` reads ``wheel_travel_m`` from the simulated vehicle's true state (the signed
distance the rear-axle midpoint has rolled) and degrades it with wheel slip:

- a per-run scale error: measured travel = ``(1 + eps) * travel`` with
  ``eps ~ N(0, slip_sigma^2)`` drawn once (tyre radius, load, calibration);
- a per-sample random walk: each sample adds ``w_k ~ N(0, k_d * |ds_k|)`` with
  ``k_d = slip_walk_sigma_m^2 / 1 m``, ``ds_k`` the true travel since the last sample (so the
  slip accumulated over a distance ``s`` has standard deviation ``slip_walk_sigma_m *
  sqrt(s / 1 m)``);
- quantisation: the counter holds ``floor(measured travel / metres per count)``.

The ``odometry`` sensor's default error model uses the same two slip parameters (the
constants below), so a default pipeline's posted covariance is that of its encoders.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from framework.sensors import LogicalSensor, Posting, SensorConfig, SensorContext
from plugins.encoders.observations import TOPIC_WHEEL, EncoderCounts

COUNTER_BITS = 16
COUNTER_MODULUS = 1 << COUNTER_BITS
"""The counter register wraps modulo 2^16 = 65536."""

DEFAULT_COUNTS_PER_REV = 512
DEFAULT_WHEEL_DIAMETER_M = 0.20
DEFAULT_PERIOD_S = 0.02
DEFAULT_SLIP_SIGMA = 0.005
"""1-sigma of the per-run scale error eps (0.5 %)."""
DEFAULT_SLIP_WALK_SIGMA_M = 0.005
"""1-sigma of the random-walk slip after 1 m of travel, metres (5 mm / sqrt(m))."""


def metres_per_count(wheel_diameter_m: float, counts_per_rev: int) -> float:
    """Distance the wheel rolls per encoder count, metres: ``pi * D / counts_per_rev``."""
    return math.pi * wheel_diameter_m / counts_per_rev


def signed_count_difference(new: int, old: int) -> int:
    """``new - old`` of two 16-bit counter values as a signed 16-bit number, in
    ``[-32768, 32767]``: right across the wrap in both directions as long as the true
    change is smaller than half the counter range."""
    half = COUNTER_MODULUS >> 1
    return ((new - old + half) & (COUNTER_MODULUS - 1)) - half


class WheelEncoderConfig(SensorConfig):
    kind: Literal["wheel_encoder"] = Field(description="Incremental encoder, driven wheels.")
    backend: Literal["sim"] = Field("sim", description="sim: the simulated vehicle's travel.")
    period_s: float = Field(
        DEFAULT_PERIOD_S, gt=0, description="Time between two counter reads, seconds (50 Hz)."
    )
    counts_per_rev: int = Field(
        DEFAULT_COUNTS_PER_REV, ge=1, le=16384, description="Counts per wheel revolution."
    )
    wheel_diameter_m: float = Field(
        DEFAULT_WHEEL_DIAMETER_M, gt=0, description="Diameter of the encoded wheel, metres."
    )
    initial_count: int = Field(
        0, ge=0, lt=COUNTER_MODULUS, description="Counter register value at power-on."
    )
    slip_sigma: float = Field(
        DEFAULT_SLIP_SIGMA, ge=0, lt=0.2, description="1-sigma per-run scale error (fraction)."
    )
    slip_walk_sigma_m: float = Field(
        DEFAULT_SLIP_WALK_SIGMA_M,
        ge=0,
        description="1-sigma random-walk slip after 1 m of travel, metres (grows as sqrt).",
    )


class WheelEncoderSensor(LogicalSensor):
    """Posts :class:`EncoderCounts` (the raw 16-bit counter) on ``encoders/wheel``."""

    kind = "wheel_encoder"
    Config = WheelEncoderConfig
    posts = (TOPIC_WHEEL,)

    def __init__(self, config: WheelEncoderConfig, context: SensorContext) -> None:
        super().__init__(config, context)
        if context.vehicle is None:
            raise ValueError(
                f"sensor {config.name!r}: backend 'sim' needs a simulated vehicle to read"
            )
        self._vehicle = context.vehicle
        self._m_per_count = metres_per_count(config.wheel_diameter_m, config.counts_per_rev)
        rng = context.rng
        self.scale = 1.0 + (config.slip_sigma * float(rng.standard_normal()))
        """This run's ``1 + eps`` (drawn once, before any sample)."""
        self._k_d = config.slip_walk_sigma_m**2  # variance per metre travelled, m^2 / m
        self._walk_m = 0.0
        self._last_travel_m: float | None = None
        self._last_turns: int | None = None
        self._samples = 0
        self._wraps = 0

    @property
    def metres_per_count(self) -> float:
        return self._m_per_count

    def measured_travel_m(self, travel_m: float) -> float:
        """Advance the slip model to the true ``travel_m`` and return the measured travel."""
        last = self._last_travel_m
        if last is not None and self._k_d > 0.0:
            ds = abs(travel_m - last)
            if ds > 0.0:
                self._walk_m += math.sqrt(self._k_d * ds) * float(
                    self.context.rng.standard_normal()
                )
        self._last_travel_m = travel_m
        return self.scale * travel_m + self._walk_m

    def poll(self, stamp_ns: int) -> list[Posting]:
        cfg: WheelEncoderConfig = self.config
        travel = self._vehicle.state(stamp_ns).wheel_travel_m
        total = cfg.initial_count + math.floor(self.measured_travel_m(travel) / self._m_per_count)
        turns = total // COUNTER_MODULUS
        if self._last_turns is not None and turns != self._last_turns:
            self._wraps += abs(turns - self._last_turns)
        self._last_turns = turns
        self._samples += 1
        obs = EncoderCounts(stamp_ns, self.name, total % COUNTER_MODULUS, cfg.counts_per_rev)
        return [(TOPIC_WHEEL, obs)]

    def counters(self) -> dict[str, int]:
        return {"samples": self._samples, "counter_wraps": self._wraps}
