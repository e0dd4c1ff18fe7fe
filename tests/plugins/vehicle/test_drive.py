"""The drive interface of DRIVING.C: voltage mapping, speed keys, steering loop, sim drive."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from plugins.vehicle.drive import (
    SPEED_LEVELS_V,
    DriveController,
    DriveInterface,
    SimulatedDrive,
    adc_reading,
    angle_from_voltage,
    dac_output,
    speed_for_voltage,
    voltage_from_angle,
)


class RecordingDrive(DriveInterface):
    """A back end that records every write and reads a fixed feedback voltage."""

    def __init__(self, feedback_v: float = 4.05) -> None:
        self.writes: list[tuple[str, object]] = []
        self.feedback_v = feedback_v

    def write_speed_voltage(self, v: float) -> None:
        self.writes.append(("dac0", round(v, 9)))

    def write_direction(self, forward: bool) -> None:
        self.writes.append(("pa1", forward))

    def write_steering_voltage(self, v: float) -> None:
        self.writes.append(("dac1", round(v, 9)))

    def write_steering_direction(self, left: bool) -> None:
        self.writes.append(("pa0", left))

    def read_steering_feedback_v(self) -> float:
        return self.feedback_v


# DRIVING.C speed_incr / speed_decr with C double arithmetic, as printed in Appendix B
def c_speed_incr(speed: float) -> float:
    if speed >= 0:
        speed = max(2.5, speed + 0.6)
        return 4.7 if speed >= 4.7 else speed
    return 0.0 if speed >= -2.5 else speed + 0.6


def c_speed_decr(speed: float) -> float:
    if speed <= 0:
        speed = min(-2.5, speed - 0.6)
        return -4.7 if speed <= -4.7 else speed
    return 0.0 if speed <= 2.5 else speed - 0.6


def test_steering_feedback_mapping_reproduces_the_thesis_constants() -> None:
    assert voltage_from_angle(85.0) == pytest.approx((85 - 55) * 1.9 / 60 + 3.1)
    assert voltage_from_angle(85.0) == pytest.approx(4.05)
    assert voltage_from_angle(55.0) == pytest.approx(3.1)
    assert voltage_from_angle(115.0) == pytest.approx(5.0)
    for v in (3.1, 3.5, 4.05, 5.0):
        assert voltage_from_angle(angle_from_voltage(v)) == pytest.approx(v)
    assert angle_from_voltage(4.05) == pytest.approx(85.0)


def test_speed_up_from_standstill_follows_speed_incr() -> None:
    drive = RecordingDrive()
    ctl = DriveController(drive)
    drive.writes.clear()
    seen = []
    for _ in range(6):
        ctl.speed_up()
        seen.append(ctl.speed_v)
    assert seen == [2.5, 3.1, 3.7, 4.3, 4.7, 4.7]
    # each press writes PA1 = forward then DAC0 = |Speed| (DIG_Out_Port(board,0,2), AO_VWrite)
    assert drive.writes[:2] == [("pa1", True), ("dac0", 2.5)]
    assert [w for w in drive.writes if w[0] == "dac0"][-1] == ("dac0", 4.7)


def test_slow_down_goes_through_zero_then_backward_and_back() -> None:
    drive = RecordingDrive()
    ctl = DriveController(drive)
    for _ in range(5):
        ctl.speed_up()
    down = []
    for _ in range(11):
        ctl.slow_down()
        down.append(ctl.speed_v)
    assert down == [4.1, 3.5, 2.9, 2.3, 0.0, -2.5, -3.1, -3.7, -4.3, -4.7, -4.7]
    assert drive.writes[-2:] == [("pa1", False), ("dac0", 4.7)]  # backward at 4.7 V
    up = []
    for _ in range(7):
        ctl.speed_up()
        up.append(ctl.speed_v)
    assert up == [-4.1, -3.5, -2.9, -2.3, 0.0, 2.5, 3.1]


@given(st.lists(st.booleans(), max_size=60))
def test_controller_equals_the_c_double_arithmetic(presses: list[bool]) -> None:
    ctl = DriveController(RecordingDrive())
    c_speed = 0.0
    for up in presses:
        if up:
            ctl.speed_up()
            c_speed = c_speed_incr(c_speed)
        else:
            ctl.slow_down()
            c_speed = c_speed_decr(c_speed)
        assert ctl.speed_v == pytest.approx(c_speed, abs=1e-9)


def test_reachable_speed_levels() -> None:
    moving = [2.5, 2.9, 3.1, 3.5, 3.7, 4.1, 4.3, 4.7]
    assert SPEED_LEVELS_V == tuple([-v for v in reversed(moving)] + [-2.3, 0.0, 2.3] + moving)


def test_speed_to_presses_the_fewest_keys() -> None:
    ctl = DriveController(RecordingDrive())
    assert ctl.speed_to(4.1) == ["speed_up"] * 5 + ["slow_down"]
    assert ctl.speed_v == 4.1
    assert ctl.speed_to(-2.5) == ["slow_down"] * 5  # 3.5, 2.9, 2.3, 0, -2.5
    with pytest.raises(ValueError, match="not reachable"):
        ctl.speed_to(3.0)


def test_dac_quantisation_and_dead_band() -> None:
    assert dac_output(2.5) == 2.5  # code 2048
    assert dac_output(1.0) == 819 * 5.0 / 4096
    assert dac_output(7.0) == 4095 * 5.0 / 4096 and dac_output(-1.0) == 0.0
    assert abs(dac_output(4.7) - 4.7) <= 5.0 / 4096 / 2
    assert adc_reading(4.05) == round(4.05 / 10 * 4096) * 10 / 4096
    assert speed_for_voltage(dac_output(2.3), 0.5) == 0.0
    assert speed_for_voltage(dac_output(2.49), 0.5) == 0.0
    assert speed_for_voltage(dac_output(2.5), 0.5) == pytest.approx(0.5 * 2.5 / 4.7, rel=1e-3)
    assert speed_for_voltage(dac_output(4.7), 0.5) == 0.5


def test_a_voltage_in_the_dead_band_does_not_move_the_wheels() -> None:
    drive = SimulatedDrive()
    drive.write_speed_voltage(2.4)
    for _ in range(100):
        seg = drive.motion(0.01)
        assert seg.distance(0.01) == 0.0
        drive.finish(seg, 0.01)
    assert drive.speed_m_s == 0.0


def _run(drive: SimulatedDrive, ctl: DriveController, seconds: float, dt: float = 0.01) -> float:
    """Poll and move until the steering loop stops; returns the time it took."""
    t = 0.0
    while ctl.steering_target_deg is not None and t < seconds:
        ctl.poll()
        drive.finish(drive.motion(dt), dt)
        t += dt
    return t


def test_steer_left_runs_at_stear_until_the_limit() -> None:
    drive = SimulatedDrive(steering_rate_deg_s=30.0)
    ctl = DriveController(drive, tolerance_deg=0.5)
    assert ctl.steering_angle_deg() == pytest.approx(85.0, abs=0.1)
    ctl.steer_left()
    assert drive.left and drive.dac1_v == dac_output(3.0)
    assert drive.steering_rate_now_deg_s() == pytest.approx(30.0)
    t = _run(drive, ctl, 5.0)
    assert drive.dac1_v == 0.0
    assert 114.5 - 0.31 <= drive.steering_deg <= 115.0
    assert t == pytest.approx(1.0, abs=0.03)
    ctl.steer_right()
    assert not drive.left
    _run(drive, ctl, 5.0)
    assert 55.0 <= drive.steering_deg <= 55.5 + 0.31


@pytest.mark.parametrize("target", [70.0, 85.0, 101.3])
def test_steer_to_stops_within_the_tolerance(target: float) -> None:
    drive = SimulatedDrive(start_steering_deg=95.0)
    ctl = DriveController(drive, tolerance_deg=0.5)
    ctl.steer_to(target)
    _run(drive, ctl, 5.0)
    assert abs(ctl.steering_angle_deg() - target) <= 0.5 + 0.1
    ctl.steer_to(target)  # already there: the motor is not started
    assert ctl.steering_target_deg is None and drive.dac1_v == 0.0


def test_stop_steering_is_the_key_press() -> None:
    drive = SimulatedDrive()
    ctl = DriveController(drive)
    ctl.steer_left()
    for _ in range(20):
        ctl.poll()
        drive.finish(drive.motion(0.01), 0.01)
    ctl.stop_steering()
    angle = drive.steering_deg
    drive.finish(drive.motion(0.5), 0.5)
    assert drive.steering_deg == angle == pytest.approx(85.0 + 20 * 0.3)


def test_motor_lag_reaches_63_percent_after_one_time_constant() -> None:
    drive = SimulatedDrive(max_speed_m_s=0.5, motor_time_constant_s=0.3)
    ctl = DriveController(drive)
    ctl.speed_to(4.7)
    target = drive.commanded_speed_m_s()
    assert target == 0.5
    dt, speeds = 0.01, [0.0]
    for _ in range(60):
        drive.finish(drive.motion(dt), dt)
        speeds.append(drive.speed_m_s)
    assert speeds[30] == pytest.approx((1 - math.exp(-1)) * target, abs=1e-12)  # t = tau
    first = next(k for k, v in enumerate(speeds) if v >= 0.632 * target)
    assert abs(first - 30) <= 1  # within one step of tau
    ctl.speed_to(-4.7)  # reversing: the lag runs through zero
    assert drive.commanded_speed_m_s() == -0.5 and not drive.forward
