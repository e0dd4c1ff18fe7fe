"""Route sources for the simulated car: what the operator (or a planner) does with the keys.

A route source is ticked once per simulation step, before the drive moves, and acts only
through the :class:`~plugins.vehicle.drive.DriveController`, i.e. through the thesis's
voltages (3.4.2, DRIVING.C):

- ``script``: operator commands at given times (``speed_up``, ``slow_down``, ``steer_left``,
  ``steer_right``, ``stop``, ``straight``, ``stop_steering``, ``steer_to``; the arrow keys'
  names ``faster``, ``slower``, ``left``, ``right`` too), each executed at the first
  simulation step at or after its ``at_s``;
- ``waypoints``: pure pursuit on a polyline. The wanted ``speed_m_s`` becomes the nearest
  Speed level the speed keys can reach (2.5 .. 4.7 V), pressed once at the start; every
  tick the steering is sent to ``atan(2 L sin(alpha) / d)`` (alpha the bearing of the
  look-ahead point, d its distance, L the wheelbase), clipped to the steering limits;
- ``none``: nothing (the controller can still be driven from code);
- ``explore`` (:mod:`plugins.vehicle.explore`) and ``keyboard`` (:mod:`plugins.vehicle.teleop`),
  joined to these in :mod:`plugins.vehicle.sim_vehicle`.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.geometry import Pose2D
from plugins.vehicle.drive import (
    MOVE_V,
    SPEED_LEVELS_V,
    STRAIGHT_DEG,
    DriveController,
    dac_output,
    speed_for_voltage,
)

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)

Command = Literal[
    "speed_up",
    "slow_down",
    "steer_left",
    "steer_right",
    "stop",
    "straight",
    "stop_steering",
    "steer_to",
    "faster",
    "slower",
    "left",
    "right",
]
ALIASES = {  # the thesis's arrow keys by name (issue 9 item 4)
    "faster": "speed_up",
    "slower": "slow_down",
    "left": "steer_left",
    "right": "steer_right",
}


class WaypointsRouteConfig(BaseModel):
    model_config = _STRICT
    kind: Literal["waypoints"] = Field(description="Pure pursuit along a polyline.")
    points_m: list[tuple[float, float]] = Field(
        min_length=2, description="Waypoints (x, y) in world metres, followed in order."
    )
    speed_m_s: float = Field(
        gt=0, description="Wanted speed, m/s: driven at the nearest reachable Speed level."
    )
    lookahead_m: float = Field(1.0, gt=0, description="Look-ahead distance along the path, m.")
    loop: bool = Field(False, description="Close the polyline and go round for ever.")


class ScriptCommand(BaseModel):
    model_config = _STRICT
    at_s: float = Field(ge=0, description="When to press the key, seconds of simulated time.")
    command: Command = Field(description="The DRIVING.C operator command to execute.")
    angle_deg: float | None = Field(
        None, description="steer_to only: the steering angle, degrees (85 = straight)."
    )

    @model_validator(mode="after")
    def _angle_only_for_steer_to(self) -> ScriptCommand:
        if (self.command == "steer_to") != (self.angle_deg is not None):
            raise ValueError("angle_deg is required by steer_to and allowed only there")
        return self


class ScriptRouteConfig(BaseModel):
    model_config = _STRICT
    kind: Literal["script"] = Field(description="Operator commands at given times.")
    commands: list[ScriptCommand] = Field(
        default_factory=list, description="Commands, executed in at_s order (ties: as listed)."
    )


class NoRouteConfig(BaseModel):
    model_config = _STRICT
    kind: Literal["none"] = Field(description="No route: the vehicle stands until driven.")


RouteConfig = Annotated[
    WaypointsRouteConfig | ScriptRouteConfig | NoRouteConfig, Field(discriminator="kind")
]


class RouteSource(ABC):
    """Acts on the controller once per simulation step; returns the commands to log."""

    @abstractmethod
    def tick(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        """Act at ``stamp_ns`` with the vehicle at ``pose`` (rear axle, world)."""


class NoRoute(RouteSource):
    def tick(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        return []


class ScriptRoute(RouteSource):
    """Executes each command at the first tick with ``stamp_ns >= at_s``."""

    def __init__(self, config: ScriptRouteConfig) -> None:
        cmds = sorted(config.commands, key=lambda c: c.at_s)  # stable: ties keep their order
        self._pending = [(round(c.at_s * 1e9), c) for c in cmds]
        self._next = 0

    def tick(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        done: list[str] = []
        while self._next < len(self._pending) and self._pending[self._next][0] <= stamp_ns:
            cmd = self._pending[self._next][1]
            self._next += 1
            if cmd.command == "steer_to":
                assert cmd.angle_deg is not None
                controller.steer_to(cmd.angle_deg)
                done.append(f"steer_to {cmd.angle_deg:g}")
            else:
                command = ALIASES.get(cmd.command, cmd.command)
                getattr(controller, command)()
                done.append(command)
        return done


class Polyline:
    """A path of straight segments with arc-length parameter ``s`` (metres); closed when
    ``loop`` (then ``s`` runs on past the total length, lap after lap)."""

    def __init__(self, points: list[tuple[float, float]], loop: bool) -> None:
        p = np.asarray(points, dtype=np.float64)
        self.points = np.vstack([p, p[:1]]) if loop else p
        self.loop = loop
        self.delta = np.diff(self.points, axis=0)
        self.lengths = np.hypot(self.delta[:, 0], self.delta[:, 1])
        if np.any(self.lengths == 0.0):
            raise ValueError("waypoints repeat a point (zero-length segment)")
        self.cum = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.total_m = float(self.cum[-1])
        # plain-float copies for the per-tick projection (numpy on 2-vectors costs more)
        self._cum = [float(c) for c in self.cum]
        self._segs = [
            (float(a[0]), float(a[1]), float(d[0]), float(d[1]), float(n))
            for a, d, n in zip(self.points[:-1], self.delta, self.lengths, strict=True)
        ]

    def _segment(self, g: int) -> tuple[int, float]:
        """Segment ``g`` counted along the unrolled path: its index and start arc length."""
        n = len(self._segs)
        if not self.loop:
            i = min(max(g, 0), n - 1)
            return i, self._cum[i]
        lap, i = divmod(g, n)
        return i, lap * self.total_m + self._cum[i]

    def _index(self, s: float) -> int:
        lap, rest = divmod(s, self.total_m) if self.loop else (0.0, s)
        i = bisect.bisect_right(self._cum, rest) - 1
        n = len(self._segs)
        return int(lap) * n + min(max(i, 0), n - 1)

    def point_at(self, s: float) -> tuple[float, float]:
        """The point at arc length ``s`` (clamped to the ends of an open path)."""
        if not self.loop:
            s = min(max(s, 0.0), self.total_m)
        i, s0 = self._segment(self._index(s))
        ax, ay, dx, dy, n = self._segs[i]
        f = (s - s0) / n
        return ax + f * dx, ay + f * dy

    def project(self, xy: tuple[float, float] | np.ndarray, s_from: float, s_to: float) -> float:
        """Arc length of the point nearest ``xy`` on the segments covering [s_from, s_to]."""
        best_d, best_s = math.inf, s_from
        x, y = float(xy[0]), float(xy[1])
        segs, cum, total, loop = self._segs, self._cum, self.total_m, self.loop
        last = len(segs) - 1
        for g in range(self._index(s_from), self._index(s_to) + 1):
            if loop:  # as _segment(g), inlined: this runs every simulation step
                lap, i = divmod(g, last + 1)
                s0 = lap * total + cum[i]
            else:
                i = min(max(g, 0), last)
                s0 = cum[i]
            ax, ay, dx, dy, n = segs[i]
            u = ((x - ax) * dx + (y - ay) * dy) / (n * n)
            u = min(max(u, 0.0), 1.0)
            d = math.hypot(ax + u * dx - x, ay + u * dy - y)
            if d < best_d:
                best_d, best_s = d, s0 + u * n
        return best_s


class PurePursuitRoute(RouteSource):
    """Pure pursuit (Coulter 1992) through the DRIVING.C controller.

    Progress along the path only moves forward: the rear axle is projected on the segments
    within ``[s, s + 2 lookahead]``. An open path ends when the remaining length is no more
    than the distance the motor coasts after the voltage is cut (``v tau``): then ``stop``
    and ``straight``.
    """

    def __init__(
        self,
        config: WaypointsRouteConfig,
        wheelbase_m: float,
        max_speed_m_s: float,
        motor_time_constant_s: float,
    ) -> None:
        self.path = Polyline(config.points_m, config.loop)
        self.lookahead_m = config.lookahead_m
        self.wheelbase_m = wheelbase_m
        self.level_v = nearest_speed_level(config.speed_m_s, max_speed_m_s)
        self.coast_m = speed_for_voltage(dac_output(self.level_v), max_speed_m_s) * max(
            motor_time_constant_s, 0.0
        )
        self.progress_m = 0.0
        self.finished = False
        self._started = False

    def tick(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        if self.finished:
            return []
        done: list[str] = []
        if not self._started:
            self._started = True
            controller.speed_to(self.level_v)
            done.append(f"speed_to {self.level_v:g} V")
        xy = (pose.x, pose.y)
        s = self.path.project(xy, self.progress_m, self.progress_m + 2.0 * self.lookahead_m)
        self.progress_m = max(self.progress_m, s)
        if not self.path.loop and self.path.total_m - self.progress_m <= self.coast_m:
            self.finished = True
            controller.stop()
            controller.straight()
            return [*done, "stop", "straight"]
        controller.steer_to(STRAIGHT_DEG + math.degrees(self.steering_rad(pose)))
        return done

    def steering_rad(self, pose: Pose2D) -> float:
        """The pure-pursuit front-wheel angle (rad, + left) towards the look-ahead point."""
        target = self.path.point_at(self.progress_m + self.lookahead_m)
        dx, dy = target[0] - pose.x, target[1] - pose.y
        d = math.hypot(dx, dy)
        if d < 1e-9:
            return 0.0
        alpha = math.atan2(dy, dx) - pose.theta
        return math.atan(2.0 * self.wheelbase_m * math.sin(alpha) / d)


def nearest_speed_level(speed_m_s: float, max_speed_m_s: float) -> float:
    """The forward Speed level (V) whose simulated speed is nearest ``speed_m_s``."""
    levels = [v for v in SPEED_LEVELS_V if v >= MOVE_V]
    return min(
        levels, key=lambda v: abs(speed_for_voltage(dac_output(v), max_speed_m_s) - speed_m_s)
    )


def build_route(
    config: WaypointsRouteConfig | ScriptRouteConfig | NoRouteConfig,
    wheelbase_m: float,
    max_speed_m_s: float,
    motor_time_constant_s: float,
) -> RouteSource:
    """The route source for a ``route:`` config section."""
    if isinstance(config, WaypointsRouteConfig):
        return PurePursuitRoute(config, wheelbase_m, max_speed_m_s, motor_time_constant_s)
    if isinstance(config, ScriptRouteConfig):
        return ScriptRoute(config)
    return NoRoute()
