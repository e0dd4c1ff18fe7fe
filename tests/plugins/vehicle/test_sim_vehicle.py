"""The ``car_like`` vehicle: exact motion, state() semantics, collisions, registration."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pytest
import yaml
from pydantic import ValidationError

import framework.builtins
import plugins.vehicle.plugin
from framework.config.pipeline import pipeline_model
from framework.geometry import wrap_angle
from framework.plugin_manager import load_plugins
from framework.sim.world import World, WorldConfig
from plugins.vehicle.drive import dac_output
from plugins.vehicle.sim_vehicle import CarLikeConfig, CarLikeVehicle

S = 1_000_000_000  # ns per second
TOP = ["speed_up"] * 5  # 0 -> 4.7 V
BACK = ["slow_down"] * 5  # 0 -> -4.7 V


def make(world: World | None = None, commands: Sequence[str] = (), **fields: Any) -> CarLikeVehicle:
    route = {"kind": "script", "commands": [{"at_s": 0.0, "command": c} for c in commands]}
    cfg = CarLikeConfig.model_validate({"kind": "car_like", "route": route, **fields})
    return CarLikeVehicle(cfg, world)


def box_world(center: tuple[float, float], size: tuple[float, float]) -> World:
    cfg = WorldConfig(
        name="box",
        bounds_m=(-10, -10, 20, 20),
        obstacles=[{"kind": "box", "center_m": center, "size_m": size}],
    )
    return World.from_config(cfg)


@pytest.mark.parametrize(("keys", "heading_deg"), [(TOP, 30.0), (BACK, -120.0)])
def test_straight_line_matches_the_analytic_pose(keys: list[str], heading_deg: float) -> None:
    v = make(commands=keys, motor_time_constant_s=0.0, start_pose=(1.0, 2.0, heading_deg))
    speed = (1.0 if keys is TOP else -1.0) * 0.5
    th = math.radians(heading_deg)
    for stamp in (123_456_789, 3 * S + 7, 10 * S):  # on and off the simulation grid
        v.advance_to(stamp)
        st = v.state(stamp)
        t = stamp / S
        assert st.pose.x == pytest.approx(1.0 + speed * t * math.cos(th), abs=1e-9)
        assert st.pose.y == pytest.approx(2.0 + speed * t * math.sin(th), abs=1e-9)
        assert st.pose.theta == pytest.approx(th, abs=1e-12)
        assert st.speed_m_s == speed and st.steering_rad == pytest.approx(0.0, abs=2e-3)
        assert st.wheel_travel_m == pytest.approx(speed * t, abs=1e-9)
        assert st.stamp_ns == stamp


@pytest.mark.parametrize(("steer_deg", "keys"), [(115.0, TOP), (55.0, TOP), (115.0, BACK)])
def test_full_lock_drives_the_minimum_circle(steer_deg: float, keys: list[str]) -> None:
    v = make(commands=keys, motor_time_constant_s=0.0, start_steering_deg=steer_deg)
    delta = math.radians(steer_deg - 85.0)
    r = 0.90 / math.tan(delta)
    speed = 0.5 if keys is TOP else -0.5
    period_s = 2 * math.pi * abs(r) / 0.5
    for k in range(1, 41):
        stamp = round(k / 40 * period_s * S)
        v.advance_to(stamp)
        st = v.state(stamp)
        assert math.hypot(st.pose.x, st.pose.y - r) == pytest.approx(abs(r), abs=1e-9)
        expected_th = speed * stamp / S / r
        assert wrap_angle(st.pose.theta - expected_th) == pytest.approx(0.0, abs=1e-8)
        assert st.steering_rad == pytest.approx(delta)
    assert math.hypot(st.pose.x, st.pose.y) < 1e-6  # back at the start after one revolution
    assert st.wheel_travel_m == pytest.approx(speed * period_s, abs=1e-8)


def test_motor_lag_63_percent_after_one_time_constant() -> None:
    v = make(commands=TOP, motor_time_constant_s=0.3)
    v.advance_to(300_000_000)
    assert v.state(300_000_000).speed_m_s == pytest.approx(0.5 * (1 - math.exp(-1)), abs=1e-12)
    v.advance_to(400_000_000)
    first = next(k for k in range(400) if v.state(k * 1_000_000).speed_m_s >= 0.632 * 0.5)
    assert abs(first * 1_000_000 - 300_000_000) <= 10_000_000  # within one sim step


def test_state_is_exact_and_independent_of_how_time_is_advanced() -> None:
    cmds = [*TOP, "steer_left"]
    dense, sparse = make(commands=cmds), make(commands=cmds)
    for k in range(1, 3001):
        dense.advance_to(k * 1_000_000)  # every ms
    sparse.advance_to(1_700_000_123)
    sparse.advance_to(3 * S)
    for stamp in (2_000_000_000, 2_345_678_901, 3 * S):
        assert dense.state(stamp) == sparse.state(stamp)
    assert sparse.state(3 * S).steering_rad == pytest.approx(math.radians(30.0), abs=0.01)
    with pytest.raises(ValueError, match="ahead"):
        sparse.state(3 * S + 1)
    with pytest.raises(ValueError, match="older"):
        sparse.state(S)  # history_s = 1.0 before 3 s
    with pytest.raises(ValueError, match="monotone"):
        sparse.advance_to(2 * S)


def test_initial_state_before_any_step() -> None:
    v = make(start_pose=(1.0, -1.0, 90.0))
    st = v.state(0)
    assert (st.pose.x, st.pose.y, st.pose.theta) == (1.0, -1.0, math.pi / 2)
    assert st.speed_m_s == 0.0 and st.wheel_travel_m == 0.0
    assert v.footprint_m == (1.30, 0.72) and v.footprint_rect_m == pytest.approx(
        (-0.2, 1.1, -0.36, 0.36)
    )


def _drive_into(world: World, seconds: float, **fields: Any) -> tuple[CarLikeVehicle, list[str]]:
    v = make(world, commands=["speed_up"] * 3, **fields)  # 3.7 V
    events: list[str] = []
    for k in range(1, round(seconds * 100) + 1):
        v.advance_to(k * 10_000_000 + 3)
        events += v.events()
    return v, events


def test_driving_into_a_box_stops_just_touching_with_one_event() -> None:
    world = box_world((5.5, 0.0), (1.0, 2.0))  # its face at x = 5.0
    v, events = _drive_into(world, 30.0)
    assert len(events) == 1
    assert events[0].startswith("collision at t=") and "obstacle polygon 0" in events[0]
    assert v.stopped_by_collision
    end = v.state(30 * S)
    front = end.pose.x + 1.10
    step_travel = 0.5 * dac_output(3.7) / dac_output(4.7) * 0.01
    assert 5.0 - step_travel <= front <= 5.0
    assert 5.0 - front < 1e-6  # bisection to the nanosecond
    assert end.speed_m_s == 0.0
    v.controller.speed_up()  # keys after the crash do nothing
    v.advance_to(40 * S)
    assert v.state(40 * S).pose == end.pose and v.state(40 * S).wheel_travel_m == end.wheel_travel_m
    assert v.events() == []


def test_collision_event_is_not_posted_before_its_time() -> None:
    world = box_world((5.5, 0.0), (1.0, 2.0))
    first, _ = _drive_into(world, 30.0)
    t_c = first._stopped_ns
    assert t_c is not None
    v = make(world, commands=["speed_up"] * 3)
    v.advance_to(t_c - 1)  # the step holding t_c has run: the contact is known, not yet due
    assert v.events() == [] and v.state(t_c - 1).speed_m_s > 0
    v.advance_to(t_c)
    assert len(v.events()) == 1 and v.state(t_c).speed_m_s == 0.0


def test_a_disc_hit_at_the_corner_and_collision_off() -> None:
    world = World.from_config(
        WorldConfig(
            name="disc",
            bounds_m=(-10, -10, 20, 20),
            obstacles=[{"kind": "circle", "center_m": (4.0, 0.6), "radius_m": 0.3}],
        )
    )
    v, events = _drive_into(world, 30.0)
    assert len(events) == 1 and "circle 0" in events[0]
    p = v.state(30 * S).pose
    # front-left corner (x + 1.10, 0.36) touches the disc
    assert math.hypot(p.x + 1.10 - 4.0, 0.36 - 0.6) == pytest.approx(0.3, abs=1e-6)
    v, events = _drive_into(world, 30.0, world_collision=False)
    assert events == [] and v.state(30 * S).pose.x > 10.0


def test_starting_inside_an_obstacle_never_moves() -> None:
    world = box_world((0.5, 0.0), (0.2, 0.2))  # under the vehicle
    v, events = _drive_into(world, 2.0)
    assert len(events) == 1 and "t=0.000000 s" in events[0]
    assert v.state(2 * S).pose.x == 0.0


def test_config_validation() -> None:
    with pytest.raises(ValidationError, match="steering_limits_deg"):
        CarLikeConfig(kind="car_like", steering_limits_deg=(90.0, 110.0))
    with pytest.raises(ValidationError, match="axles"):
        CarLikeConfig(kind="car_like", wheelbase_m=1.2)
    with pytest.raises(ValidationError, match="exceeds max_speed"):
        CarLikeConfig.model_validate(
            {
                "kind": "car_like",
                "route": {"kind": "waypoints", "points_m": [[0, 0], [1, 0]], "speed_m_s": 0.9},
            }
        )


PIPELINE = """
name: car
run: {duration_s: 1.0}
vehicle:
  kind: car_like
  start_pose: [1.0, 2.0, 90.0]
  route:
    kind: waypoints
    points_m: [[1, 2], [1, 6], [5, 6]]
    speed_m_s: 0.4
    lookahead_m: 1.5
sensors:
  - {name: pose, kind: true_pose, period_s: 0.1}
fusion: {kind: global_grid}
"""


def test_registered_and_valid_in_a_pipeline() -> None:
    loaded = load_plugins(
        strict=True,
        entry_points=False,
        extra=[("core", framework.builtins), ("vehicle", plugins.vehicle.plugin)],
    )
    assert loaded.registry.vehicles.get("car_like") is CarLikeVehicle
    cfg = pipeline_model(loaded.registry).model_validate(yaml.safe_load(PIPELINE))
    vehicle = CarLikeVehicle(cfg.vehicle)
    vehicle.advance_to(S)
    assert vehicle.state(S).pose.y > 2.0
