"""The drive interface of the thesis (3.4.2, Appendix B DRIVING.C) and its simulated back end.

The vehicle is driven through a LAB-PC data-acquisition card: DAC0 sets the wheel-motor
voltage, PA1 its direction; DAC1 sets the steering-motor voltage, PA0 its direction; ACH0
reads the steering potentiometer. :class:`DriveInterface` is that card: what a hardware back
end implements. :class:`DriveController` is the operator logic of DRIVING.C on top of it
(``speed_incr``, ``speed_decr``, ``stear_left``, ``stear_right``, ``init_stearing``,
``init_all``). :class:`SimulatedDrive` turns the voltages into wheel speed and steering.

DRIVING.C keeps ``Speed`` as a double; the controller keeps it in integer tenths of a volt.
Every state ``speed_incr``/``speed_decr`` can reach from 0 V has been checked to give the
same sequence as the C double arithmetic (``tests/plugins/vehicle/test_drive.py``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque

from plugins.vehicle.kinematics import MotionSegment

# DRIVING.C constants (Appendix B)
STEAR_V = 3.0  # steering motor voltage while steering ("STEAR", max 5 V)
DELTA_V = 0.6  # speed increment per key press ("DELTA")
MOVE_V = 2.5  # first step from standstill: Speed = max(2.5, Speed + DELTA)
MAX_SPEED_V = 4.7  # speed clip
POT_MIN_V = 3.1  # steering feedback at 55 deg ("Min")
POT_MAX_V = 5.0  # steering feedback at 115 deg ("Max")
ANGLE_AT_MIN_DEG = 55.0  # Angle = (Voltage - Min) * 60 / (Max - Min) + 55
ANGLE_SPAN_DEG = 60.0
STRAIGHT_DEG = 85.0  # centre of the pot range: wheels straight
LIMITS_DEG = (ANGLE_AT_MIN_DEG, ANGLE_AT_MIN_DEG + ANGLE_SPAN_DEG)  # 55 (right) .. 115 (left)
# LAB-PC card (3.4.2): 12-bit DACs and ADC
DAC_FULL_SCALE_V = 5.0
ADC_FULL_SCALE_V = 10.0  # assumed unipolar 0..10 V range (the thesis says only "12-bit")
CODES = 4096

_DELTA_DV, _MOVE_DV, _MAX_DV = 6, 25, 47  # the constants in tenths of a volt


def angle_from_voltage(v: float) -> float:
    """Steering angle (deg, 85 = straight, larger = left) from the pot voltage (init_stearing)."""
    return (v - POT_MIN_V) * ANGLE_SPAN_DEG / (POT_MAX_V - POT_MIN_V) + ANGLE_AT_MIN_DEG


def voltage_from_angle(angle_deg: float) -> float:
    """The pot voltage (V) at a steering angle (deg): the inverse of :func:`angle_from_voltage`."""
    return (angle_deg - ANGLE_AT_MIN_DEG) * (POT_MAX_V - POT_MIN_V) / ANGLE_SPAN_DEG + POT_MIN_V


def dac_output(v: float) -> float:
    """What a 12-bit DAC of 0..5 V puts out for ``v``: clipped, 4096 steps of 5 V / 4096."""
    code = min(CODES - 1, max(0, round(v / DAC_FULL_SCALE_V * CODES)))
    return code * DAC_FULL_SCALE_V / CODES


def adc_reading(v: float) -> float:
    """What the 12-bit ADC (0..10 V assumed) reads for ``v``, volts."""
    code = min(CODES - 1, max(0, round(v / ADC_FULL_SCALE_V * CODES)))
    return code * ADC_FULL_SCALE_V / CODES


def speed_incr_dv(speed_dv: int) -> tuple[int, bool | None]:
    """DRIVING.C ``speed_incr`` on ``Speed`` in tenths of a volt: the new value and the
    wheel direction it writes (True = forward; None: PA1 not written)."""
    if speed_dv >= 0:
        return min(_MAX_DV, max(_MOVE_DV, speed_dv + _DELTA_DV)), True
    return (0 if speed_dv >= -_MOVE_DV else speed_dv + _DELTA_DV), None


def speed_decr_dv(speed_dv: int) -> tuple[int, bool | None]:
    """DRIVING.C ``speed_decr``: through 0 V (values <= 2.5 V go to 0), then backward."""
    if speed_dv <= 0:
        return max(-_MAX_DV, min(-_MOVE_DV, speed_dv - _DELTA_DV)), False
    return (0 if speed_dv <= _MOVE_DV else speed_dv - _DELTA_DV), None


def _reachable_levels() -> tuple[float, ...]:
    seen, todo = {0}, deque([0])
    while todo:
        s = todo.popleft()
        for nxt, _ in (speed_incr_dv(s), speed_decr_dv(s)):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return tuple(dv / 10 for dv in sorted(seen))


SPEED_LEVELS_V = _reachable_levels()  # every signed Speed the key presses can reach


class DriveInterface(ABC):
    """The LAB-PC lines of the thesis's electronic interface (3.4.2, fig. 3.12): what a
    hardware back end implements. Voltages in volts; the card quantises to 12 bits."""

    @abstractmethod
    def write_speed_voltage(self, v: float) -> None:
        """DAC0: wheel-motor voltage, 0..5 V (DRIVING.C writes ``fabs(Speed)``)."""

    @abstractmethod
    def write_direction(self, forward: bool) -> None:
        """PA1: wheel-motor direction, True = forward."""

    @abstractmethod
    def write_steering_voltage(self, v: float) -> None:
        """DAC1: steering-motor voltage, 0..5 V (STEAR = 3.0 V while steering, else 0)."""

    @abstractmethod
    def write_steering_direction(self, left: bool) -> None:
        """PA0: steering-motor direction, True = left (the pot voltage rises)."""

    @abstractmethod
    def read_steering_feedback_v(self) -> float:
        """ACH0: the steering potentiometer voltage, volts (3.1 V at 55 deg .. 5.0 V at 115)."""


class DriveController:
    """The operator logic of DRIVING.C on a :class:`DriveInterface` (thesis 3.4.2, App. B).

    Speed keys: :meth:`speed_up` / :meth:`slow_down` (``speed_incr`` / ``speed_decr``),
    :meth:`stop` (``init_all``). Steering: DRIVING.C's ``stear_left`` drives the motor at
    STEAR until the feedback passes the limit or a key is pressed, blocking; here the same
    loop is non-blocking: :meth:`steer_left` / :meth:`steer_right` / :meth:`steer_to` start
    the motor and :meth:`poll` (called every control tick) stops it once the feedback angle
    is within ``tolerance_deg`` of the target, or past it. :meth:`stop_steering` is the key.
    The C loop tests ``Voltage <= Max``, which a pot resting on its stop at exactly 5.0 V
    never ends; the limit is treated as a target like any other.
    """

    def __init__(
        self,
        drive: DriveInterface,
        limits_deg: tuple[float, float] = LIMITS_DEG,
        tolerance_deg: float = 0.5,
    ) -> None:
        self.drive = drive
        self.limits_deg = limits_deg
        self.tolerance_deg = tolerance_deg
        self._speed_dv = 0
        self._target_deg: float | None = None
        self._left = False
        drive.write_speed_voltage(0.0)  # init_all / reset_all
        drive.write_steering_voltage(0.0)

    @property
    def speed_v(self) -> float:
        """DRIVING.C's ``Speed``: signed volts (negative = backward)."""
        return self._speed_dv / 10

    @property
    def steering_target_deg(self) -> float | None:
        """The angle the steering motor is driving to, or None when it is stopped."""
        return self._target_deg

    def _apply_speed(self, new_dv: int, forward: bool | None) -> None:
        self._speed_dv = new_dv
        if forward is not None:
            self.drive.write_direction(forward)
        self.drive.write_speed_voltage(abs(new_dv) / 10)

    def speed_up(self) -> None:
        """``speed_incr``: 0 -> 2.5 -> 3.1 -> 3.7 -> 4.3 -> 4.7 V; from backward, towards 0."""
        self._apply_speed(*speed_incr_dv(self._speed_dv))

    def slow_down(self) -> None:
        """``speed_decr``: 4.7 -> 4.1 -> 3.5 -> 2.9 -> 2.3 -> 0 -> -2.5 -> -3.1 ... -4.7 V."""
        self._apply_speed(*speed_decr_dv(self._speed_dv))

    def stop(self) -> None:
        """``init_all``: Speed = 0, DAC0 = 0 V (the steering is left as it is)."""
        self._apply_speed(0, None)

    def speed_to(self, level_v: float) -> list[str]:
        """Press the speed keys (fewest presses) until ``Speed == level_v``, one of
        :data:`SPEED_LEVELS_V`; returns the presses made."""
        presses = _presses(self._speed_dv, round(level_v * 10))
        for p in presses:
            self.speed_up() if p == "speed_up" else self.slow_down()
        return presses

    def steering_angle_deg(self) -> float:
        """``init_stearing``: the steering angle read from the feedback, degrees."""
        return angle_from_voltage(self.drive.read_steering_feedback_v())

    def steer_left(self) -> None:
        """``stear_left``: turn left until the left limit (or :meth:`stop_steering`)."""
        self.steer_to(self.limits_deg[1])

    def steer_right(self) -> None:
        """``stear_right``: turn right until the right limit (or :meth:`stop_steering`)."""
        self.steer_to(self.limits_deg[0])

    def straight(self) -> None:
        """Steer to 85 deg, wheels straight."""
        self.steer_to(STRAIGHT_DEG)

    def steer_to(self, angle_deg: float) -> None:
        """Drive the steering motor at STEAR towards ``angle_deg`` (clipped to the limits)."""
        target = min(self.limits_deg[1], max(self.limits_deg[0], angle_deg))
        error = target - self.steering_angle_deg()
        if abs(error) <= self.tolerance_deg:
            self.stop_steering()
            return
        left = error > 0
        if self._target_deg is None or left != self._left:
            self.drive.write_steering_direction(left)
            self.drive.write_steering_voltage(STEAR_V)
        self._left, self._target_deg = left, target

    def stop_steering(self) -> None:
        """The key press that ends the steering loop: DAC1 = 0 V."""
        if self._target_deg is not None:
            self.drive.write_steering_voltage(0.0)
        self._target_deg = None

    def poll(self) -> None:
        """One pass of the steering loop: read ACH0, stop the motor at the target."""
        if self._target_deg is None:
            return
        angle = self.steering_angle_deg()
        remaining = self._target_deg - angle if self._left else angle - self._target_deg
        if remaining <= self.tolerance_deg:
            self.stop_steering()


