"""Obstacle avoidance: a reflex on the raw IR ranges that slows and stops the car before it
touches what its own range sensor sees, whatever the route (planner, operator) asks for
(issue 9 item 2; the thesis's robot avoided obstacles in real time from the IR ranges).

Readings: the hit points ``origin + r (cos a, sin a)`` of the newest range observations of
the configured sensor (its sensor views, vehicle frame, as the blackboard delivers them:
never the simulated world). They are kept for ``memory_s`` and carried along with the
vehicle's own motion since their scan (its drive state: over a second what dead reckoning
gives), so an obstacle that leaves the beams while the car turns is not forgotten at once.

Free distance ``d``: how far the rear axle can travel along the arc of the current steering
angle before the footprint (widened by ``lateral_margin_m`` each side for points that are
not already beside the car) meets a hit point; the arc is sampled every ``step_m`` and the
last clear sample counts, so ``d`` errs short by less than one step.

Stopping distance: with the wheel voltage cut, the first-order motor (time constant
``tau``) coasts exactly ``v tau``; ``reaction_s`` adds the latency of the key reaching the
motor. Each simulation step, moving forward, with ``v`` the larger of the actual and the
commanded speed:

- ``v (tau + reaction_s) + margin_m > d``: stop (``init_all``: Speed = 0 V);
- else ``v (tau + reaction_s + slow_horizon_s) + margin_m > d``: press the speed down to the
  fastest Speed level that satisfies it (at least the slowest moving level, 2.5 V).

Backward motion is not guarded: all eight sensors look ahead (within 35 deg of the heading,
Appendix B), so nothing behind the car is ever measured.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from framework.config.references import SENSOR_REFERENCE
from framework.geometry import Pose2D
from framework.observations import RangeObservation
from framework.vehicles import VehicleState
from plugins.vehicle.drive import MOVE_V, SPEED_LEVELS_V, DriveController, dac_output
from plugins.vehicle.drive import speed_for_voltage as _speed_for_voltage

Rect = tuple[float, float, float, float]


class AvoidanceConfig(BaseModel):
    """``vehicle.avoidance``: the reflex on the range sensor (module doc)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    sensor: str = Field(
        "ir",
        description="Name of the range sensor whose views it acts on.",
        json_schema_extra=SENSOR_REFERENCE,
    )
    margin_m: float = Field(
        0.15, ge=0, description="Clearance kept between the footprint and a reading, metres."
    )
    lateral_margin_m: float = Field(
        0.10, ge=0, description="Footprint widened each side for readings ahead, metres."
    )
    reaction_s: float = Field(
        0.05, ge=0, description="Latency from a reading to the motor, seconds (added to tau)."
    )
    slow_horizon_s: float = Field(
        1.0,
        ge=0,
        description="Slow down when a reading is this many seconds beyond the "
        "stopping distance, seconds.",
    )
    memory_s: float = Field(
        1.0, gt=0, description="Readings are kept this long after their scan, seconds."
    )
    step_m: float = Field(0.05, gt=0, le=0.2, description="Sampling of the swept arc, metres.")


def hit_points(obs: RangeObservation) -> np.ndarray:
    """Vehicle-frame points ``(n, 2)`` metres of the valid, finite readings of ``obs``."""
    ok = np.asarray(obs.valid, bool) & np.isfinite(obs.ranges_m)
    r = np.asarray(obs.ranges_m, np.float64)[ok]
    a = np.asarray(obs.angles_rad, np.float64)[ok]
    o = np.asarray(obs.origins_m, np.float64).reshape(-1, 2)[ok]
    return o + r[:, None] * np.column_stack([np.cos(a), np.sin(a)])


