"""``odometry``: dead reckoning from the wheel encoder and the steering potentiometer
(thesis 3.4.1: "an incremental wheel encoder was developed to be used for vehicle's position
recovery by dead reckoning"; 3.4.6: the room views are registered this way).

Consumes ``encoders/wheel`` (:class:`EncoderCounts`) and ``encoders/steering``
(:class:`SteeringReading`) and posts a :class:`PoseObservation` with its covariance on
``pose`` at every wheel sample, i.e. at the wheel encoder's rate.

Motion model (bicycle model about the rear-axle midpoint, wheelbase ``L``). Between two wheel
samples the rear axle rolls ``ds`` (signed 16-bit counter difference times ``pi D / cpr``)
at the steering angle ``delta``: with ``steering_interpolation: mean`` (the default) the
mean of the steering in effect at the two samples (each the latest reading with stamp <=
the sample's; on equal stamps the blackboard delivers ``encoders/steering`` first), with
``hold`` the latest reading alone. With curvature ``k = tan(delta) / L`` the step is the
exact arc::

    dtheta = k ds,   chord = ds sinc(dtheta / 2),   phi = theta + dtheta / 2
    x' = x + chord cos(phi),   y' = y + chord sin(phi),   theta' = theta + dtheta

(sinc(h) = sin(h)/h, a series near 0), exact for straight lines and for circles of radius
``L / tan(delta)``. Holding the latest reading (``hold``) is a zero-order hold: when the
steering moves between samples, every step takes the angle at its end, a model error that
does not average out where the car steers, stops and backs up as often as the exploring car
does (room_explore seed 7 with every encoder noise off: heading 3.2 deg off after 200 s
with ``hold``; see plugins/encoders/README.md). The mean of the angles at both ends (the
trapezoid rule, exact while the steering turns at a constant rate) takes most of it out
(0.03 deg there), provided the steering is read at the wheel's rate, as the pipelines do
(both 50 Hz): read less often, the angles in effect are stale at both ends and the mean
gains nothing.

Error model (EKF-style, documented in README.md; it describes the held reading: under
``mean`` the first moving step after a new reading carries half of each reading's error,
while the model charges the new one's whole, as README.md says with what the checks gave).
The measured step is ``ds = (1 + eps) ds_true + w + q_k - q_{k-1}`` and
``delta = delta_true + e_delta``:

- ``eps ~ N(0, slip_sigma^2)``: the wheel's per-run scale error, constant over the run;
- ``w ~ N(0, k_d |ds|)``, ``k_d = slip_walk_sigma_m^2 / 1 m``: random-walk slip per step;
- ``q_k`` ~ uniform, variance ``c^2 / 12`` (``c`` metres per count): the counter's
  quantisation error at sample k (it telescopes: differences do not accumulate it);
- ``e_delta ~ N(0, sigma_steer^2)``: the error of the steering reading being held (declared
  by the reading, or ``steering_sigma_deg``); the same error persists over every step that
  holds the same reading.

Because ``eps``, ``q_{k-1}`` and ``e_delta`` are shared between steps, the pose error is
propagated jointly with them (an augmented state ``[x, y, theta, eps, e_delta, q]``), which
is what keeps the posted 3x3 covariance honest; this module stores only the parts that change:
``P`` (pose), ``C = cov(pose, eps)``, ``D = cov(pose, e_delta)``, ``Q = cov(pose, q)``.
With ``F`` the Jacobian of the step in the pose, ``g_s`` and ``g_d`` in ``ds`` and ``delta``::

    P' = F P F' + sym(ds F C - F Q, g_s) + sym(F D, g_d)
         + (sigma_eps^2 ds^2 + k_d |ds| + 2 c^2/12) g_s g_s' + sigma_steer^2 g_d g_d'
    C' = F C + sigma_eps^2 ds g_s,   D' = F D + sigma_steer^2 g_d,   Q' = (c^2/12) g_s

with ``sym(a, b) = a b' + b a'``; a new steering reading resets ``D`` to 0 (its error is
new). A wheel sample with no count change leaves the state as it is.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from framework.config.references import SENSOR_REFERENCE
from framework.geometry import Pose2D
from framework.observations import Observation, make_pose_observation
from framework.sensors import TOPIC_POSE, LogicalSensor, Posting, SensorConfig, SensorContext
from plugins.encoders.observations import (
    TOPIC_STEERING,
    TOPIC_WHEEL,
    EncoderCounts,
    SteeringReading,
)
from plugins.encoders.wheel import (
    COUNTER_MODULUS,
    DEFAULT_SLIP_SIGMA,
    DEFAULT_SLIP_WALK_SIGMA_M,
    DEFAULT_WHEEL_DIAMETER_M,
    metres_per_count,
)

DEFAULT_WHEELBASE_M = 0.90
_HALF = COUNTER_MODULUS >> 1
_MASK = COUNTER_MODULUS - 1
_SERIES_H = 1e-2  # below this |dtheta/2| the sinc and its derivative use their series
_COV_CHUNK = 1024  # posted covariances per preallocated (n, 3, 3) chunk

STATE_SIZE = 18
State = tuple[float, ...]
"""The odometry state, 18 floats: ``x, y, theta`` (m, m, rad; theta unwrapped), the pose
covariance ``pxx, pxy, pxt, pyy, pyt, ptt``, then ``C``, ``D`` and ``Q`` (3 each, in
x, y, theta order): the pose's covariances with eps, e_delta and the last quantisation error.
The sensor keeps it in a float64 array that the kernel updates in place."""


def initial_state(pose: Pose2D, sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> State:
    """The state at the start pose with independent 1-sigma errors (m, m, rad)."""
    sx, sy, st = (float(v) for v in sigma)
    pose_xyt = (float(pose.x), float(pose.y), float(pose.theta))
    return pose_xyt + (sx * sx, 0.0, 0.0, sy * sy, 0.0, st * st) + (0.0,) * 9


def covariance(s: State) -> np.ndarray:
    """The 3x3 pose covariance (x, y, theta) held in a state, a new array."""
    return _read(_as_array(s))[3]


def propagate(
    s: State,
    ds: float,
    delta: float,
    wheelbase_m: float,
    var_walk: float,
    var_q: float,
    var_eps: float,
    var_delta: float,
) -> State:
    """One odometry step: the rear axle rolls ``ds`` m at steering ``delta`` rad (module
    docstring). ``var_walk`` = k_d |ds| (m^2), ``var_q`` = c^2 / 12 (m^2), ``var_eps`` (scale
    error, 1), ``var_delta`` (held reading, rad^2). Checks its arguments, then runs the
    compiled kernel (which the sensor's hot path calls directly)."""
    args = (ds, delta, wheelbase_m, var_walk, var_q, var_eps, var_delta)
    if not all(math.isfinite(a) for a in args):
        raise ValueError(f"arguments must be finite, got {args}")
    if wheelbase_m <= 0 or min(var_walk, var_q, var_eps, var_delta) < 0:
        raise ValueError("need wheelbase_m > 0 and variances >= 0")
    if not -math.pi / 2 < delta < math.pi / 2:
        raise ValueError(f"steering angle must be within (-pi/2, pi/2) rad, got {delta}")
    a = _as_array(s)
    _step(
        a,
        float(ds),
        float(delta),
        float(wheelbase_m),
        float(var_walk),
        float(var_q),
        float(var_eps),
        float(var_delta),
        False,
    )
    return tuple(a.tolist())


def _as_array(s: State) -> np.ndarray:
    a = np.array(s, dtype=np.float64)
    if a.shape != (STATE_SIZE,) or not np.all(np.isfinite(a)):
        raise ValueError(f"state must be {STATE_SIZE} finite floats, got {s!r}")
    return a


@njit(cache=True)
def _read(s: np.ndarray) -> tuple[float, float, float, np.ndarray]:  # pragma: no cover
    """Pose (x, y, theta wrapped to [-pi, pi)) and a new 3x3 covariance from state ``s``."""
    c = np.empty((3, 3))
    c[0, 0], c[0, 1], c[0, 2] = s[3], s[4], s[5]
    c[1, 0], c[1, 1], c[1, 2] = s[4], s[6], s[7]
    c[2, 0], c[2, 1], c[2, 2] = s[5], s[7], s[8]
    return s[0], s[1], (s[2] + math.pi) % (2.0 * math.pi) - math.pi, c


@njit(cache=True)
def _step(
    s: np.ndarray,
    ds: float,
    delta: float,
    wheelbase_m: float,
    var_walk: float,
    var_q: float,
    var_eps: float,
    var_delta: float,
    new_reading: bool,
) -> None:  # pragma: no cover - compiled
    """:func:`propagate`'s kernel, in place on the state array ``s``; ``new_reading``: the
    steering reading is new since the last step (``D`` starts from 0). Scalar code, ~60
    flops."""
    if new_reading:
        s[12] = s[13] = s[14] = 0.0
    x, y, th, pxx, pxy, pxt, pyy, pyt, ptt = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
    cx, cy, ct, dx, dy, dt, qx, qy, qt = (
        s[9],
        s[10],
        s[11],
        s[12],
        s[13],
        s[14],
        s[15],
        s[16],
        s[17],
    )
    t = math.tan(delta)
    k = t / wheelbase_m
    h = 0.5 * k * ds
    if -_SERIES_H < h < _SERIES_H:
        h2 = h * h
        sinc = 1.0 - h2 * (1.0 / 6.0 - h2 / 120.0)
        dsinc = -h * (1.0 / 3.0 - h2 * (1.0 / 30.0 - h2 / 840.0))
    else:
        sh, ch = math.sin(h), math.cos(h)
        sinc = sh / h
        dsinc = (h * ch - sh) / (h * h)
    chord = ds * sinc
    cp, sp = math.cos(th + h), math.sin(th + h)
    ex, ey = chord * cp, chord * sp  # the step in x and y; F = [[1,0,-ey],[0,1,ex],[0,0,1]]
    th1 = th + 2.0 * h
    gsx, gsy, gst = math.cos(th1), math.sin(th1), k  # d(x', y', theta') / d ds
    dk = (1.0 + t * t) / wheelbase_m  # d k / d delta
    dc = 0.5 * ds * ds * dsinc * dk  # d chord / d delta
    hd = 0.5 * ds * dk  # d phi / d delta
    gdx, gdy, gdt = dc * cp - ey * hd, dc * sp + ex * hd, ds * dk  # d(x', y', theta') / d delta
    # F P F'
    fxx = pxx - 2.0 * ey * pxt + ey * ey * ptt
    fxy = pxy - ey * pyt + ex * pxt - ey * ex * ptt
    fxt = pxt - ey * ptt
    fyy = pyy + 2.0 * ex * pyt + ex * ex * ptt
    fyt = pyt + ex * ptt
    # F C, F D, F Q
    acx, acy = cx - ey * ct, cy + ex * ct
    mx, my, mt = dx - ey * dt, dy + ex * dt, dt
    ux = ds * acx - (qx - ey * qt)
    uy = ds * acy - (qy + ex * qt)
    ut = ds * ct - qt
    ws = var_eps * ds * ds + var_walk + 2.0 * var_q
    wd = var_delta
    nxx = fxx + 2.0 * (ux * gsx + mx * gdx) + ws * gsx * gsx + wd * gdx * gdx
    nxy = fxy + ux * gsy + gsx * uy + mx * gdy + gdx * my + ws * gsx * gsy + wd * gdx * gdy
    nxt = fxt + ux * gst + gsx * ut + mx * gdt + gdx * mt + ws * gsx * gst + wd * gdx * gdt
    nyy = fyy + 2.0 * (uy * gsy + my * gdy) + ws * gsy * gsy + wd * gdy * gdy
    nyt = fyt + uy * gst + gsy * ut + my * gdt + gdy * mt + ws * gsy * gst + wd * gdy * gdt
    ntt = ptt + 2.0 * (ut * gst + mt * gdt) + ws * gst * gst + wd * gdt * gdt
    es = var_eps * ds
    s[0], s[1], s[2] = x + ex, y + ey, th1
    s[3], s[4], s[5], s[6], s[7], s[8] = nxx, nxy, nxt, nyy, nyt, ntt
    s[9], s[10], s[11] = acx + es * gsx, acy + es * gsy, ct + es * gst
    s[12], s[13], s[14] = mx + wd * gdx, my + wd * gdy, mt + wd * gdt
    s[15], s[16], s[17] = var_q * gsx, var_q * gsy, var_q * gst


P_WHEELBASE, P_K_D, P_VAR_Q, P_VAR_EPS, P_OFFSET = range(5)
"""Indices of the sensor's constant parameters in the array :func:`_wheel_sample` reads:
wheelbase (m), ``k_d`` (m^2 / m), ``c^2 / 12`` (m^2), ``slip_sigma^2`` and the vehicle-frame
origin's offset ahead of the rear axle (m)."""


@njit(cache=True)
def _wheel_sample(
    s: np.ndarray,
    params: np.ndarray,
    cov_out: np.ndarray,
    ds: float,
    delta: float,
    var_delta: float,
    new_reading: bool,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """The sensor's per-wheel-sample kernel: :func:`_step` by ``ds`` m at ``delta`` rad
    (none when ``ds == 0``), then the pose at the vehicle-frame origin ``params[P_OFFSET]``
    m ahead of the rear axle: returns ``(x, y, theta)`` (m, m, rad in ``[-pi, pi)``) and
    writes its 3x3 covariance ``J P J'`` into ``cov_out``. One call per sample, so that
    the posted pose costs one crossing into compiled code and no array allocation."""
    if ds != 0.0:
        _step(
            s,
            ds,
            delta,
            params[P_WHEELBASE],
            params[P_K_D] * abs(ds),
            params[P_VAR_Q],
            params[P_VAR_EPS],
            var_delta,
            new_reading,
        )
    x, y = s[0], s[1]
    th = (s[2] + math.pi) % (2.0 * math.pi) - math.pi
    pxx, pxy, pxt, pyy, pyt, ptt = s[3], s[4], s[5], s[6], s[7], s[8]
    off = params[P_OFFSET]
    if off != 0.0:
        c, sn = math.cos(th), math.sin(th)
        a, b = -off * sn, off * c  # J = [[1, 0, a], [0, 1, b], [0, 0, 1]]
        x, y = x + off * c, y + off * sn
        pxx, pxy, pyy = (
            pxx + 2.0 * a * pxt + a * a * ptt,
            pxy + a * pyt + b * pxt + a * b * ptt,
            pyy + 2.0 * b * pyt + b * b * ptt,
        )
        pxt, pyt = pxt + a * ptt, pyt + b * ptt
    m = cov_out
    m[0, 0], m[0, 1], m[0, 2] = pxx, pxy, pxt
    m[1, 0], m[1, 1], m[1, 2] = pxy, pyy, pyt
    m[2, 0], m[2, 1], m[2, 2] = pxt, pyt, ptt
    return x, y, th


class OdometryConfig(SensorConfig):
    kind: Literal["odometry"] = Field(description="Dead reckoning from wheel + steering.")
    wheel_source: str | None = Field(
        None,
        description="Name of the wheel_encoder to use (None: the first one heard).",
        json_schema_extra=SENSOR_REFERENCE,
    )
    steering_source: str | None = Field(
        None,
        description="Name of the steering_pot to use (None: the first one heard).",
        json_schema_extra=SENSOR_REFERENCE,
    )
    wheel_diameter_m: float = Field(
        DEFAULT_WHEEL_DIAMETER_M, gt=0, description="Encoded wheel's diameter, metres."
    )
    wheelbase_m: float = Field(
        DEFAULT_WHEELBASE_M, gt=0, description="Rear axle to front axle, metres."
    )
    rear_axle_offset_m: float = Field(
        0.0, description="Vehicle-frame origin ahead of the rear-axle midpoint, metres."
    )
    start: Literal["true_pose"] | tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="Pose at the first wheel sample: x (m), y (m), heading (degrees), or "
        "'true_pose' (the simulated vehicle's).",
    )
    start_sigma: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="1-sigma of the start pose: x (m), y (m), heading (deg)."
    )
    slip_sigma: float = Field(
        DEFAULT_SLIP_SIGMA, ge=0, description="Wheel scale error, 1-sigma (the wheel's)."
    )
    slip_walk_sigma_m: float = Field(
        DEFAULT_SLIP_WALK_SIGMA_M, ge=0, description="Random-walk slip per sqrt(m), metres."
    )
    steering_sigma_deg: float | None = Field(
        None, ge=0, description="Steering reading 1-sigma, deg (None: the one declared)."
    )
    max_speed_m_s: float = Field(
        10.0, gt=0, description="Counter changes faster than this are anomalies, m/s."
    )
    steering_interpolation: Literal["mean", "hold"] = Field(
        "mean",
        description="Steering angle of a step: the mean of the angles in effect at its two "
        "wheel samples, or the latest reading held (module doc).",
    )


