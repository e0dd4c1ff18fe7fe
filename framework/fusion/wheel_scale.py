"""Online calibration of the odometry's wheel scale by the maps' self-consistency.

Dead reckoning (3.4.1) integrates the wheel encoder's travel; a wheel whose effective
radius is off by a fraction ``e`` (tyre, load, calibration) scales every distance *and*,
on a car-like vehicle whose heading rate is ``v tan(delta) / L``, every heading change by
``1 + e``. After a loop of the room (about 440 degrees of turn) a 1 % error is 4 degrees
of heading, and the global map smears: the same wall seen from two places lands in two
places. The views are then *inconsistent*: cells that one view passes through as free
another view reports as hit.

``fusion.wheel_scale`` (with ``kind: global_grid``) fuses every view under ``K``
candidate scale errors ``e_k`` (spread over ``[-span, +span]`` at ``step``) at once, each
into its own global map, registered on the odometry's increments divided by ``1 + e_k``
(:class:`ScaledDeadReckoning`). Each candidate also keeps the evidence its views put in
every cell, the positive and the negative log-odds increments apart (its ledgers, filled
by :func:`framework.kernels._evidence.flush_evidence`; each update's evidence clipped as
the maps' updates are, at the grid's clamp probabilities, so a reading the model is
certain of weighs what it can do to a map); its **conflict** is
``sum over cells of min(positive, negative)``: evidence the candidate's
own views contradict. The published maps are those of the candidate of least conflict
(:func:`least_conflict`, smoothed by a parabola through its neighbours), re-chosen at
every view, so the global map, the recording and the decision follow the best
registration found so far. No ground truth is used: only the views and the odometry.

The views are still registered by dead reckoning; what is estimated is one constant of
the odometry, the wheel's scale. The ``K`` maps are bands of one stacked array, so a view
whose windows stay clear of the map's top and bottom rows for every candidate (the usual
case: a sensor inside the map, looking at what is in it) is one kernel call for all the
maps and one for all the evidence, whatever ``K``; a view near those edges, or from outside
the map, is fused candidate by candidate, each band as a grid of its own. Either way every
candidate's map is a ``global_grid``'s at its poses, clipped at the same edges: exactly
(candidate by candidate, always), but where the stacked bands' shifted coordinates round
the other way, for a reading that ends
within about 1e-15 m of a cell boundary or a beam that runs exactly along a grid line (a
beam origin on a row boundary at heading 0 can land in the neighbouring row). It costs
about ``2 K`` times the cell updates of one map and :data:`BYTES_PER_CELL` bytes per cell
and candidate.

Validated with the ``center_point`` rasterizer and the surface windows (README, "The room
experiment"; ``scripts/room_seeds.py`` prints each seed's estimate beside the drawn
error). With two cores the maps are merged ``composed`` whatever ``two_core_merge`` says:
summed increments would treat the candidates either side of the split differently.
Navigation reads the published map, so its frame moves (by centimetres) when the
published candidate changes.

The candidates' tracks are built from the increments between views, whose heading change
is wrapped to [-pi, pi): a vehicle turning half a turn or more between two views (not
the case at any rate used here) would have that turn scaled with the wrong sign.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from framework.beam_update import BeamBatch, apply_beams
from framework.fusion.base import FusionConfig, FusionStep, FusionStrategy
from framework.fusion.global_grid import register_view, usable_beams, view_windows
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels._evidence import candidate_beams, flush_evidence
from framework.observations import RangeObservation
from framework.sensor_models import RangeSensorModel

BYTES_PER_CELL = 26
"""Bytes per cell and candidate: the map (float32 log-odds and a bool mask), the evidence
scratch (the same) and the two float64 ledgers."""
TWO_CORE_BYTES_PER_CELL = 13
"""More with ``threads`` 2 or auto: the second core's private arrays (composed maps, float32
and a bool mask, per stacked cell)."""
MAX_BYTES = 1 << 31
"""Bound of the calibration's arrays: 2 GiB; a configuration needing more is refused at
assembly."""


class ScaledDeadReckoning:
    """The candidates' trajectories: each odometry increment between two views (forward,
    lateral in the earlier pose's frame, heading change) divided by ``1 + e_k`` and
    composed onto the candidate's previous pose, from the first view's pose on.

    Exact for the heading (a scale error multiplies every heading change); for the position
    the increment is the chord between two views, whose direction carries a second-order
    error (``e`` times half the heading change between views, a few 1e-5 rad here)."""

    def __init__(self, errors: np.ndarray) -> None:
        self.factors = 1.0 / (1.0 + np.asarray(errors, dtype=np.float64))
        self._last: Pose2D | None = None
        self.poses = np.zeros((len(self.factors), 3))

    def at(self, k: int, pose: Pose2D) -> Pose2D:
        """Candidate ``k``'s pose at the odometry pose ``pose`` (any stamp at or after the
        last view's): its pose at the last view plus the scaled increment since, without
        advancing the track; ``pose`` itself before the first view."""
        last = self._last
        if last is None:
            return pose
        dx, dy = pose.x - last.x, pose.y - last.y
        c, s = math.cos(last.theta), math.sin(last.theta)
        fwd, lat = c * dx + s * dy, -s * dx + c * dy
        dth = (pose.theta - last.theta + math.pi) % (2.0 * math.pi) - math.pi
        f = float(self.factors[k])
        x, y, th = (float(v) for v in self.poses[k])
        ck, sk = math.cos(th), math.sin(th)
        heading = (th + f * dth + math.pi) % (2.0 * math.pi) - math.pi
        return Pose2D(x + f * (ck * fwd - sk * lat), y + f * (sk * fwd + ck * lat), heading)

    def advance(self, pose: Pose2D) -> np.ndarray:
        """Candidate poses ``(K, 3)`` (x m, y m, heading rad) at the odometry pose ``pose``,
        the views' poses given in stamp order."""
        last = self._last
        if last is None:
            self.poses[:] = (pose.x, pose.y, pose.theta)
        else:
            dx, dy = pose.x - last.x, pose.y - last.y
            c, s = np.cos(last.theta), np.sin(last.theta)
            fwd, lat = c * dx + s * dy, -s * dx + c * dy
            dth = (pose.theta - last.theta + np.pi) % (2.0 * np.pi) - np.pi
            k = self.factors
            th = self.poses[:, 2]
            ck, sk = np.cos(th), np.sin(th)
            self.poses[:, 0] += k * (ck * fwd - sk * lat)
            self.poses[:, 1] += k * (sk * fwd + ck * lat)
            self.poses[:, 2] = th + k * dth
        self._last = pose
        return self.poses


