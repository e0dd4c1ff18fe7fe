"""Planner configuration (issue 9 item 1; thesis 3.3.3 d): weights, inflation, smoothing.

The path cost weighs distance against the occupancy probabilities crossed (3.3.3 d). In
gridfuse it is the line integral, along the path, of ``1 + c(x)`` per metre, where ``c`` is
the *penalty* of the cell holding ``x`` (see :mod:`framework.planning.cost_map`):
``occupancy_weight * P(occ)`` in a decided-empty cell, ``unknown_cost_per_m`` in an
unknown one, infinite (forbidden) in a decided-occupied cell or one within the inflation
radius of it.

Inflation radius (``inflation: half_width``, the default): the half-width of the footprint,
0.36 m. The planner plans the path of one point, the centre of the rear axle (the point
pure pursuit tracks, ``plugins/vehicle/routes.py``), which lies on the vehicle's centre
line. Driving straight, the body sweeps a strip of exactly the half-width either side of
that line, so no smaller disc keeps the sides clear; the disc that contains the whole
footprint in every heading (``circumscribed``: 1.16 m about the rear axle, whose front
corners are 1.10 m ahead) would close the room's 1.0 m door and every gap under 2.3 m.
What half-width does not guarantee: the overhangs (front 0.20 m beyond the front axle, rear
0.20 m behind the rear axle) and the outer front corner's swing in a turn can still touch
an obstacle; the reflex layer on the IR ranges (issue 9 item 2) is what stops the car then.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

# The car-like vehicle's figures (plugins/vehicle/kinematics.py), repeated because the
# framework does not import plugins; tests/framework/planning checks they still agree.
FOOTPRINT_M = (1.30, 0.72)  # length, width (3.4.1)
REAR_OVERHANG_M = 0.20
WHEELBASE_M = 0.90
MAX_STEERING_DEG = 30.0

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)

DEFAULT_MIN_TURNING_RADIUS_M = WHEELBASE_M / math.tan(math.radians(MAX_STEERING_DEG))
"""``L / tan(delta_max)`` = 0.90 m / tan 30 deg = 1.559 m: the rear axle's tightest circle."""


def half_width_radius_m(width_m: float = FOOTPRINT_M[1]) -> float:
    """Half the footprint's width, metres (0.36 m for the thesis's 72 cm, 3.4.1)."""
    return 0.5 * width_m


def circumscribed_radius_m(
    length_m: float = FOOTPRINT_M[0],
    width_m: float = FOOTPRINT_M[1],
    rear_overhang_m: float = REAR_OVERHANG_M,
) -> float:
    """Radius (m) of the smallest disc about the rear axle holding the whole footprint in
    every heading: the distance to its farthest corner (1.157 m for 1.30 x 0.72 m)."""
    front, side = length_m - rear_overhang_m, 0.5 * width_m
    return math.hypot(max(front, rear_overhang_m), side)


class PlannerConfig(BaseModel):
    """How the planner weighs, forbids and smooths (module doc: the cost in metres)."""

    model_config = STRICT
    occupancy_weight: float = Field(
        4.0,
        ge=0,
        description="w: extra cost per metre travelled through a cell of P(occ) = 1 "
        "(metres of detour per metre); a decided-empty cell costs 1 + w P(occ) per metre.",
    )
    unknown_cost_per_m: float = Field(
        2.0,
        ge=0,
        description="Extra cost per metre travelled through an unknown cell, replacing "
        "w P(occ) there (so 1 + unknown_cost_per_m per metre).",
    )
    inflation: Literal["half_width", "circumscribed"] = Field(
        "half_width",
        description="Disc the decided-occupied cells are inflated by (module doc: why).",
    )
    inflation_radius_m: float | None = Field(
        None, ge=0, description="Explicit inflation radius, metres; overrides `inflation`."
    )
    footprint_m: tuple[float, float] = Field(
        FOOTPRINT_M, description="Vehicle length, width, metres (3.4.1: 1.30 x 0.72)."
    )
    rear_overhang_m: float = Field(
        REAR_OVERHANG_M, ge=0, description="Rear bumper to the rear axle, metres."
    )
    min_turning_radius_m: float = Field(
        DEFAULT_MIN_TURNING_RADIUS_M,
        gt=0,
        description="R_min of the rear axle, metres (default L / tan 30 deg = 1.559).",
    )
    fillet_radius_m: float | None = Field(
        None,
        gt=0,
        description="Preferred corner arc radius, metres (>= R_min); None: R_min. A corner "
        "that cannot take it is tried at R_min.",
    )
    arc_step_m: float = Field(
        0.1, gt=0, description="Longest chord between waypoints along a corner arc, metres."
    )
    smooth: bool = Field(True, description="Shortcut and fillet the cell path.")

    def inflation_m(self) -> float:
        """The inflation radius in metres that this configuration selects."""
        if self.inflation_radius_m is not None:
            return self.inflation_radius_m
        length, width = self.footprint_m
        if self.inflation == "half_width":
            return half_width_radius_m(width)
        return circumscribed_radius_m(length, width, self.rear_overhang_m)
