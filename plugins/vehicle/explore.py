"""Route source ``explore``: frontier-based exploration of the decided global map (issue 9
item 3): go to the nearest reachable frontier until none is left or the time is up.

At each sensing interval (a new view of ``sensor`` has been fused) and whenever the last
path is done or the avoidance reflex has stopped the car, the route re-decides:

1. the cost map of the decided global map (:mod:`framework.planning`), every cell outside
   ``bounds_m`` forbidden (the area to explore; the room's door would otherwise lead the
   car into the 25 x 20 m world around it);
2. the path cost from the vehicle's cell to every cell (:func:`~.frontiers.cost_to_go`);
3. the frontier (:mod:`plugins.vehicle.frontiers`) minus the cells near goals already
   reached; the goal is kept while its frontier lasts, else the reachable frontier of least
   path cost plus ``heading_cost_m_per_rad`` times the bearing to turn through is chosen,
   its goal a *viewpoint* (``view_distance_m``): a cell the path arrives at with the IR
   array aimed at the frontier and the front bumper clear, not the frontier itself (which
   would put the nose where the sensors have not looked yet);
4. :func:`~framework.planning.plan_path` to the goal, followed by pure pursuit
   (:class:`~plugins.vehicle.routes.PurePursuitRoute`).

The car cannot turn on the spot (R_min 1.56 m in a 6.2 x 5.4 m room), so when the path
starts behind it (the look-ahead point more than ``reverse_bearing_deg`` off the heading)
or the reflex has held it for ``stuck_s``, it backs up at the slowest level with the
steering at full lock away from the goal, at most ``reverse_m`` and never into a cell the
decided map holds occupied (the IR array does not look back). A goal given up on three
times is treated as reached; so is one the reflex holds the car from with no room to back
up (another goal may start with a turn the reflex lets through).

Frames: the map is in the frame of the poses the views are registered at (odometry); the
path is planned there and handed to pure pursuit in the simulation's frame through the
offset between the vehicle's own pose and the map pose at the map pose's stamp.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from framework.config.references import SENSOR_REFERENCE
from framework.decisions import OCCUPIED
from framework.geometry import Pose2D, wrap_angle
from framework.grid import GridGeometry
from framework.planning import CostMap, PlannerConfig, build_cost_map, plan_path
from framework.vehicles import NavigationInputs, VehicleState
from plugins.vehicle.avoidance import RangeReflex
from plugins.vehicle.drive import (
    MOVE_V,
    STRAIGHT_DEG,
    DriveController,
    dac_output,
    speed_for_voltage,
)
from plugins.vehicle.frontiers import (
    FrontierChoice,
    ViewReach,
    approach_headings,
    choose_frontier,
    cost_and_parents,
    frontier_mask,
    viewpoints,
)
from plugins.vehicle.map_guard import MapGuard
from plugins.vehicle.routes import PurePursuitRoute, RouteSource, WaypointsRouteConfig

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)
REACTION_S = 0.05  # the map guard's latency allowance, as the reflex's default


class ExploreRouteConfig(BaseModel):
    model_config = _STRICT
    kind: Literal["explore"] = Field(description="Frontier-based exploration (issue 9).")
    sensor: str = Field(
        "ir",
        description="Replan whenever a new view of this sensor arrived.",
        json_schema_extra=SENSOR_REFERENCE,
    )
    speed_m_s: float = Field(0.3, gt=0, description="Wanted speed (nearest Speed level), m/s.")
    lookahead_m: float = Field(0.8, gt=0, description="Pure-pursuit look-ahead, metres.")
    bounds_m: tuple[float, float, float, float] | None = Field(
        None,
        description="x_min, y_min, x_max, y_max (m): the area explored and driven in; "
        "null: the whole grid.",
    )
    time_limit_s: float = Field(300.0, gt=0, description="Give up after this long, seconds.")
    min_frontier_cells: int = Field(3, ge=1, description="Smallest frontier group, cells.")
    goal_radius_m: float = Field(
        0.5, ge=0, description="A frontier is reached from any allowed cell this close, m."
    )
    visited_radius_m: float = Field(
        0.5, ge=0, description="Frontier cells this close to a goal reached are dropped, m."
    )
    heading_cost_m_per_rad: float | None = Field(
        None,
        ge=0,
        description="Score added per radian of bearing to a frontier, metres; "
        "null: the planner's least turning radius.",
    )
    view_distance_m: float | None = Field(
        1.8,
        gt=0,
        description="Goals are viewpoints: the IR array aimed at a look cell this far ahead "
        "of the rear axle, metres (the bumper is 1.1 m ahead); null: goals at the frontier.",
    )
    view_radius_m: float = Field(
        0.6,
        gt=0,
        description="A viewpoint looks at the frontier cells this close to its look cell, metres.",
    )
    approach_steps: int = Field(
        5, ge=1, description="The path's arrival heading: from this many cells back, cells."
    )
    min_goal_travel_m: float = Field(
        0.6,
        ge=0,
        description="A viewpoint's path cost is at least this, metres (the cost is the "
        "path length plus its occupancy and unknown penalties).",
    )
    unseen_penalty_m: float = Field(
        5.0, ge=0, description="Extra score of a frontier no viewpoint looks at, metres."
    )
    reverse_bearing_deg: float = Field(
        100.0, gt=0, le=180, description="Back up first when the path starts this far off."
    )
    stuck_s: float = Field(1.5, gt=0, description="Back up after the reflex held it this long.")
    reverse_m: float = Field(0.8, gt=0, description="Longest backing-up manoeuvre, metres.")
    map_margin_m: float = Field(
        0.15,
        ge=0,
        description="Clearance kept from decided-occupied cells by the map guard "
        "(ahead, in turns) and when backing up, metres.",
    )
    planner: PlannerConfig = Field(
        default_factory=lambda: PlannerConfig.model_validate({}),
        description="Cost map and smoothing (framework.planning).",
    )


def _relative(a: Pose2D, b: Pose2D) -> Pose2D:
    """``a^-1 * b``: ``b`` in the frame of ``a``."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    dx, dy = b.x - a.x, b.y - a.y
    return Pose2D(c * dx + s * dy, -s * dx + c * dy, wrap_angle(b.theta - a.theta))


