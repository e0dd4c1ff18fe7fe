"""``car_like``: the thesis's four-wheel vehicle (3.4.1), simulated through its drive (3.4.2).

The pose is the rear-axle centre (x forward, y left; see :mod:`plugins.vehicle.kinematics`).
Time advances on a fixed grid of ``sim_step_s`` steps from t = 0: each step, the steering
loop is polled and the route acts (both only through the DRIVING.C controller), then the
simulated drive moves for one step in closed form (:class:`MotionSegment`), then the
footprint is tested against the world. ``advance_to(t)`` runs the steps until the grid has
reached ``t`` (the last one may end up to one step past ``t``; nothing outside the vehicle
acts on it in between, so this is invisible), and ``state(t)`` evaluates the step that
contains ``t`` exactly, to the nanosecond, for any ``t`` back to ``history_s`` before the
time advanced to. The trajectory does not depend on when (or how often) it is sampled.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.geometry import Pose2D, wrap_angle
from framework.vehicles import NavigationInputs, Vehicle, VehicleState
from plugins.vehicle.avoidance import AvoidanceConfig, RangeReflex
from plugins.vehicle.collision import FootprintContact
from plugins.vehicle.drive import LIMITS_DEG, STRAIGHT_DEG, DriveController, SimulatedDrive
from plugins.vehicle.explore import ExploreRoute, ExploreRouteConfig
from plugins.vehicle.kinematics import (
    FOOTPRINT_M,
    REAR_OVERHANG_M,
    WHEELBASE_M,
    MotionSegment,
    arc_step,
    footprint_rect,
)
from plugins.vehicle.routes import (
    NoRouteConfig,
    RouteSource,
    ScriptRouteConfig,
    WaypointsRouteConfig,
    build_route,
)
from plugins.vehicle.teleop import KeyboardRoute, KeyboardRouteConfig

VehicleRouteConfig = Annotated[
    WaypointsRouteConfig | ScriptRouteConfig | NoRouteConfig | ExploreRouteConfig
    | KeyboardRouteConfig,
    Field(discriminator="kind"),
]  # fmt: skip


class CarLikeConfig(BaseModel):
    """``vehicle: {kind: car_like, ...}``: geometry, drive, simulation and route."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    kind: Literal["car_like"] = Field(description="The thesis's car-like vehicle (3.4.1).")
    start_pose: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="Rear-axle centre x (m), y (m), heading (degrees)."
    )
    start_steering_deg: float = Field(
        STRAIGHT_DEG, description="Steering pot angle at the start, degrees (85 = straight)."
    )
    wheelbase_m: float = Field(WHEELBASE_M, gt=0, description="Rear to front axle, metres.")
    footprint_m: tuple[float, float] = Field(
        FOOTPRINT_M, description="Outline length x width, metres (thesis: 1.30 x 0.72)."
    )
    rear_overhang_m: float = Field(
        REAR_OVERHANG_M, ge=0, description="Rear bumper to rear axle, metres."
    )
    max_speed_m_s: float = Field(0.5, gt=0, description="Wheel speed at 4.7 V, m/s.")
    motor_time_constant_s: float = Field(
        0.3, ge=0, description="First-order lag of the wheel motor, s (0: none)."
    )
    steering_rate_deg_s: float = Field(
        30.0, gt=0, description="Steering motor rate at STEAR = 3.0 V, degrees/s."
    )
    steering_limits_deg: tuple[float, float] = Field(
        LIMITS_DEG, description="Steering stops (right, left), pot degrees within 55..115."
    )
    steering_tolerance_deg: float = Field(
        0.5, gt=0, description="The steering loop stops this close to its target, degrees."
    )
    sim_step_s: float = Field(0.01, gt=0, le=1.0, description="Simulation step, seconds.")
    history_s: float = Field(1.0, gt=0, description="How far back state() can look, s.")
    world_collision: bool = Field(True, description="Stop at the first obstacle touched.")
    route: VehicleRouteConfig = Field(
        default_factory=lambda: NoRouteConfig(kind="none"), description="What drives it."
    )
    avoidance: AvoidanceConfig | None = Field(
        None,
        description="The reflex on the IR ranges (plugins/vehicle/avoidance.py); null: off.",
    )

    @model_validator(mode="after")
    def _consistent(self) -> CarLikeConfig:
        lo, hi = self.steering_limits_deg
        if not LIMITS_DEG[0] <= lo < STRAIGHT_DEG < hi <= LIMITS_DEG[1]:
            raise ValueError(
                f"steering_limits_deg need 55 <= right < 85 < left <= 115, got {lo, hi}"
            )
        length, width = self.footprint_m
        if not (width > 0 and self.rear_overhang_m + self.wheelbase_m <= length):
            raise ValueError("both axles must lie inside the footprint (rear_overhang + wheelbase)")
        if round(self.sim_step_s * 1e9) < 1:
            raise ValueError("sim_step_s must be at least 1 ns")
        route = self.route
        fast = isinstance(route, WaypointsRouteConfig | ExploreRouteConfig)
        if fast and route.speed_m_s > self.max_speed_m_s:  # type: ignore[union-attr]
            raise ValueError(f"route.speed_m_s exceeds max_speed_m_s ({self.max_speed_m_s})")
        return self


