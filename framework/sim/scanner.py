"""``scanner``: a simulated scanning rangefinder, the dense sensor of issue 7.

A 2D laser-scanner-like sensor (not in the thesis, whose IR array has eight beams): every
``period_s`` it casts ``beams`` rays evenly over ``fov_deg`` from its mount on the vehicle
into the simulated world and posts one sensor view of all of them, with Gaussian range noise
``noise_sigma_m``; rays without a hit within ``max_range_m`` are posted as no return. The
declared model defaults to a Gaussian of the same sigma (3 sigma either side, at least one
bin). It exists to load the whole pipeline (``pipelines/scanner.yaml``: 360 beams at 10 Hz)
with the work a real dense sensor brings, so that the time spent around the kernels shows.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from framework.observations import RangeObservation
from framework.sensor_model_config import SensorModelConfig, build_sensor_model
from framework.sensor_models import GaussianRangeModel, RangeSensorModel
from framework.sensors import TOPIC_RANGE, LogicalSensor, Posting, SensorConfig


class ScannerConfig(SensorConfig):
    kind: Literal["scanner"] = Field(description="A simulated scanning rangefinder (sim only).")
    period_s: float = Field(0.1, gt=0, description="Time between two scans, seconds (10 Hz).")
    beams: int = Field(360, ge=1, le=100_000, description="Rays per scan.")
    fov_deg: float = Field(360.0, gt=0, le=360, description="Field of view, degrees.")
    mount_m: tuple[float, float] = Field((0.0, 0.0), description="Position on the vehicle, m.")
    heading_deg: float = Field(0.0, description="Direction of the middle ray (vehicle frame).")
    max_range_m: float = Field(5.0, gt=0, description="No return beyond this range, metres.")
    noise_sigma_m: float = Field(0.02, ge=0, description="Gaussian range noise, metres.")
    model: SensorModelConfig | None = Field(
        None, description="Declared p(r|d); null: a Gaussian of noise_sigma_m (or one bin)."
    )


class ScannerSensor(LogicalSensor):
    """Posts one :class:`RangeObservation` of ``beams`` rays per scan on ``range``."""

    kind = "scanner"
    Config = ScannerConfig
    posts = (TOPIC_RANGE,)

    def __init__(self, config: ScannerConfig, context) -> None:  # type: ignore[no-untyped-def]
        super().__init__(config, context)
        if context.world is None:
            raise ValueError(f"sensor {config.name!r}: a scanner needs a 'world' in the pipeline")
        q = context.grid_resolution_m
        self._model: RangeSensorModel = (
            GaussianRangeModel(config.noise_sigma_m, bin_width_m=q)
            if config.model is None
            else build_sensor_model(config.model, q)
        )
        fov = math.radians(config.fov_deg)
        n = config.beams
        # a full circle does not repeat its first ray at the end
        step = fov / n if config.fov_deg == 360.0 else (fov / (n - 1) if n > 1 else 0.0)
        first = math.radians(config.heading_deg) - (0.0 if config.fov_deg == 360.0 else fov / 2)
        self._angles = first + step * np.arange(n)
        self._origins = np.repeat(np.array([config.mount_m], dtype=np.float64), n, axis=0)

    def sensor_model(self) -> RangeSensorModel:
        return self._model

    def mounting(self) -> tuple[np.ndarray, np.ndarray]:
        return self._origins, self._angles

    def poll(self, stamp_ns: int) -> list[Posting]:
        cfg: ScannerConfig = self.config
        pose = self.context.true_pose(stamp_ns)
        origin = pose.transform_points(np.array([cfg.mount_m], dtype=np.float64))[0]
        assert self.context.world is not None
        r = self.context.world.raycast(origin, pose.theta + self._angles, cfg.max_range_m)
        valid = np.isfinite(r)
        if cfg.noise_sigma_m > 0:
            r = np.where(valid, r + self.context.rng.normal(0.0, cfg.noise_sigma_m, len(r)), r)
            r = np.maximum(r, 0.0)
        ranges = np.where(valid, r, cfg.max_range_m)
        obs = RangeObservation(
            stamp_ns,
            self.name,
            origins_m=self._origins,
            angles_rad=self._angles,
            ranges_m=ranges,
            valid=valid,
        )
        return [(TOPIC_RANGE, obs)]
