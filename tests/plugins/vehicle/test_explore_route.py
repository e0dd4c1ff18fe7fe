"""The ``explore`` route on hand-made decided maps (issue 9 item 3): it goes to the nearest
reachable frontier, keeps its goal, backs up when the path starts behind, stops when no
reachable frontier is left or the time is up; the configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.observations import RangeObservation
from framework.vehicles import NavigationInputs, VehicleState
from plugins.vehicle.drive import DriveController, SimulatedDrive
from plugins.vehicle.explore import ExploreRoute, ExploreRouteConfig
from plugins.vehicle.kinematics import footprint_rect
from plugins.vehicle.sim_vehicle import CarLikeConfig

GEO = GridGeometry(0.1, 100, 60)  # 10 x 6 m


class _World:
    """Decided map, views and poses handed to the route as NavigationInputs."""

    def __init__(self, labels: np.ndarray, pose: Pose2D) -> None:
        self.grid = OccupancyGrid(GEO)
        self.labels = labels
        self.pose = pose
        self.view_ns = 0

    def inputs(self) -> NavigationInputs:
        return NavigationInputs(
            lambda: (self.grid, self.labels),
            lambda name: RangeObservation(self.view_ns, name),
            lambda: (0, self.pose),
        )


def _route(world: _World, **cfg) -> tuple[ExploreRoute, DriveController]:
    config = ExploreRouteConfig.model_validate({"kind": "explore", **cfg})
    route = ExploreRoute(config, 0.9, 0.5, 0.3, footprint_rect(1.3, 0.72, 0.2), math.radians(30))
    route.bind(world.inputs(), lambda: VehicleState(0, world.pose), lambda t: world.pose, None)
    return route, DriveController(SimulatedDrive())


def _known_west(x_known_m: float) -> np.ndarray:
    """Empty up to ``x_known_m``, unknown beyond; walls round the 10 x 6 m map's edge."""
    lab = np.full(GEO.shape, UNKNOWN, np.uint8)
    lab[:, : int(x_known_m / 0.1)] = EMPTY
    lab[[0, -1], :] = OCCUPIED
    lab[:, [0, -1]] = OCCUPIED
    return lab


def test_it_drives_to_the_frontier_ahead_and_keeps_its_goal():
    world = _World(_known_west(6.0), Pose2D(2.0, 3.0, 0.0))
    route, ctl = _route(world)
    out = route.tick(0, world.pose, ctl)
    assert route.follower is not None and route.choice is not None
    assert route.choice.frontier[0] == 59  # the last known column
    assert any(c.startswith("speed_to") for c in out) and ctl.speed_v > 0
    first = route.choice
    world.view_ns = 300_000_000  # a new view: replan, same goal while its frontier lasts
    route.tick(300_000_000, world.pose, ctl)
    assert route.choice.goal == first.goal and route.replans == 2


def test_a_path_that_starts_behind_is_begun_by_backing_up():
    world = _World(_known_west(6.0), Pose2D(4.0, 3.0, math.pi))  # facing west, frontier east
    route, ctl = _route(world)
    out = route.tick(0, world.pose, ctl)
    assert out and out[0].startswith("explore: back up")
    assert ctl.speed_v == -2.5 and route.reversals == 1


def test_no_room_behind_means_turning_forward():
    lab = _known_west(6.0)
    lab[20:41, 45] = OCCUPIED  # a wall 0.3 m behind the rear bumper (x = 4.2, facing west)
    world = _World(lab, Pose2D(4.0, 3.0, math.pi))
    route, ctl = _route(world)
    route.tick(0, world.pose, ctl)
    assert route.reversals == 0 and route.follower is not None
    assert route.guard.backward_room_m(world.pose, math.radians(30), 1.0) < 0.2


class _HeldReflex:
    """A reflex that holds the car: what ``_watch_reflex`` reads of one."""

    blocked = True