@dataclass(frozen=True, slots=True)
class _Step:
    """One simulation step ``[t0_ns, t1_ns]``; frozen from ``stop_ns`` on (a collision)."""

    t0_ns: int
    t1_ns: int
    pose0: Pose2D
    travel0_m: float
    motion: MotionSegment
    kappa: float
    stop_ns: int | None = None

    def state(self, stamp_ns: int) -> VehicleState:
        stop = self.stop_ns
        stopped = stop is not None and stamp_ns >= stop
        t_s = ((stop if stop is not None and stopped else stamp_ns) - self.t0_ns) * 1e-9
        ds = self.motion.distance(t_s)
        return VehicleState(
            stamp_ns,
            arc_step(self.pose0, ds, self.kappa),
            0.0 if stopped else self.motion.speed(t_s),
            math.radians(self.motion.steering_deg(t_s) - STRAIGHT_DEG),
            self.travel0_m + ds,
        )


class CarLikeVehicle(Vehicle):
    """The thesis's car-like vehicle, simulated (3.4.1-3.4.2, Appendix B DRIVING.C).

    ``drive`` (:class:`SimulatedDrive`) and ``controller`` (:class:`DriveController`) are
    public: code may press the keys between ``advance_to`` calls; a key takes effect at the
    next simulation step not yet run. ``command_log`` lists ``(stamp_ns, command)``.
    """

    kind = "car_like"
    Config = CarLikeConfig

    def __init__(self, config: CarLikeConfig, world: Any = None) -> None:
        super().__init__(config)
        c = config
        self.footprint_m = c.footprint_m
        self.footprint_center_m = (c.footprint_m[0] / 2 - c.rear_overhang_m, 0.0)
        self.footprint_rect_m = footprint_rect(*c.footprint_m, c.rear_overhang_m)
        self.wheelbase_m = c.wheelbase_m
        self.step_ns = round(c.sim_step_s * 1e9)
        self.drive = SimulatedDrive(
            c.max_speed_m_s,
            c.motor_time_constant_s,
            c.steering_rate_deg_s,
            c.steering_limits_deg,
            c.start_steering_deg,
        )
        self.controller = DriveController(
            self.drive, c.steering_limits_deg, c.steering_tolerance_deg
        )
        self.route = self._build_route(c)
        self.reflex = (
            None
            if c.avoidance is None
            else RangeReflex(
                c.avoidance,
                self.footprint_rect_m,
                c.wheelbase_m,
                c.motor_time_constant_s,
                c.max_speed_m_s,
            )
        )
        self.navigation: NavigationInputs | None = None
        self.command_log: list[tuple[int, str]] = []
        x, y, th = c.start_pose
        self._now = VehicleState(
            0,
            Pose2D(x, y, wrap_angle(math.radians(th))),
            0.0,
            math.radians(self.drive.steering_deg - STRAIGHT_DEG),
        )
        self._steps: list[_Step] = []
        self._last_state: tuple[int, _Step, VehicleState] | None = None  # stamp, step, state
        self._t0s: list[int] = []
        self._end_ns = 0  # the grid has been run up to here
        self._advanced_ns = 0
        self._stopped_ns: int | None = None
        self._events: list[tuple[int, str]] = []
        self._contact: FootprintContact | None = None
        if world is not None:
            self.bind_world(world)

    # -- the world ------------------------------------------------------------------------
    def bind_world(self, world: Any) -> None:
        """Collide with the obstacles of ``world`` (a :class:`framework.sim.world.World`),
        unless ``world_collision`` is off. A vehicle that starts touching one never moves."""
        if not self.config.world_collision or world is None:
            self._contact = None
            return
        self._contact = FootprintContact(world, self.footprint_rect_m)
        if self._end_ns == 0 and self._stopped_ns is None:
            hit = self._contact(self._now.pose)
            if hit is not None:
                self._stop_at(0, self._now, hit)

    def _build_route(self, c: CarLikeConfig) -> RouteSource:
        r = c.route
        if isinstance(r, ExploreRouteConfig):
            right, left = c.steering_limits_deg
            lock = math.radians(min(left - STRAIGHT_DEG, STRAIGHT_DEG - right))
            return ExploreRoute(
                r, c.wheelbase_m, c.max_speed_m_s, c.motor_time_constant_s,
                self.footprint_rect_m, lock,
            )  # fmt: skip
        if isinstance(r, KeyboardRouteConfig):
            return KeyboardRoute(r)
        return build_route(r, c.wheelbase_m, c.max_speed_m_s, c.motor_time_constant_s)

    def bind_navigation(self, inputs: NavigationInputs) -> None:
        """The live map and range views (issue 9): for the avoidance reflex and ``explore``."""
        self.navigation = inputs
        if self.reflex is not None:
            self.reflex.bind(inputs.latest_ranges)
        if isinstance(self.route, ExploreRoute):
            self.route.bind(inputs, lambda: self._now, self.true_pose, self.reflex)

    @property
    def stopped_by_collision(self) -> bool:
        return self._stopped_ns is not None

    # -- the Vehicle API ------------------------------------------------------------------
    def advance_to(self, stamp_ns: int) -> None:
        """Run the simulation until ``stamp_ns`` (monotone, integer nanoseconds)."""
        if stamp_ns < self._advanced_ns:
            raise ValueError(f"advance_to({stamp_ns}) is before {self._advanced_ns} (monotone)")
        self._advanced_ns = stamp_ns
        while self._end_ns < stamp_ns and self._stopped_ns is None:
            self._run_step()
        self._forget_before(stamp_ns - round(self.config.history_s * 1e9))

    def state(self, stamp_ns: int) -> VehicleState:
        """The true state at ``stamp_ns``: exact at any stamp from ``history_s`` before the
        time advanced to up to it; pose is the rear-axle centre. Raises ``ValueError``
        outside that window."""
        if stamp_ns > self._advanced_ns:
            raise ValueError(f"state({stamp_ns}) is ahead of advance_to({self._advanced_ns})")
        if self._stopped_ns is not None and stamp_ns >= self._stopped_ns:
            return replace(self._now, stamp_ns=stamp_ns)
        if not self._steps:
            if stamp_ns == self._now.stamp_ns:
                return self._now
            raise ValueError(f"state({stamp_ns}): only t = {self._now.stamp_ns} is known")
        i = bisect.bisect_right(self._t0s, stamp_ns) - 1
        if i < 0:
            raise ValueError(
                f"state({stamp_ns}) is older than the history kept (history_s; from "
                f"{self._t0s[0]} ns)"
            )
        step = self._steps[i]
        # the sensors of one tick ask for the same stamp: a step never changes once run
        cached = self._last_state
        if cached is not None and cached[0] == stamp_ns and cached[1] is step:
            return cached[2]
        state = step.state(stamp_ns)
        self._last_state = (stamp_ns, step, state)
        return state

    def true_pose(self, stamp_ns: int) -> Pose2D:
        return self.state(stamp_ns).pose

    def events(self) -> list[str]:
        """Collision events (once each) whose time has been reached."""
        due = [e for t, e in self._events if t <= self._advanced_ns]
        self._events = [(t, e) for t, e in self._events if t > self._advanced_ns]
        return due

    # -- the simulation -------------------------------------------------------------------
    def _run_step(self) -> None:
        t0 = self._end_ns
        self.controller.poll()
        for command in self.route.tick(t0, self._now.pose, self.controller):
            self.command_log.append((t0, command))
        if self.reflex is not None:  # after the route: whatever it asked for
            for command in self.reflex.act(t0, self._now, self.controller, self.true_pose):
                self.command_log.append((t0, command))
        h_s = self.step_ns * 1e-9
        motion = self.drive.motion(h_s)
        kappa = motion.kappa(self.wheelbase_m, STRAIGHT_DEG)
        step = _Step(t0, t0 + self.step_ns, self._now.pose, self._now.wheel_travel_m, motion, kappa)
        end = step.state(step.t1_ns)
        hit = self._contact(end.pose) if self._contact else None
        if hit is not None:
            step = replace(step, stop_ns=self._contact_ns(step))
        self._steps.append(step)
        self._t0s.append(t0)
        self._end_ns = step.t1_ns
        self.drive.finish(motion, h_s)
        if hit is not None:
            assert step.stop_ns is not None
            self._stop_at(step.stop_ns, step.state(step.stop_ns), hit)
        else:
            self._now = end

    def _contact_ns(self, step: _Step) -> int:
        """The last nanosecond of ``step`` at which the footprint is still clear (bisection;
        the step's start is clear)."""
        assert self._contact is not None
        lo, hi = step.t0_ns, step.t1_ns
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._contact(step.state(mid).pose) is None:
                lo = mid
            else:
                hi = mid
        return lo

    def _stop_at(self, stamp_ns: int, state: VehicleState, obstacle: str) -> None:
        self._stopped_ns = stamp_ns
        self._now = replace(state, stamp_ns=stamp_ns, speed_m_s=0.0)
        self.drive.halt()
        self.controller.stop()
        self.controller.stop_steering()
        p = state.pose
        self.command_log.append((stamp_ns, "collision"))
        self._events.append(
            (
                stamp_ns,
                f"collision at t={stamp_ns * 1e-9:.6f} s, pose=({p.x:.3f} m, {p.y:.3f} m, "
                f"{math.degrees(p.theta):.1f} deg), obstacle {obstacle}",
            )
        )

    def _forget_before(self, stamp_ns: int) -> None:
        """Drop the steps that end before ``stamp_ns`` (the last step is always kept)."""
        # every step ends step_ns after it starts: the first step with t1_ns >= stamp_ns is
        # the first with t0_ns >= stamp_ns - step_ns
        k = bisect.bisect_left(self._t0s, stamp_ns - self.step_ns)
        k = min(k, len(self._steps) - 1)
        if k > 0:
            del self._steps[:k]
            del self._t0s[:k]
