"""``ir_rotary``: a single IR rangefinder turning on the spot (thesis 3.4.5, fig. 3.34).

The thesis's "imagined" sensor for its simulation experiment: it rotates at a constant
speed, takes one sample every ``angle_step_deg`` and (by default) reads exact ranges. Its
model p(r|d) is given in YAML. Backend ``sim`` casts the beam into the simulated world.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from framework.observations import RangeObservation, RawReading
from framework.sensor_model_config import SensorModelConfig, build_sensor_model
from framework.sensor_models import RangeSensorModel
from framework.sensors import TOPIC_RANGE, TOPIC_RAW, LogicalSensor, Posting, SensorConfig


class RotaryIRConfig(SensorConfig):
    kind: Literal["ir_rotary"] = Field(description="A rotating single IR rangefinder.")
    backend: Literal["sim"] = Field("sim", description="sim: ray-cast the simulated world.")
    period_s: float = Field(0.01, gt=0, description="Time between two samples, seconds.")
    angle_step_deg: float = Field(5.0, gt=0, le=180, description="Rotation between samples.")
    start_angle_deg: float = Field(0.0, description="Direction of the first sample (vehicle).")
    mount_m: tuple[float, float] = Field((0.0, 0.0), description="Position on the vehicle, m.")
    max_range_m: float = Field(5.0, gt=0, description="No return beyond this range, metres.")
    noise_sigma_m: float = Field(0.0, ge=0, description="Gaussian range noise (0: exact).")
    model: SensorModelConfig = Field(description="The declared sensor model p(r|d).")

    @property
    def samples_per_turn(self) -> float:
        return 360.0 / self.angle_step_deg


class RotaryIRSensor(LogicalSensor):
    """One beam per sample, turning by ``angle_step_deg`` each period."""

    kind = "ir_rotary"
    Config = RotaryIRConfig
    posts = (TOPIC_RAW, TOPIC_RANGE)

    def __init__(self, config: RotaryIRConfig, context) -> None:  # type: ignore[no-untyped-def]
        super().__init__(config, context)
        if context.world is None:
            raise ValueError(
                f"sensor {config.name!r}: backend 'sim' needs a 'world' in the pipeline"
            )
        self._model = build_sensor_model(config.model, context.grid_resolution_m)
        self._sample = 0

    def sensor_model(self) -> RangeSensorModel:
        return self._model

    def _angle(self, sample: int) -> float:
        cfg: RotaryIRConfig = self.config
        return math.radians(cfg.start_angle_deg + sample * cfg.angle_step_deg)

    def mounting(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([self.config.mount_m], dtype=np.float64), np.array([self._angle(0)])

    def poll(self, stamp_ns: int) -> list[Posting]:
        cfg: RotaryIRConfig = self.config
        angle_v = self._angle(self._sample)
        self._sample += 1
        pose = self.context.true_pose(stamp_ns)
        origin = pose.transform_points(np.array([cfg.mount_m]))
        assert self.context.world is not None
        r = float(
            self.context.world.raycast(origin, np.array([pose.theta + angle_v]), cfg.max_range_m)[0]
        )
        if cfg.noise_sigma_m > 0 and math.isfinite(r):
            r = max(0.0, r + float(self.context.rng.normal(0.0, cfg.noise_sigma_m)))
        valid = math.isfinite(r) and r <= cfg.max_range_m
        reading = r if valid else cfg.max_range_m
        obs = RangeObservation(
            stamp_ns,
            self.name,
            origins_m=np.array([cfg.mount_m], dtype=np.float64),
            angles_rad=np.array([angle_v]),
            ranges_m=np.array([reading]),
            valid=np.array([valid]),
        )
        raw = RawReading(stamp_ns, self.name, values=np.array([reading]), units="m")
        return [(TOPIC_RAW, raw), (TOPIC_RANGE, obs)]
