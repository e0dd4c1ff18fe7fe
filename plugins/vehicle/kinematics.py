"""Kinematics of the thesis's car-like vehicle (3.4.1): a bicycle model about the rear axle.

The vehicle frame has its origin at the centre of the rear (driven) axle, x forward, y left.
The thesis gives the outline (130 cm x 72 cm, 3.4.1) but not the wheelbase nor where the
axles sit; gridfuse chooses a wheelbase of 0.90 m with the rear axle 0.20 m ahead of the
rear bumper, so the front axle is 0.20 m behind the front bumper (symmetric overhangs).

Over a step of travel ``ds`` at constant curvature ``kappa = tan(delta) / L`` the pose moves
exactly along a circular arc (a straight line when ``kappa = 0``); :func:`arc_step` uses the
chord form ``2 sin(dth/2) / kappa`` so the straight-line limit is continuous and exact.

The driven wheels follow a first-order motor (time constant ``tau``) towards the commanded
speed; :class:`MotionSegment` is the exact closed form of one simulation step: speed,
distance and steering as functions of the time into the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from framework.geometry import Pose2D, wrap_angle

WHEELBASE_M = 0.90  # chosen: not in the thesis (3.4.1 gives only the outline)
FOOTPRINT_M = (1.30, 0.72)  # length, width: "overall dimensions 130 cm x 72 cm" (3.4.1)
REAR_OVERHANG_M = 0.20  # chosen: rear bumper to rear axle
MAX_STEERING_DEG = 30.0  # pot range 55..115 deg about 85 = straight (DRIVING.C)


def curvature(steering_rad: float, wheelbase_m: float = WHEELBASE_M) -> float:
    """Path curvature (1/m) of the rear axle for front-wheel angle ``steering_rad`` (+ left)."""
    return math.tan(steering_rad) / wheelbase_m


def turning_radius(steering_rad: float, wheelbase_m: float = WHEELBASE_M) -> float:
    """Signed radius ``R = L / tan(delta)`` of the rear axle's circle, metres (inf if straight)."""
    t = math.tan(steering_rad)
    return math.inf if t == 0.0 else wheelbase_m / t


def _sinc(a: float) -> float:
    """``sin(a) / a`` without cancellation near 0."""
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


def arc_step(pose: Pose2D, ds_m: float, kappa_per_m: float) -> Pose2D:
    """The rear-axle pose after travelling ``ds_m`` (signed: negative is backward) at
    constant curvature ``kappa_per_m``: exact, ``x += R (sin(th + dth) - sin th)`` etc.,
    written as a chord of length ``ds sinc(dth/2)`` along ``th + dth/2``."""
    dth = kappa_per_m * ds_m
    chord = ds_m * _sinc(0.5 * dth)
    mid = pose.theta + 0.5 * dth
    return Pose2D(
        pose.x + chord * math.cos(mid), pose.y + chord * math.sin(mid), wrap_angle(pose.theta + dth)
    )


def footprint_rect(
    length_m: float = FOOTPRINT_M[0],
    width_m: float = FOOTPRINT_M[1],
    rear_overhang_m: float = REAR_OVERHANG_M,
) -> tuple[float, float, float, float]:
    """The footprint in the vehicle frame: ``x_min, x_max, y_min, y_max`` metres."""
    return (-rear_overhang_m, length_m - rear_overhang_m, -0.5 * width_m, 0.5 * width_m)


def footprint_corners(pose: Pose2D, rect: tuple[float, float, float, float]) -> np.ndarray:
    """The footprint's corners ``(4, 2)`` in world metres (CCW from rear right)."""
    x0, x1, y0, y1 = rect
    local = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=np.float64)
    return pose.transform_points(local)


def lag_speed(v0: float, v_cmd: float, tau_s: float, t_s: float) -> float:
    """Speed (m/s) ``t_s`` into a first-order response from ``v0`` towards ``v_cmd``."""
    if tau_s <= 0.0:
        return v_cmd
    return v_cmd + (v0 - v_cmd) * math.exp(-t_s / tau_s)


def lag_distance(v0: float, v_cmd: float, tau_s: float, t_s: float) -> float:
    """Distance (m, signed) rolled in ``t_s`` by the first-order response: its exact
    integral ``v_cmd t + (v0 - v_cmd) tau (1 - exp(-t / tau))``."""
    if tau_s <= 0.0:
        return v_cmd * t_s
    return v_cmd * t_s + (v0 - v_cmd) * tau_s * -math.expm1(-t_s / tau_s)


@dataclass(frozen=True, slots=True)
class MotionSegment:
    """The drive's motion over one simulation step, exact in closed form.

    ``v0_m_s`` the wheel speed at the start, ``v_cmd_m_s`` the speed the motor voltage asks
    for, ``tau_s`` the motor time constant; ``steer0_deg`` the potentiometer angle at the
    start (85 = straight), turning at ``rate_deg_s`` (signed, + left) between the stops
    ``limits_deg``. The pose uses one curvature for the whole step, from the mean of the
    start and end steering angles: exact when the steering does not move.
    """

    v0_m_s: float
    v_cmd_m_s: float
    tau_s: float
    steer0_deg: float
    rate_deg_s: float
    limits_deg: tuple[float, float]
    duration_s: float

    def speed(self, t_s: float) -> float:
        return lag_speed(self.v0_m_s, self.v_cmd_m_s, self.tau_s, t_s)

    def distance(self, t_s: float) -> float:
        return lag_distance(self.v0_m_s, self.v_cmd_m_s, self.tau_s, t_s)

    def steering_deg(self, t_s: float) -> float:
        lo, hi = self.limits_deg
        return min(hi, max(lo, self.steer0_deg + self.rate_deg_s * t_s))

    def kappa(self, wheelbase_m: float, straight_deg: float) -> float:
        """The step's curvature (1/m) from its mean steering angle."""
        mean = 0.5 * (self.steer0_deg + self.steering_deg(self.duration_s))
        return curvature(math.radians(mean - straight_deg), wheelbase_m)