def _inverse(p: Pose2D) -> Pose2D:
    return _relative(p, Pose2D(0.0, 0.0, 0.0))


class ExploreRoute(RouteSource):
    """Frontier-based exploration (module doc). Needs :meth:`bind` (the vehicle does it in
    ``bind_navigation``); without navigation inputs it stands still."""

    def __init__(
        self,
        config: ExploreRouteConfig,
        wheelbase_m: float,
        max_speed_m_s: float,
        motor_time_constant_s: float,
        rect: tuple[float, float, float, float],
        steering_limit_rad: float,
    ) -> None:
        self.config = config
        self.wheelbase_m, self.max_speed_m_s = wheelbase_m, max_speed_m_s
        self.tau_s = motor_time_constant_s
        self.rect, self.lock_rad = rect, steering_limit_rad
        self.heading_cost = (
            config.planner.min_turning_radius_m
            if config.heading_cost_m_per_rad is None
            else config.heading_cost_m_per_rad
        )
        self.inputs: NavigationInputs | None = None
        self.reflex: RangeReflex | None = None
        self.state_now: Callable[[], VehicleState] | None = None
        self.true_pose: Callable[[int], Pose2D] | None = None
        self.follower: PurePursuitRoute | None = None
        self.choice: FrontierChoice | None = None
        self.visited: list[tuple[float, float]] = []  # goals reached, map frame
        self._give_ups: dict[tuple[int, int], int] = {}
        self._seen_ns: int | None = None
        self._replan = True
        self._held_since: int | None = None
        self._reverse: tuple[float, Pose2D] | None = None  # (allowed m, start pose)
        self._last_pose: Pose2D | None = None
        # what the run reports
        self.finished_ns: int | None = None
        self.finish_reason = ""
        self.path_length_m = 0.0
        self.replans = 0
        self.goals_reached = 0
        self.goals_abandoned = 0
        self.guard_stops = 0
        self.guard = MapGuard(rect, wheelbase_m, config.map_margin_m)
        self.reversals = 0
        self.plan_time_s = 0.0
        self.map_path: list[tuple[float, float]] = []

    def bind(
        self,
        inputs: NavigationInputs,
        state_now: Callable[[], VehicleState],
        true_pose: Callable[[int], Pose2D],
        reflex: RangeReflex | None,
    ) -> None:
        self.inputs, self.state_now, self.true_pose, self.reflex = (
            inputs, state_now, true_pose, reflex,
        )  # fmt: skip

    @property
    def finished(self) -> bool:
        return self.finished_ns is not None

    # -- the tick -----------------------------------------------------------------------
    def tick(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        if self._last_pose is not None:
            self.path_length_m += math.hypot(pose.x - self._last_pose.x, pose.y - self._last_pose.y)
        self._last_pose = pose
        if self.finished or self.inputs is None:
            return []
        if stamp_ns >= round(self.config.time_limit_s * 1e9):
            return self._finish(stamp_ns, controller, "time limit")
        if self._reverse is not None:
            return self._reversing(stamp_ns, pose, controller)
        out = self._watch_reflex(stamp_ns, pose, controller)
        if out:
            return out
        obs = self.inputs.latest_ranges(self.config.sensor)
        if obs is not None and obs.stamp_ns != self._seen_ns:
            self._seen_ns = obs.stamp_ns
            self._replan = True
        if self._replan:
            self._replan = False
            out = self._plan(stamp_ns, pose, controller)
            if self.finished or self._reverse is not None:
                return out
        if self.follower is None:
            return out
        out += self.follower.tick(stamp_ns, pose, controller)
        out += self._map_guard(stamp_ns, pose, controller)
        if self.follower.finished:
            self._reached()
            self.follower = None
            self._replan = True
        return out

    def _watch_reflex(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        """Back up when the reflex has held the car ``stuck_s`` (the next view replans
        anyway; replanning at once would only press the keys it just refused)."""
        if self.reflex is None:
            return []
        if self.reflex.blocked:
            if self._held_since is None:
                self._held_since = stamp_ns
        elif controller.speed_v > 0:  # a drive command the reflex let through
            self._held_since = None
        if self._held_since is None or stamp_ns - self._held_since < round(
            self.config.stuck_s * 1e9
        ):
            return []
        self._held_since = None
        self._give_up()
        self.follower = None
        backing = self._start_reverse(pose, controller, "held by the reflex")
        if backing is not None:
            return backing
        self._reached(abandoned=True)  # no room behind: another goal, maybe a turn away
        self._replan = True
        return ["explore: held, no room behind: goal abandoned"]

    # -- planning -----------------------------------------------------------------------
    def _map_offset(self, pose: Pose2D) -> tuple[Pose2D, Pose2D]:
        """``(vehicle pose in the map frame, map-to-simulation transform)``."""
        assert self.inputs is not None and self.true_pose is not None
        mp = self.inputs.map_pose()
        if mp is None:
            return pose, Pose2D(0.0, 0.0, 0.0)
        stamp, map_pose = mp
        to_sim = self.true_pose(stamp).compose(_inverse(map_pose))
        return _inverse(to_sim).compose(pose), to_sim

    def _centres(self, geo: GridGeometry) -> tuple[np.ndarray, np.ndarray]:
        xs = geo.origin_x_m + (np.arange(geo.width) + 0.5) * geo.resolution_m
        ys = geo.origin_y_m + (np.arange(geo.height) + 0.5) * geo.resolution_m
        return xs, ys

    def _inside(self, geo: GridGeometry) -> np.ndarray:
        """Bool ``(height, width)``: cells whose centre lies within ``bounds_m``."""
        b = self.config.bounds_m
        if b is None:
            return np.ones(geo.shape, bool)
        xs, ys = self._centres(geo)
        return ((ys >= b[1]) & (ys <= b[3]))[:, None] & ((xs >= b[0]) & (xs <= b[2]))[None, :]

    def cost_map(self) -> tuple[CostMap, np.ndarray]:
        """The planner's cost map of the decided global map, outside ``bounds_m`` forbidden,
        and the labels."""
        assert self.inputs is not None
        grid, labels = self.inputs.decided_map()
        geo = grid.geometry
        cm = build_cost_map(labels, grid.probabilities(), geo, self.config.planner)
        if self.config.bounds_m is None:
            return cm, labels
        penalty = np.where(self._inside(geo), cm.penalty, np.inf)
        return CostMap.from_penalty(geo, penalty, cm.inflation_m), labels

    def _frontier_allowed(self, geo: GridGeometry) -> np.ndarray:
        """Cells that may be frontier: inside the bounds, not near a goal reached."""
        allowed = self._inside(geo)
        r = self.config.visited_radius_m
        if self.visited and r > 0:
            xs, ys = self._centres(geo)
            for vx, vy in self.visited:
                allowed &= (xs[None, :] - vx) ** 2 + (ys[:, None] - vy) ** 2 > r * r
        return allowed

    def _start_cell(self, cm: CostMap, xy: tuple[float, float]) -> tuple[int, int] | None:
        """The vehicle's cell, or the nearest allowed cell within 0.5 m when it is forbidden
        (the car stands within the inflation of a wall)."""
        geo = cm.geometry
        ix, iy = (int(v) for v in geo.world_to_cell(np.array(xy))[0])
        if not geo.contains_cell(ix, iy):
            return None
        if not cm.forbidden[iy, ix]:
            return ix, iy
        h = int(math.ceil(0.5 / geo.resolution_m))
        best: tuple[float, tuple[int, int]] | None = None
        for jy in range(max(iy - h, 0), min(iy + h + 1, geo.height)):
            for jx in range(max(ix - h, 0), min(ix + h + 1, geo.width)):
                d = math.hypot(jx - ix, jy - iy)
                if d <= h and not cm.forbidden[jy, jx] and (best is None or d < best[0]):
                    best = (d, (jx, jy))
        return None if best is None else best[1]

    def _plan(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        import time

        t0 = time.perf_counter()
        try:
            return self._plan_now(stamp_ns, pose, controller)
        finally:
            self.plan_time_s += time.perf_counter() - t0

    def _plan_now(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        self.replans += 1
        map_pose, to_sim = self._map_offset(pose)
        self.map_path.append((map_pose.x, map_pose.y))
        cm, labels = self.cost_map()
        self.guard.update(labels, cm.geometry, map_pose, to_sim)
        start = self._start_cell(cm, (map_pose.x, map_pose.y))
        if start is None:
            self.follower = None
            return self._start_reverse(pose, controller, "start in an obstacle") or []
        g, parent = cost_and_parents(cm, start)
        allowed = self._frontier_allowed(cm.geometry)
        frontier = frontier_mask(labels, allowed, self.config.min_frontier_cells)
        choice = self._keep_or_choose(frontier, g, parent, labels, cm, map_pose)
        self._record(stamp_ns, frontier, cm)
        if choice is None:
            return self._finish(stamp_ns, controller, "no reachable frontier")
        self.choice = choice
        geo = cm.geometry
        here = np.array([map_pose.x, map_pose.y])
        ix, iy = geo.world_to_cell(here)[0]
        start_xy = here if (int(ix), int(iy)) == start else geo.cell_to_world(np.array([start]))[0]
        goal_xy = geo.cell_to_world(np.array([choice.goal]))[0]
        result = plan_path(cm, start_xy, goal_xy, self.config.planner)
        points = result.points_m() if result.ok else []
        if len(points) < 2 or math.dist(points[0], points[-1]) < 0.3:
            self._reached()
            self._replan = True
            return []
        self._record_plan(stamp_ns, result.waypoints_m, goal_xy)
        sim_points = [(float(x), float(y)) for x, y in to_sim.transform_points(np.array(points))]
        route = WaypointsRouteConfig(
            kind="waypoints",
            points_m=sim_points,
            speed_m_s=self.config.speed_m_s,
            lookahead_m=self.config.lookahead_m,
            loop=False,
        )
        follower = PurePursuitRoute(route, self.wheelbase_m, self.max_speed_m_s, self.tau_s)
        target = follower.path.point_at(self.config.lookahead_m)
        bearing = wrap_angle(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.theta)
        if abs(bearing) > math.radians(self.config.reverse_bearing_deg):
            backing = self._start_reverse(pose, controller, "path starts behind", bearing)
            if backing is not None:
                return backing
        self.follower = follower  # no room behind: turn forward, the reflex guards the front
        return []

    def _keep_or_choose(
        self,
        frontier: np.ndarray,
        g: np.ndarray,
        parent: np.ndarray,
        labels: np.ndarray,
        cm: CostMap,
        map_pose: Pose2D,
    ) -> FrontierChoice | None:
        geo = cm.geometry
        cur = self.choice
        if cur is not None and np.isfinite(g[cur.goal[1], cur.goal[0]]):
            r = max(1, int(round(self.config.goal_radius_m / geo.resolution_m)))
            fx, fy = cur.frontier
            if frontier[max(fy - r, 0) : fy + r + 1, max(fx - r, 0) : fx + r + 1].any():
                return FrontierChoice(
                    cur.frontier, cur.goal, float(g[cur.goal[1], cur.goal[0]]), cur.score_m
                )
        c = self.config
        view = None
        if c.view_distance_m is not None:
            heading = approach_headings(parent, map_pose.theta, c.approach_steps)
            blocked = labels == OCCUPIED
            points = viewpoints(
                g, heading, cm, blocked, c.view_distance_m, self.rect[1], c.min_goal_travel_m
            )
            view = ViewReach(points, c.view_radius_m, c.unseen_penalty_m, blocked)
        return choose_frontier(
            frontier, g, geo, (map_pose.x, map_pose.y), map_pose.theta,
            c.goal_radius_m, self.heading_cost, view,
        )  # fmt: skip

    def _reached(self, abandoned: bool = False) -> None:
        """Drop the frontier near the current goal from now on (reached, or abandoned)."""
        if self.choice is not None:
            self.visited.append(self._cell_xy(self.choice.frontier))
            if abandoned:
                self.goals_abandoned += 1
            else:
                self.goals_reached += 1
        self.choice = None

    def _give_up(self) -> None:
        if self.choice is None:
            return
        n = self._give_ups.get(self.choice.frontier, 0) + 1
        self._give_ups[self.choice.frontier] = n
        if n >= 3:
            self._reached(abandoned=True)

    def _cell_xy(self, cell: tuple[int, int]) -> tuple[float, float]:
        assert self.inputs is not None
        geo = self.inputs.decided_map()[0].geometry
        x, y = geo.cell_to_world(np.array([cell]))[0]
        return float(x), float(y)

    # -- the map guard --------------------------------------------------------------------
    def _map_guard(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        """Stop (as the reflex would) before the footprint, swept along the current steering
        arc, meets a cell the decided map holds occupied: the IR array looks only ahead,
        while the front corners swing out sideways in a tight turn."""
        if controller.speed_v <= 0 or self.state_now is None:
            return []
        state = self.state_now()
        level_speed = speed_for_voltage(dac_output(controller.speed_v), self.max_speed_m_s)
        v = max(state.speed_m_s, level_speed)
        free = self.guard.must_stop(pose, state.steering_rad, v * (self.tau_s + REACTION_S))
        if free is None:
            return []
        controller.stop()
        if self._held_since is None:
            self._held_since = stamp_ns
        self.guard_stops += 1
        return [f"explore: map guard stop (free {free:.2f} m)"]

    # -- backing up -----------------------------------------------------------------------
    def _start_reverse(
        self, pose: Pose2D, controller: DriveController, why: str, bearing: float | None = None
    ) -> list[str] | None:
        """Back up with the steering at full lock away from the goal (turning the nose
        towards it), as far as the decided map allows behind; None if it allows < 0.1 m."""
        if bearing is None:
            bearing = self._goal_bearing(pose)
        lock = -math.copysign(self.lock_rad, bearing)  # reversing with right lock turns left
        coast = self.reverse_coast_m()
        room = self.guard.backward_room_m(pose, lock, self.config.reverse_m + coast + 0.1)
        allowed = min(room - coast, self.config.reverse_m)
        if allowed < 0.1:
            return None
        self.follower = None
        self.reversals += 1
        self._reverse = (allowed, pose)
        controller.stop()
        controller.steer_to(STRAIGHT_DEG + math.degrees(lock))
        controller.speed_to(-MOVE_V)
        return [f"explore: back up {allowed:.2f} m ({why})"]

    def reverse_coast_m(self) -> float:
        """How far the car coasts backward after the stop key at the slowest level, m."""
        return speed_for_voltage(dac_output(MOVE_V), self.max_speed_m_s) * self.tau_s

    def _goal_bearing(self, pose: Pose2D) -> float:
        if self.choice is None:
            return 1.0
        map_pose, to_sim = self._map_offset(pose)
        gx, gy = to_sim.transform_points(np.array([self._cell_xy(self.choice.goal)]))[0]
        return wrap_angle(math.atan2(gy - pose.y, gx - pose.x) - pose.theta)

    def _reversing(self, stamp_ns: int, pose: Pose2D, controller: DriveController) -> list[str]:
        assert self._reverse is not None
        allowed, start = self._reverse
        if math.hypot(pose.x - start.x, pose.y - start.y) < allowed:
            return []
        if controller.speed_v != 0:
            controller.stop()
            controller.straight()
            return ["stop", "straight"]
        if self.state_now is not None and abs(self.state_now().speed_m_s) > 0.02:
            return []  # coasting
        self._reverse = None
        self._replan = True
        return []

    # -- the end and the recording ---------------------------------------------------------
    def _finish(self, stamp_ns: int, controller: DriveController, why: str) -> list[str]:
        self.finished_ns = stamp_ns
        self.finish_reason = why
        self.follower = None
        controller.stop()
        controller.straight()
        if self.inputs is not None and self.inputs.recorder is not None:
            rec = self.inputs.recorder
            rec.set_time(stamp_ns)
            rec.log_text("INFO", f"exploration finished at t={stamp_ns * 1e-9:.1f} s: {why}")
        return ["stop", "straight", f"explore: done ({why})"]

    def _record(self, stamp_ns: int, frontier: np.ndarray, cm: CostMap) -> None:
        rec = self.inputs.recorder if self.inputs is not None else None
        if rec is None or not rec.enabled:
            return
        iy, ix = np.nonzero(frontier)
        cells = (
            cm.geometry.cell_to_world(np.column_stack([ix, iy])) if len(ix) else np.empty((0, 2))
        )
        rec.log_navigation(
            stamp_ns, frontier_m=cells, cell_m=cm.geometry.resolution_m,
            path_m=np.array(self.map_path),
        )  # fmt: skip

    def _record_plan(self, stamp_ns: int, waypoints: np.ndarray, goal_xy: np.ndarray) -> None:
        rec = self.inputs.recorder if self.inputs is not None else None
        if rec is not None and rec.enabled:
            rec.log_navigation(stamp_ns, plan_m=waypoints, goal_m=goal_xy)