def _presses(start_dv: int, target_dv: int) -> list[str]:
    """Breadth-first search over the key presses from ``start_dv`` to ``target_dv``."""
    back: dict[int, tuple[int, str] | None] = {start_dv: None}
    todo = deque([start_dv])
    while todo and target_dv not in back:
        s = todo.popleft()
        for name, step in (("speed_up", speed_incr_dv), ("slow_down", speed_decr_dv)):
            nxt = step(s)[0]
            if nxt not in back:
                back[nxt] = (s, name)
                todo.append(nxt)
    if target_dv not in back:
        raise ValueError(f"Speed {target_dv / 10} V is not reachable; levels: {SPEED_LEVELS_V}")
    path: list[str] = []
    node = back[target_dv]
    while node is not None:
        path.append(node[1])
        node = back[node[0]]
    return path[::-1]


def speed_for_voltage(v: float, max_speed_m_s: float) -> float:
    """The simulated wheel speed (m/s, >= 0) a DAC0 output voltage asks for: none below the
    2.5 V dead band, otherwise proportional to the voltage, ``max_speed_m_s`` exactly at the
    DAC's output for 4.7 V (the top Speed level)."""
    return 0.0 if v < MOVE_V else max_speed_m_s * v / dac_output(MAX_SPEED_V)