def arc_poses(travel_m: np.ndarray, kappa: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rear-axle poses ``(x, y, theta)`` after travelling ``travel_m`` (signed) at constant
    curvature ``kappa`` from the origin heading +x, exact."""
    s = np.asarray(travel_m, np.float64)
    th = kappa * s
    if abs(kappa) < 1e-9:
        return s, np.zeros_like(s), th
    return np.sin(th) / kappa, (1.0 - np.cos(th)) / kappa, th


def free_travel_m(
    points: np.ndarray,
    rect: Rect,
    kappa: float,
    max_m: float,
    step_m: float,
    lateral_margin_m: float = 0.0,
) -> float:
    """How far (m, >= 0) the origin can travel along the arc of curvature ``kappa`` (forward
    if ``max_m > 0``, backward if ``max_m < 0``; the answer has no sign) before the
    footprint ``rect`` (vehicle frame) touches one of ``points`` ``(n, 2)`` (vehicle frame):
    the last clear sample of ``0, step, 2 step, ...`` up to ``|max_m|``. Points inside the
    widened rect (``lateral_margin_m`` each side) at the start are tested against ``rect``
    itself; a point inside ``rect`` at the start gives 0."""
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    n = int(math.ceil(abs(max_m) / step_m))
    if len(pts) == 0 or n == 0:
        return abs(max_m)
    x0, x1, y0, y1 = rect
    reach = math.hypot(max(abs(x0), abs(x1)), max(abs(y0), abs(y1))) + lateral_margin_m
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= reach + abs(max_m) + step_m]
    if len(pts) == 0:
        return abs(max_m)
    beside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0 - lateral_margin_m)
    beside &= pts[:, 1] <= y1 + lateral_margin_m
    widen = np.where(beside, 0.0, lateral_margin_m)
    s = math.copysign(step_m, max_m) * np.arange(n + 1)
    s[-1] = max_m
    ax, ay, th = arc_poses(s, kappa)
    c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
    dx, dy = pts[None, :, 0] - ax[:, None], pts[None, :, 1] - ay[:, None]
    u, v = c * dx + sn * dy, -sn * dx + c * dy
    inside = (u >= x0) & (u <= x1) & (v >= y0 - widen) & (v <= y1 + widen)
    hit = np.flatnonzero(inside.any(axis=1))
    if len(hit) == 0:
        return abs(max_m)
    k = int(hit[0])
    return 0.0 if k == 0 else float(abs(s[k - 1]))


class RangeReflex:
    """The reflex (module doc) for one car: ``rect`` its footprint (vehicle frame),
    ``wheelbase_m``, the motor's ``tau_s`` and ``max_speed_m_s`` (speed at 4.7 V).

    :meth:`act` is called every simulation step after the route has pressed its keys and
    before the drive moves; ``latest_ranges`` (from :meth:`bind`) gives the newest view.
    """

    def __init__(
        self,
        config: AvoidanceConfig,
        rect: Rect,
        wheelbase_m: float,
        tau_s: float,
        max_speed_m_s: float,
    ) -> None:
        self.config = config
        self.rect = rect
        self.wheelbase_m = wheelbase_m
        self.tau_s = tau_s
        self.max_speed_m_s = max_speed_m_s
        self._levels = [v for v in SPEED_LEVELS_V if v >= MOVE_V]
        self._latest: Callable[[str], RangeObservation | None] | None = None
        self._seen_ns: int | None = None
        self._memory: deque[tuple[int, np.ndarray]] = deque()  # (stamp, points in odo frame)
        self.free_m = math.inf
        """The free distance of the last step, metres (inf when not evaluated)."""
        self.interventions = 0
        self.blocked = False
        """True if the reflex stopped the car in the last step."""

    def bind(self, latest_ranges: Callable[[str], RangeObservation | None]) -> None:
        self._latest = latest_ranges

    def speed_of(self, level_v: float) -> float:
        """The wheel speed (m/s, >= 0) a forward Speed level drives at."""
        return _speed_for_voltage(dac_output(abs(level_v)), self.max_speed_m_s)

    def stopping_m(self, speed_m_s: float, extra_s: float = 0.0) -> float:
        """Distance (m) travelled after the stop key at ``speed_m_s``, plus ``extra_s``."""
        return speed_m_s * (self.tau_s + self.config.reaction_s + extra_s) + self.config.margin_m

    def _take_new_view(self, stamp_ns: int, state_at: Callable[[int], Pose2D]) -> None:
        obs = self._latest(self.config.sensor) if self._latest is not None else None
        if obs is not None and obs.stamp_ns != self._seen_ns:
            self._seen_ns = obs.stamp_ns
            try:
                pose = state_at(obs.stamp_ns)
            except ValueError:  # older than the vehicle's history: too old to act on
                pose = None
            if pose is not None:
                self._memory.append((obs.stamp_ns, pose.transform_points(hit_points(obs))))
        keep_ns = round(self.config.memory_s * 1e9)
        while self._memory and self._memory[0][0] < stamp_ns - keep_ns:
            self._memory.popleft()

    def points_now(self, pose: Pose2D) -> np.ndarray:
        """The remembered hit points in the vehicle frame at ``pose``, ``(n, 2)`` metres."""
        if not self._memory:
            return np.empty((0, 2))
        pts = np.vstack([p for _, p in self._memory])
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        dx, dy = pts[:, 0] - pose.x, pts[:, 1] - pose.y
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy])

    def free_distance_m(self, pose: Pose2D, steering_rad: float, max_m: float) -> float:
        """Free travel ahead (m) along the current steering arc, up to ``max_m``."""
        kappa = math.tan(steering_rad) / self.wheelbase_m
        cfg = self.config
        return free_travel_m(
            self.points_now(pose), self.rect, kappa, max_m, cfg.step_m, cfg.lateral_margin_m
        )

    def act(
        self,
        stamp_ns: int,
        state: VehicleState,
        controller: DriveController,
        state_at: Callable[[int], Pose2D],
    ) -> list[str]:
        """One step of the reflex (module doc); returns the commands it gave, for the log."""
        self._take_new_view(stamp_ns, state_at)
        self.blocked = False
        level = controller.speed_v
        v_cmd = self.speed_of(level) if level > 0 else 0.0
        v = max(state.speed_m_s, v_cmd)
        if v <= 1e-6:  # standing, coasting to a stop, or backward: nothing to guard
            self.free_m = math.inf
            return []
        top = self.speed_of(self._levels[-1])
        horizon = self.stopping_m(max(v, top), self.config.slow_horizon_s) + self.config.step_m
        d = self.free_m = self.free_distance_m(state.pose, state.steering_rad, horizon)
        if self.stopping_m(v) > d:
            if level <= 0:
                return []  # already coasting (the motor has no brake) or reversing
            controller.stop()
            self.blocked = True
            self.interventions += 1
            return [f"avoid: stop (free {d:.2f} m at {v:.2f} m/s)"]
        if level <= 0 or self.stopping_m(v_cmd, self.config.slow_horizon_s) <= d:
            return []
        slow_s = self.config.slow_horizon_s
        fits = [lv for lv in self._levels if self.stopping_m(self.speed_of(lv), slow_s) <= d]
        target = fits[-1] if fits else self._levels[0]
        if target >= level:
            return []
        controller.speed_to(target)
        self.interventions += 1
        return [f"avoid: slow to {target:g} V (free {d:.2f} m)"]