class OdometrySensor(LogicalSensor):
    """Posts the dead-reckoned pose and its covariance on ``pose`` at every wheel sample."""

    kind = "odometry"
    Config = OdometryConfig
    consumes = (TOPIC_WHEEL, TOPIC_STEERING)
    posts = (TOPIC_POSE,)

    def __init__(self, config: OdometryConfig, context: SensorContext) -> None:
        super().__init__(config, context)
        sd = config.steering_sigma_deg
        self._var_d_fixed = None if sd is None else math.radians(sd) ** 2
        self._wheel_src = config.wheel_source
        self._steer_src = config.steering_source
        self._params = np.zeros(5)
        self._params[P_WHEELBASE] = config.wheelbase_m
        self._params[P_K_D] = config.slip_walk_sigma_m**2
        self._params[P_VAR_EPS] = config.slip_sigma**2
        self._params[P_OFFSET] = config.rear_axle_offset_m
        self._covs = np.empty((_COV_CHUNK, 3, 3))  # posted covariances are views of a chunk
        self._n_covs = 0
        self._s: np.ndarray | None = None
        self._delta = 0.0
        self._delta_prev = 0.0  # the steering in effect at the previous wheel sample
        self._mean = config.steering_interpolation == "mean"
        self._have_steering = False
        self._var_d = 0.0
        self._new_reading = False
        self._ref = 0
        self._last_ns = 0
        self._cpr = 0
        self._c = 0.0
        self._var_q = 0.0
        self._counts_per_ns = 0.0
        self._steps = self._poses = self._jumps = self._no_steering = self._ignored = 0

    @property
    def state(self) -> State | None:
        """A copy of the current state (None before the first wheel sample was used)."""
        return None if self._s is None else tuple(self._s.tolist())

    def consume(self, topic: str, obs: Observation) -> list[Posting]:
        if topic == TOPIC_WHEEL:
            return self._wheel(obs)  # type: ignore[arg-type]
        if topic == TOPIC_STEERING:
            self._steering(obs)  # type: ignore[arg-type]
        return []

    def _steering(self, obs: SteeringReading) -> None:
        if obs.source != self._steer_src:
            if self._steer_src is not None:
                self._ignored += 1
                return
            self._steer_src = obs.source
        self._delta = float(obs.angle_rad)
        self._have_steering = True
        fixed = self._var_d_fixed
        self._var_d = float(obs.angle_sigma_rad) ** 2 if fixed is None else fixed
        self._new_reading = True  # its error is independent of the pose's so far

    def _set_resolution(self, counts_per_rev: int) -> None:
        if counts_per_rev < 1:
            raise ValueError(f"{self.name}: counts_per_rev must be >= 1, got {counts_per_rev}")
        self._cpr = counts_per_rev
        self._c = metres_per_count(self.config.wheel_diameter_m, counts_per_rev)
        self._var_q = self._c * self._c / 12.0
        self._params[P_VAR_Q] = self._var_q
        self._counts_per_ns = self.config.max_speed_m_s * 1e-9 / self._c

    def _wheel(self, obs: EncoderCounts) -> list[Posting]:
        if obs.source != self._wheel_src:
            if self._wheel_src is not None:
                self._ignored += 1
                return []
            self._wheel_src = obs.source
        if obs.counts_per_rev != self._cpr:
            self._set_resolution(obs.counts_per_rev)
        stamp, count, s = obs.stamp_ns, obs.counter, self._s
        diff = 0
        if s is None:
            if not self._have_steering:
                self._no_steering += 1
                self.context.drops.add(self.name, "no_steering")
                return []
            s = self._s = np.array(self._start_state(stamp))
        else:
            diff = ((count - self._ref + _HALF) & _MASK) - _HALF
            limit = self._counts_per_ns * (stamp - self._last_ns) + 1.0
            if diff > limit or -diff > limit or diff == -_HALF:
                self._ref, self._last_ns = count, stamp  # resynchronise on the new value
                self._delta_prev = self._delta
                self._jumps += 1
                self.context.drops.add(self.name, "counter_jump")
                return []
        i = self._n_covs
        if i == _COV_CHUNK:
            self._covs, i = np.empty((_COV_CHUNK, 3, 3)), 0
        cov = self._covs[i]
        delta = self._delta
        if self._mean and diff:
            delta = 0.5 * (self._delta_prev + self._delta)
        x, y, th = _wheel_sample(
            s, self._params, cov, diff * self._c, delta, self._var_d, self._new_reading
        )
        self._delta_prev = self._delta
        if diff:
            self._new_reading = False
            self._steps += 1
        self._n_covs = i + 1
        self._ref, self._last_ns = count, stamp
        self._poses += 1
        return [(TOPIC_POSE, make_pose_observation(stamp, self.name, x, y, th, cov))]

    def _start_state(self, stamp_ns: int) -> State:
        cfg: OdometryConfig = self.config
        if cfg.start == "true_pose":
            origin = self.context.true_pose(stamp_ns)
        else:
            x, y, th = cfg.start  # type: ignore[misc]
            origin = Pose2D(x, y, math.radians(th))
        axle = origin.compose(Pose2D(-cfg.rear_axle_offset_m, 0.0, 0.0))
        sx, sy, sth = cfg.start_sigma
        return initial_state(axle, (sx, sy, math.radians(sth)))

    def counters(self) -> dict[str, int]:
        """``steps`` integrated, ``poses`` posted, ``counter_jumps`` (implausible counter
        changes, not integrated), ``no_steering`` (wheel samples before any steering
        reading), ``ignored`` (observations of other sources)."""
        return {
            "steps": self._steps,
            "poses": self._poses,
            "counter_jumps": self._jumps,
            "no_steering": self._no_steering,
            "ignored": self._ignored,
        }
