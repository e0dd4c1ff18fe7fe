"""``opinion_pool`` (fig. 3.7, 3.3.3 a, c, d): local sensor maps, pooled into a robot view at
each sensing position, composed into the global map.

Flow. Every sensor view updates its sensor's *local sensor map* (same rule and rasterizer as
``global_grid``). The local maps live in the world frame, with the global map's geometry, and
start each sensing position at the prior, so they hold only the evidence of the views since
the last sensing position (views are registered one by one with the pose at their own stamp,
as in ``global_grid``). When a sensing position ends, the local maps are combined by the
opinion pool (:mod:`framework.fusion.pool`; per-sensor weights) into the *robot view*, which
is clamped like every grid and composed into the *global map* by adding its evidence,
``global += robot_view - L0``, after which the global map is clamped; the local maps are
reset. With the ``bayes`` rule, unit weights, no blur and clamps that never bind, the global
map is the one ``global_grid`` builds from the same views, to float32 rounding (binary Bayes
is additive in log-odds). ``global_grid`` clamps after every cell update and this strategy
after every sensing position (and in each local map), so with binding clamps they differ.
With the ``thesis`` rule (Appendix C writes cells over instead of adding) the local map's
last write, as a difference from the prior, is what gets composed.

Sensing positions (``sensing_position``): a sensing position is the run of views that starts
with a view and holds the next ones while they are within ``every_s`` of its first view's
stamp and ``every_m`` of its first view's position; with ``on_stop``, a change between moving
and resting (speed between consecutive views above or below :data:`STOP_SPEED_M_S` /
:data:`STOP_TURN_RATE_RAD_S`) also ends it, so the views taken during one stop make one robot
view. ``every_s: 0`` composes each view as soon as it is integrated. A view that falls outside
the current sensing position ends it before being integrated, so the views of the last,
unfinished sensing position reach the global map only on :meth:`close_sensing_position` (the
runner calls it at the end of a run).

Pose uncertainty (3.3.3 d, :mod:`framework.fusion.blur`), from the pose covariance given by
:meth:`set_pose_covariance` before each view (the last one given holds; none: no blur), its
standard deviations scaled by ``blur_sigma_scale``. ``registration: global``: the robot view
is blurred by the covariance of the sensing position's last view before composition (recent
views come out fuzzy, early ones sharp). ``robot_centric``: the global map is blurred by the
covariance of the motion since the previous sensing position (the difference of the two
covariances, negative parts dropped: a localisation fix does not sharpen the map) before the
new robot view is composed (the remote past goes fuzzy, the surroundings stay sharp). The
rotation centre is the robot's position at the sensing position's last view. The observed
mask is not blurred.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.fusion.base import FusionConfig, FusionStep, FusionStrategy
from framework.fusion.blur import blur_covariance_parts, blur_log_odds_near, warm_up_blur
from framework.fusion.global_grid import update_with_view
from framework.fusion.pool import independent_pool, linear_pool, log_odds_from_probabilities
from framework.geometry import Pose2D, wrap_angle
from framework.grid import OccupancyGrid, probability_from_log_odds
from framework.observations import NS_PER_S, RangeObservation
from framework.sensor_models import RangeSensorModel

STOP_SPEED_M_S = 0.005
"""Below this speed (and turn rate) between consecutive views the vehicle is at rest."""
STOP_TURN_RATE_RAD_S = math.radians(0.5)


class SensingPositionConfig(BaseModel):
    """When a sensing position ends (any trigger that is set)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    every_s: float | None = Field(
        1.0,
        ge=0,
        description="Seconds of sensor time a sensing position spans from its first view; "
        "0: every sensor view is its own sensing position.",
    )
    every_m: float | None = Field(
        None,
        gt=0,
        description="Metres the vehicle may move from the sensing position's first view.",
    )
    on_stop: bool = Field(
        False, description="End it when the vehicle comes to rest or starts moving again."
    )

    @model_validator(mode="after")
    def _some_trigger(self) -> SensingPositionConfig:
        if self.every_s is None and self.every_m is None and not self.on_stop:
            raise ValueError("sensing_position needs every_s, every_m or on_stop")
        return self