def test_held_by_the_reflex_with_no_room_behind_the_goal_is_abandoned():
    # before: "explore: held" every stuck_s for ever (seed 2 of the room sat about 65 s so)
    lab = _known_west(6.0)
    lab[20:41, 45] = OCCUPIED  # no room behind (as above)
    world = _World(lab, Pose2D(4.0, 3.0, math.pi))
    route, ctl = _route(world)
    route.bind(world.inputs(), lambda: VehicleState(0, world.pose), lambda t: world.pose,
               _HeldReflex())  # fmt: skip
    route.tick(0, world.pose, ctl)
    first = route.choice
    assert first is not None and route.follower is not None
    route.tick(100_000_000, world.pose, ctl)  # held from here on
    out = route.tick(1_700_000_000, world.pose, ctl)
    assert out == ["explore: held, no room behind: goal abandoned"]
    assert route.goals_abandoned == 1 and route.reversals == 0
    assert route.visited[-1] == pytest.approx(route._cell_xy(first.frontier))
    world.view_ns = 1_700_000_000
    route.tick(1_800_000_000, world.pose, ctl)  # the next view: a goal elsewhere
    assert route.choice is not None and route.choice.frontier != first.frontier


def test_it_backs_up_only_into_cells_its_map_has_seen_empty():
    # facing west at (4, 3): the rear bumper at x 4.2. Nothing looks back, so the unknown
    # cells from x 4.6 on stop the backing up as a wall would (a run with 1.5 m viewpoints
    # backed 3 m west through unseen space into the room's wall); the unknown cells under
    # the car itself (never in a beam) do not
    pose = Pose2D(4.0, 3.0, math.pi)
    room = {}
    for known_m in (6.0, 4.6):
        route, _ = _route(_World(_known_west(known_m), pose))
        route.guard.update(_known_west(known_m), GEO, pose, Pose2D(0.0, 0.0, 0.0))
        room[known_m] = route.guard.backward_room_m(pose, 0.0, 1.0)
    # 0.45 m from the bumper to the first unknown cell's centre, less the 0.15 m margin and
    # half a cell, less up to a 0.05 m sampling step
    assert room[6.0] == pytest.approx(1.0) and 0.05 <= room[4.6] <= 0.25
    under = _known_west(6.0)
    under[27:34, 30:42] = UNKNOWN  # centres x 2.95-4.15, y 2.75-3.35: under the footprint
    route.guard.update(under, GEO, pose, Pose2D(0.0, 0.0, 0.0))
    assert route.guard.backward_room_m(pose, 0.0, 1.0) == pytest.approx(1.0)


def test_the_goal_is_a_viewpoint_aimed_at_the_frontier():
    # the frontier 4 m ahead: the goal lies about 1.8 m short of it (view_distance_m),
    # where the front bumper is still 0.7 m short; without viewpoints, at the frontier
    world = _World(_known_west(6.0), Pose2D(2.0, 3.0, 0.0))
    route, ctl = _route(world)
    route.tick(0, world.pose, ctl)
    fx, gx = route.choice.frontier[0], route.choice.goal[0]
    assert 12 <= fx - gx <= 24
    route, ctl = _route(world, view_distance_m=None)
    route.tick(0, world.pose, ctl)
    assert route.choice.frontier[0] - route.choice.goal[0] <= 5