def least_conflict(errors: np.ndarray, conflict: np.ndarray) -> tuple[int, float]:
    """The candidate to publish and the estimated scale error.

    The raw minimum (ties go to the smallest ``|e|``, so with no evidence yet it is 0) is
    refined by the least-squares parabola through it and its two neighbours on each side
    (``errors`` evenly spaced); the candidate nearest the parabola's vertex is chosen when
    the vertex lies within those five (the conflict is a noisy sum, and its trend is what
    tells the scale). Returns ``(index, estimate)``, the estimate being the vertex or, at
    the ends of the span or with no upward curvature, the raw minimum's ``e``."""
    order = np.argsort(np.abs(errors), kind="stable")
    best = int(order[int(np.argmin(conflict[order]))])
    if 2 <= best <= len(errors) - 3:
        y = [float(v) for v in conflict[best - 2 : best + 3]]
        # the parabola a t^2 + b t + c through t = -2..2: sum t^2 = 10, sum t^4 = 34
        b = (-2.0 * y[0] - y[1] + y[3] + 2.0 * y[4]) / 10.0
        a = (4.0 * y[0] + y[1] + y[3] + 4.0 * y[4] - 2.0 * sum(y)) / 14.0
        if a > 0.0 and abs(b / (2.0 * a)) <= 2.0:
            step = float(errors[best + 1] - errors[best])
            vertex = float(errors[best]) - step * b / (2.0 * a)
            return int(np.argmin(np.abs(errors - vertex))), vertex
    return best, float(errors[best])