class SimulatedDrive(DriveInterface):
    """The card, the motors and the pot, simulated (gridfuse's choices, not the thesis's):

    wheel motor: speed ``speed_for_voltage(DAC0)`` signed by PA1, reached through a first-order
    lag of ``motor_time_constant_s``; steering motor: turns at ``steering_rate_deg_s`` x
    DAC1 / STEAR (deg/s; + left when PA0; the rate is exact at the DAC's output for STEAR)
    between the mechanical stops ``limits_deg``; pot: :func:`voltage_from_angle`, read
    through the 12-bit ADC. Speeds and angles change only in :meth:`finish`, at the end of
    a simulation step; the lines act at once.
    """

    def __init__(
        self,
        max_speed_m_s: float = 0.5,
        motor_time_constant_s: float = 0.3,
        steering_rate_deg_s: float = 30.0,
        limits_deg: tuple[float, float] = LIMITS_DEG,
        start_steering_deg: float = STRAIGHT_DEG,
    ) -> None:
        self.max_speed_m_s = max_speed_m_s
        self.motor_time_constant_s = motor_time_constant_s
        self.steering_rate_deg_s = steering_rate_deg_s
        self.limits_deg = limits_deg
        self.dac0_v = self.dac1_v = 0.0
        self.forward, self.left = True, False
        self.speed_m_s = 0.0
        self.steering_deg = min(limits_deg[1], max(limits_deg[0], start_steering_deg))

    def write_speed_voltage(self, v: float) -> None:
        self.dac0_v = dac_output(v)

    def write_direction(self, forward: bool) -> None:
        self.forward = forward

    def write_steering_voltage(self, v: float) -> None:
        self.dac1_v = dac_output(v)

    def write_steering_direction(self, left: bool) -> None:
        self.left = left

    def read_steering_feedback_v(self) -> float:
        return adc_reading(voltage_from_angle(self.steering_deg))

    def commanded_speed_m_s(self) -> float:
        """The signed speed the wheel motor is driven towards, m/s."""
        v = speed_for_voltage(self.dac0_v, self.max_speed_m_s)
        return v if self.forward else -v

    def steering_rate_now_deg_s(self) -> float:
        """The signed rate (deg/s, + left) the steering motor turns at now."""
        rate = self.steering_rate_deg_s * self.dac1_v / dac_output(STEAR_V)
        return rate if self.left else -rate

    def motion(self, duration_s: float) -> MotionSegment:
        """The exact motion of the next ``duration_s`` with the lines as they are."""
        return MotionSegment(
            self.speed_m_s,
            self.commanded_speed_m_s(),
            self.motor_time_constant_s,
            self.steering_deg,
            self.steering_rate_now_deg_s(),
            self.limits_deg,
            duration_s,
        )

    def finish(self, segment: MotionSegment, t_s: float) -> None:
        """Take the physical state ``t_s`` into ``segment`` (the end of a step)."""
        self.speed_m_s = segment.speed(t_s)
        self.steering_deg = segment.steering_deg(t_s)

    def halt(self) -> None:
        """The wheels stop dead (a collision)."""
        self.speed_m_s = 0.0