def test_a_car_nosed_up_beside_a_box_can_still_back_away_from_it():
    # a mapped obstacle inside the side margin beside the front corner (the car stopped
    # next to a box) must not forbid backing up: backing away is what the car needs. Facing
    # east at (3, 3): the footprint spans y 2.64..3.36, a box cell at y 3.45 beside the nose
    lab = _known_west(6.0)
    lab[34, 40:42] = OCCUPIED  # cells centred at y 3.45, x 4.05 and 4.15
    world = _World(lab, Pose2D(3.0, 3.0, 0.0))
    route, _ = _route(world)
    route.guard.update(lab, GEO, world.pose, Pose2D(0.0, 0.0, 0.0))
    assert route.guard.backward_room_m(world.pose, 0.0, 1.0) == pytest.approx(1.0)
    # straight back slides the nose past it; at full lock left the nose swings right, away
    assert route.guard.backward_room_m(world.pose, math.radians(30), 1.0) > 0.5
    # a cell beside the body (0.95 m ahead of the axle, 9 cm off the side): backing at full
    # lock right swings the body left into it, so (almost) no room; at full lock left, away
    side = _known_west(6.0)
    side[34, 39] = OCCUPIED  # centred at (3.95, 3.45)
    route.guard.update(side, GEO, world.pose, Pose2D(0.0, 0.0, 0.0))
    assert route.guard.backward_room_m(world.pose, math.radians(-30), 1.0) < 0.1
    assert route.guard.backward_room_m(world.pose, math.radians(30), 1.0) == pytest.approx(1.0)
    # but a cell inside the footprint itself still gives no room
    lab[30, 40] = OCCUPIED
    route.guard.update(lab, GEO, world.pose, Pose2D(0.0, 0.0, 0.0))
    assert route.guard.backward_room_m(world.pose, 0.0, 1.0) == 0.0


def test_it_stops_when_no_reachable_frontier_is_left():
    lab = _known_west(6.0)
    lab[:, 50] = OCCUPIED  # the frontier behind a wall: unreachable
    world = _World(lab, Pose2D(2.0, 3.0, 0.0))
    route, ctl = _route(world)
    out = route.tick(0, world.pose, ctl)
    assert route.finished and route.finish_reason == "no reachable frontier"
    assert out[-1] == "explore: done (no reachable frontier)" and ctl.speed_v == 0.0


def test_frontiers_outside_the_bounds_do_not_count_and_the_time_limit_ends_it():
    world = _World(_known_west(6.0), Pose2D(2.0, 3.0, 0.0))
    route, ctl = _route(world, bounds_m=(0.0, 0.0, 5.0, 6.0))
    route.tick(0, world.pose, ctl)
    assert route.finish_reason == "no reachable frontier"
    route, ctl = _route(_World(_known_west(6.0), Pose2D(2.0, 3.0, 0.0)), time_limit_s=1.0)
    route.tick(0, world.pose, ctl)
    assert not route.finished
    route.tick(1_000_000_000, world.pose, ctl)
    assert route.finish_reason == "time limit"


def test_configuration():
    base = {"kind": "car_like"}
    assert CarLikeConfig.model_validate(base).avoidance is None  # off unless configured
    cfg = CarLikeConfig.model_validate(
        {**base, "route": {"kind": "explore"}, "avoidance": {"margin_m": 0.2}}
    )
    assert isinstance(cfg.route, ExploreRouteConfig) and cfg.avoidance.margin_m == 0.2
    with pytest.raises(ValidationError, match="speed_m_s"):
        CarLikeConfig.model_validate({**base, "route": {"kind": "explore", "speed_m_s": 0.9}})
    with pytest.raises(ValidationError):
        CarLikeConfig.model_validate({**base, "avoidance": {"margin": 0.2}})


def test_navigation_rows_are_recorded_at_their_stamp_and_the_time_is_put_back(tmp_path):
    from framework.recording import Recorder
    from framework.recording_readback import read_entity_rows

    rrd = tmp_path / "nav.rrd"
    with Recorder("t", path=rrd) as rec:
        rec.set_time(5_000)
        pts = np.array([[0.0, 0.0], [1.0, 0.5]])
        rec.log_navigation(7_000, plan_m=pts, goal_m=pts[-1], frontier_m=pts, path_m=pts)
        assert rec._now_ns == 5_000
        rec.log_navigation(8_000, path_m=pts)
    for leaf, rows in (("plan", 1), ("goal", 1), ("frontier", 1), ("path", 2)):
        assert read_entity_rows(rrd, f"world/navigation/{leaf}") == rows