class WheelScaleFusion(FusionStrategy):
    """``global_grid`` under ``K`` candidate wheel scale errors; publishes the global map
    of the least-conflict candidate (see the module docstring). ``estimate``: the current
    estimate of the scale error (fraction); ``chosen``: the published candidate's index in
    ``errors``; ``grids``: every candidate's global map; ``conflict``: theirs so far."""

    kind = "wheel_scale"
    Config = FusionConfig

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """As every strategy's: ``(config, make_grid, models, drops)``."""
        super().__init__(*args, **kwargs)
        config, make_grid = self.config, self.make_grid
        if config.kind != "global_grid":
            raise ValueError(
                f"fusion.wheel_scale needs kind: global_grid (got {config.kind!r}): the "
                "candidates' maps are bands of one stacked global map"
            )
        self.errors = config.wheel_scale.errors()
        first = make_grid()
        geo = first.geometry
        k, h = len(self.errors), geo.height
        per_cell = BYTES_PER_CELL + (TWO_CORE_BYTES_PER_CELL if config.threads != 1 else 0)
        need = per_cell * k * geo.width * h
        if need > MAX_BYTES:
            raise ValueError(
                f"fusion.wheel_scale: {k} candidates on a {geo.width} x {h} grid need about "
                f"{need / 2**20:.0f} MiB (at most {MAX_BYTES / 2**20:.0f}); widen the step or "
                "narrow the span"
            )
        self.geometry = geo
        stacked = GridGeometry(geo.resolution_m, geo.width, k * h, geo.origin_x_m, geo.origin_y_m)
        self._maps = OccupancyGrid(stacked, first.prior, first.clamp_min, first.clamp_max)
        # the evidence clipped as the maps' updates are (the grid's clamp probabilities): a
        # reading the model is certain of weighs what it can do to a map, no more
        self._scratch = OccupancyGrid(stacked, 0.5, first.clamp_min, first.clamp_max)
        self._scratch.log_odds[...] = 0.0
        self._positive = np.zeros(stacked.shape)
        self._negative = np.zeros(stacked.shape)
        self.grids = [self._band(self._maps, i, first) for i in range(k)]
        self._scratch_bands = [self._band(self._scratch, i) for i in range(k)]
        free = config.free_probability
        self._evidence_free = free if free is not None and 0.0 < free < 1.0 else 0.3
        self.trajectories = ScaledDeadReckoning(self.errors)
        self.conflict = np.zeros(k)
        self.chosen = int(np.argmin(np.abs(self.errors)))
        self.estimate = 0.0
        self.stacked_views = 0
        self.views_one_by_one = 0

    def _band(
        self, stack: OccupancyGrid, i: int, like: OccupancyGrid | None = None
    ) -> OccupancyGrid:
        """Candidate ``i``'s rows of ``stack`` as a grid of its own: the map's geometry,
        ``like``'s prior and clamps (default: the stack's), arrays that are views."""
        geo = self.geometry
        ref = stack if like is None else like
        grid = OccupancyGrid(geo, ref.prior, ref.clamp_min, ref.clamp_max)
        rows = slice(i * geo.height, (i + 1) * geo.height)
        grid.log_odds = stack.log_odds[rows]
        grid.observed = stack.observed[rows]
        return grid

    # -- FusionStrategy -----------------------------------------------------------------------

    def integrate(self, obs: RangeObservation, pose: Pose2D) -> FusionStep:
        poses = self.trajectories.advance(pose)
        model = self.models.get(obs.source)
        if model is None:
            self.drops.add(obs.source, "no_sensor_model", obs.n_beams)
            return FusionStep(0, 0)
        valid, ranges = usable_beams(obs, self.drops)
        if valid.any():
            updates = self._fuse(model, obs, valid, ranges, poses)
            self.chosen, self.estimate = least_conflict(self.errors, self.conflict)
        else:
            updates = 0
        p = poses[self.chosen]
        origins, angles = register_view(obs, Pose2D(float(p[0]), float(p[1]), float(p[2])))
        return FusionStep(int(valid.sum()), updates, origins, angles, valid)

    def maps(self) -> dict[str, OccupancyGrid]:
        return {"global": self.grids[self.chosen]}

    def calibration_report(self) -> dict[str, Any]:
        """For the run summary: the estimate and the published candidate's scale error
        (fractions), the number of candidates and every candidate's conflict."""
        return {
            "estimate": self.estimate,
            "published": float(self.errors[self.chosen]),
            "candidates": len(self.errors),
            "errors": [float(e) for e in self.errors],
            "conflict": [float(c) for c in self.conflict],
        }

    def map_pose(self, pose: Pose2D) -> Pose2D:
        """The odometry pose ``pose`` in the published map's frame: the published
        candidate's track carried on from its last view by the scaled increment."""
        return self.trajectories.at(self.chosen, pose)

    def warm_up(self) -> None:
        z = np.zeros((2, 2), np.float32)
        flush_evidence(z, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(1), 2, 1, 0, 2, 0, 2)
        candidate_beams(
            np.zeros((1, 3)), np.zeros((1, 2)), np.zeros(1), np.ones(1), 0.0, 0.0, 0.1,
            np.empty((1, 2)), np.empty(1), np.empty(4, np.int64),
        )  # fmt: skip

    # -- the candidates -----------------------------------------------------------------------

    def _fuse(
        self,
        model: RangeSensorModel,
        obs: RangeObservation,
        valid: np.ndarray,
        ranges: np.ndarray,
        poses: np.ndarray,
    ) -> int:
        """Fuse one view into every candidate's map and its evidence into the ledgers;
        returns the cell updates of one candidate (the mean over them)."""
        cfg = self.config
        win = view_windows(model, ranges[valid], cfg, obs.source)
        view = BeamBatch(
            obs.origins_m[valid],
            obs.angles_rad[valid],
            win.window_start_m,
            win.masses,
            win.n_bins,
            win.bin_width_m,
        )  # fmt: skip: the view's own beams (vehicle frame), its windows checked once
        geo = self.grids[0].geometry
        res, h = geo.resolution_m, geo.height
        reach = view.window_start_m + view.n_bins * view.bin_width_m
        k, n = len(self.errors), len(view)
        origins, angles, box = np.empty((k * n, 2)), np.empty(k * n), np.empty(4, np.int64)
        candidate_beams(
            poses, view.origins_m, view.angles_rad, reach, geo.origin_x_m, geo.origin_y_m,
            res, origins, angles, box,
        )  # fmt: skip
        x0, x1, y0, y1 = (int(v) for v in box)
        x0, x1 = max(x0, 0), min(x1, geo.width)
        rule, free = cfg.rule, cfg.free_p()
        if y0 >= 0 and y1 <= h:  # every window inside its band: one call for all
            self.stacked_views += 1
            stacked = origins.copy()
            stacked[:, 1] += np.repeat(np.arange(k) * (h * res), n)  # into each band
            batch = view.repeated(k, stacked, angles)
            updates = apply_beams(
                self._maps, batch, rasterizer=cfg.rasterizer, rule=rule,
                free_probability=free, threads=cfg.threads, merge="composed",
            )  # fmt: skip
            apply_beams(
                self._scratch, batch, rasterizer=cfg.rasterizer, rule="bayes",
                free_probability=self._evidence_free,
            )  # fmt: skip
            if x0 < x1:
                flush_evidence(
                    self._scratch.log_odds, self._positive, self._negative, self.conflict,
                    h, h, y0, y1, x0, x1,
                )  # fmt: skip
            return updates // k
        self.views_one_by_one += 1
        updates = 0
        y0, y1 = max(y0, 0), min(y1, h)
        for i in range(k):
            rows = slice(i * n, (i + 1) * n)
            batch = view.repeated(1, origins[rows], angles[rows])
            updates += apply_beams(
                self.grids[i], batch, rasterizer=cfg.rasterizer, rule=rule,
                free_probability=free, threads=cfg.threads, merge="composed",
            )  # fmt: skip
            scratch = self._scratch_bands[i]
            apply_beams(
                scratch, batch, rasterizer=cfg.rasterizer, rule="bayes",
                free_probability=self._evidence_free,
            )  # fmt: skip
            if x0 < x1 and y0 < y1:
                band = slice(i * h, (i + 1) * h)
                flush_evidence(
                    scratch.log_odds, self._positive[band], self._negative[band],
                    self.conflict[i : i + 1], h, h, y0, y1, x0, x1,
                )  # fmt: skip
        return updates // k
