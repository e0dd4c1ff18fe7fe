"""The core plugin: registered through the ``gridfuse.plugins`` entry point like any other.

Provides the ``global_grid`` and ``opinion_pool`` fusion strategies, the ``map``, ``band``
and ``threshold`` decision rules, the ``static`` vehicle, the ``true_pose`` sensor
(ground-truth localisation of a simulated vehicle: the pose track when dead reckoning is not
part of the experiment) and the ``scanner`` sensor (a simulated dense scanning rangefinder,
``framework/sim/scanner.py``).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from framework.decisions import BUILTIN_DECISION_RULES
from framework.fusion.global_grid import GlobalGridFusion
from framework.fusion.opinion_pool import OpinionPoolFusion
from framework.hookspecs import hookimpl
from framework.observations import PoseObservation
from framework.sensors import TOPIC_POSE, LogicalSensor, Posting, SensorConfig
from framework.sim.scanner import ScannerSensor
from framework.vehicles import StaticVehicle


class TruePoseConfig(SensorConfig):
    kind: Literal["true_pose"] = Field(description="Posts the simulated vehicle's true pose.")
    position_sigma_m: float = Field(0.0, ge=0, description="Noise added to x and y, metres.")
    heading_sigma_deg: float = Field(0.0, ge=0, description="Noise added to heading, degrees.")


class TruePoseSensor(LogicalSensor):
    """Ground-truth localisation (simulation only), optionally with Gaussian noise; posts on
    ``pose`` with the matching diagonal covariance."""

    kind = "true_pose"
    Config = TruePoseConfig
    posts = (TOPIC_POSE,)

    def poll(self, stamp_ns: int) -> list[Posting]:
        cfg: TruePoseConfig = self.config
        pose = self.context.true_pose(stamp_ns)
        sp, sh = cfg.position_sigma_m, np.radians(cfg.heading_sigma_deg)
        if sp > 0 or sh > 0:
            n = self.context.rng.normal(size=3) * np.array([sp, sp, sh])
            pose = type(pose)(pose.x + n[0], pose.y + n[1], pose.theta + n[2])
        cov = np.diag([sp**2, sp**2, sh**2])
        return [(TOPIC_POSE, PoseObservation(stamp_ns, self.name, pose, cov))]


@hookimpl
def gridfuse_register_sensors(registry: Any) -> None:
    registry.add(TruePoseSensor)
    registry.add(ScannerSensor)


@hookimpl
def gridfuse_register_vehicles(registry: Any) -> None:
    registry.add(StaticVehicle)


@hookimpl
def gridfuse_register_fusion_strategies(registry: Any) -> None:
    registry.add(GlobalGridFusion)
    registry.add(OpinionPoolFusion)


@hookimpl
def gridfuse_register_decision_rules(registry: Any) -> None:
    for rule in BUILTIN_DECISION_RULES:
        registry.add(rule)