class OpinionPoolConfig(FusionConfig):
    kind: Literal["opinion_pool"] = Field(
        description="Local sensor maps pooled into robot views, composed into the global map "
        "(fig. 3.7)."
    )
    weights: dict[str, Annotated[float, Field(ge=0)]] = Field(
        default_factory=dict,
        description="Per-sensor weight in the pool, by sensor name (default 1).",
    )
    pool: Literal["independent", "linear"] = Field(
        "independent",
        description="Independent opinion pool (evidence summed in log-odds) or linear pool "
        "(weighted mean of probabilities).",
    )
    sensing_position: SensingPositionConfig = Field(
        default_factory=SensingPositionConfig,  # type: ignore[arg-type]
        description="When the local sensor maps are pooled and composed (default: every 1 s).",
    )
    registration: Literal["none", "global", "robot_centric"] = Field(
        "none",
        description="Pose uncertainty blur (3.3.3 d): none; blur the new robot view by the "
        "global pose covariance; or blur the global map by the recent motion's covariance.",
    )
    blur_sigma_scale: float = Field(
        1.0, ge=0, description="Multiplies the pose standard deviations before blurring."
    )


class OpinionPoolFusion(FusionStrategy):
    """Fig. 3.7: local sensor maps -> robot view -> global map (see the module doc)."""

    kind = "opinion_pool"
    Config = OpinionPoolConfig

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        cfg: OpinionPoolConfig = self.config
        unknown = sorted(set(cfg.weights) - set(self.models))
        if unknown:
            raise ValueError(
                f"opinion_pool weights name unknown sensors {unknown}; "
                f"valid choices: {sorted(self.models)}"
            )
        self._global = self.make_grid()
        self._robot_view = self.make_grid()
        self._local = {name: self.make_grid() for name in self.models}
        self._cov: np.ndarray | None = None
        self._pending = 0
        self._first: tuple[int, Pose2D] | None = None  # first view of this sensing position
        self._first_moving: bool | None = None  # its motion state (on_stop)
        self._end_pose: Pose2D | None = None  # pose of this position's last view
        self._last_cov: np.ndarray | None = None  # covariance of this position's last view
        self._last: tuple[int, Pose2D] | None = None  # last view integrated (any position)
        self._moving: bool | None = None
        self._prev_close_cov: np.ndarray | None = None
        self.sensing_positions = 0

    def warm_up(self) -> None:
        """The blur's kernels, when this run blurs (``registration`` not ``none``)."""
        if self.config.registration != "none":
            warm_up_blur()

    # -- inputs -----------------------------------------------------------------------------

    def set_pose_covariance(self, cov: np.ndarray | None) -> None:
        """The 3x3 (x, y, theta) pose covariance of the views that follow (None: unknown)."""
        if cov is None:
            self._cov = None
            return
        c = np.asarray(cov, dtype=np.float64)
        if c.shape != (3, 3) or not np.all(np.isfinite(c)):
            raise ValueError(f"pose covariance must be a finite 3x3 array, got shape {c.shape}")
        self._cov = 0.5 * (c + c.T)

    def integrate(self, obs: RangeObservation, pose: Pose2D) -> FusionStep:
        model = self.models.get(obs.source)
        if model is None:
            self.drops.add(obs.source, "no_sensor_model", obs.n_beams)
            return FusionStep(0, 0)
        moving = self._motion_state(obs.stamp_ns, pose)
        if self._pending and self._position_ends(obs.stamp_ns, pose, moving):
            self.close_sensing_position()
        step = self._update_local(self._local[obs.source], model, obs, pose)
        if self._pending == 0:
            self._first = (obs.stamp_ns, pose)
            self._first_moving = moving
        elif self._first_moving is None:
            self._first_moving = moving
        self._pending += 1
        self._end_pose = pose
        self._last_cov = self._cov
        if self.config.sensing_position.every_s == 0:
            self.close_sensing_position()
        return step

    def _update_local(
        self, grid: OccupancyGrid, model: RangeSensorModel, obs: RangeObservation, pose: Pose2D
    ) -> FusionStep:
        return update_with_view(grid, model, obs, pose, self.config, self.drops)

    # -- sensing positions --------------------------------------------------------------------

    def _motion_state(self, stamp_ns: int, pose: Pose2D) -> bool | None:
        last, self._last = self._last, (stamp_ns, pose)
        if last is None or stamp_ns <= last[0]:
            if last is not None and stamp_ns < last[0]:
                self._last = last
            return self._moving
        dt = (stamp_ns - last[0]) / NS_PER_S
        speed = math.hypot(pose.x - last[1].x, pose.y - last[1].y) / dt
        turn = abs(wrap_angle(pose.theta - last[1].theta)) / dt
        self._moving = speed > STOP_SPEED_M_S or turn > STOP_TURN_RATE_RAD_S
        return self._moving

    def _position_ends(self, stamp_ns: int, pose: Pose2D, moving: bool | None) -> bool:
        sp = self.config.sensing_position
        assert self._first is not None
        t0, p0 = self._first
        if sp.every_s is not None and stamp_ns - t0 >= sp.every_s * NS_PER_S:
            return True
        if sp.every_m is not None and math.hypot(pose.x - p0.x, pose.y - p0.y) >= sp.every_m:
            return True
        return bool(
            sp.on_stop
            and moving is not None
            and self._first_moving is not None
            and moving != self._first_moving
        )

    def finish(self) -> bool:
        """End of the run: the last sensing position's views are composed."""
        return self.close_sensing_position()

    def close_sensing_position(self) -> bool:
        """Pool the local sensor maps into the robot view and compose it into the global map;
        ``False`` (nothing done) when no view arrived since the last sensing position."""
        if self._pending == 0:
            return False
        cfg: OpinionPoolConfig = self.config
        g = self._global
        lo, hi = float(g.clamp_log_odds[0]), float(g.clamp_log_odds[1])
        l0 = float(g.prior_log_odds)
        robot = self._pool()
        observed = np.logical_or.reduce([m.observed for m in self._local.values()])
        end = self._end_pose
        center = None if end is None else (end.x, end.y)
        if cfg.registration == "global" and self._last_cov is not None:
            robot = self._blur(robot, robot != l0, self._last_cov, center)
        elif cfg.registration == "robot_centric" and self._last_cov is not None:
            motion = _motion_covariance(self._prev_close_cov, self._last_cov)
            blurred = self._blur(g.log_odds, g.log_odds != l0, motion, center)
            g.log_odds[...] = np.clip(blurred, lo, hi)
        robot = np.clip(robot, lo, hi)
        self._robot_view.log_odds[...] = robot
        self._robot_view.observed[...] = observed
        g.log_odds[...] = np.clip(g.log_odds.astype(np.float64) + (robot - l0), lo, hi)
        g.observed |= observed
        for m in self._local.values():
            m.reset()
        self._prev_close_cov = self._last_cov
        self._pending = 0
        self._first = None
        self.sensing_positions += 1
        return True

    def _pool(self) -> np.ndarray:
        cfg: OpinionPoolConfig = self.config
        names = list(self._local)
        w = [cfg.weights.get(n, 1.0) for n in names]
        maps = [self._local[n] for n in names]
        g = self._global
        if cfg.pool == "independent":
            return independent_pool(
                [m.log_odds for m in maps],
                w,
                float(g.prior_log_odds),
                clamp_log_odds=(float(g.clamp_log_odds[0]), float(g.clamp_log_odds[1])),
            )
        p = linear_pool(
            [probability_from_log_odds(m.log_odds) for m in maps],
            w,
            observed=[m.observed for m in maps],
            fill=g.prior,
        )
        return log_odds_from_probabilities(p, g.clamp_min, g.clamp_max)

    def _blur(
        self,
        log_odds: np.ndarray,
        evidence: np.ndarray,
        cov3: np.ndarray,
        center: tuple[float, float] | None,
    ) -> np.ndarray:
        """Blur around ``evidence`` (the cells that may differ from the prior)."""
        geo = self._global.geometry
        xy, hv = blur_covariance_parts(cov3, self.config.blur_sigma_scale)
        return blur_log_odds_near(
            log_odds,
            evidence,
            float(self._global.prior_log_odds),
            xy,
            hv,
            geo.resolution_m,
            center,
            origin_m=(geo.origin_x_m, geo.origin_y_m),
        )

    # -- outputs ----------------------------------------------------------------------------

    def maps(self) -> dict[str, OccupancyGrid]:
        """``global``, ``robot_view`` (the last one composed), then each local sensor map
        under :func:`local_map_name` (views since the last sensing position)."""
        out = {"global": self._global, "robot_view": self._robot_view}
        out.update({local_map_name(name): grid for name, grid in self._local.items()})
        return out


def local_map_name(sensor: str) -> str:
    """``sensor.<name>``: the recorder takes one entity path part per map name
    (``world/maps/sensor.<name>``), and ``/`` there would collide with a map's leaves."""
    return f"sensor.{sensor}"


def _motion_covariance(before: np.ndarray | None, after: np.ndarray) -> np.ndarray:
    """Covariance of the motion between two poses of one track: ``after - before`` projected
    onto the positive semi-definite cone (dead reckoning adds independent increments)."""
    if before is None:
        return np.zeros((3, 3))
    d = after - before
    evals, evecs = np.linalg.eigh(0.5 * (d + d.T))
    return (evecs * np.maximum(evals, 0.0)) @ evecs.T
