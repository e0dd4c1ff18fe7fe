"""``global_grid`` (fig. 3.8, 3.4.5): every sensor view updates one world-frame grid directly,
registered by the vehicle pose at the view's stamp."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from framework.beam_update import BeamBatch, apply_beams
from framework.blackboard import DropCounter
from framework.fusion.base import FusionConfig, FusionStep, FusionStrategy
from framework.geometry import Pose2D
from framework.grid import OccupancyGrid
from framework.observations import RangeObservation
from framework.sensor_models import BeamWindows, RangeSensorModel


class GlobalGridConfig(FusionConfig):
    kind: Literal["global_grid"] = Field(description="One shared global map (fig. 3.8).")


MAX_BEAM_OFFSET_M = 1e6
"""Farthest a beam's origin may lie from the vehicle's reference point, m (vehicle frame):
any farther is a sensor's bug, and near 1e308 its registration would overflow to inf."""


def register_view(obs: RangeObservation, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """Beam origins (m) and headings (rad) of a sensor view in the world frame. A beam
    :func:`usable_beams` drops may register to inf or NaN: quietly, as it is never used."""
    with np.errstate(over="ignore", invalid="ignore"):
        origins = pose.transform_points(obs.origins_m)
        angles = np.asarray(obs.angles_rad, dtype=np.float64) + pose.theta
    return origins, angles


def usable_beams(obs: RangeObservation, drops: DropCounter) -> tuple[np.ndarray, np.ndarray]:
    """``(valid, ranges_m)`` of a view: the beams to fuse, and the ranges as float64. Beams
    without a return, ranges that are NaN, infinite or negative, and beams whose angle is
    not finite or whose origin is not within ``MAX_BEAM_OFFSET_M`` of the vehicle (a
    sensor's bug must neither reach the grid nor stop the run) are left out and counted in
    ``drops`` (``no_return``, ``invalid_range``, ``invalid_geometry``, in that order of
    precedence)."""
    valid = np.asarray(obs.valid, dtype=bool)
    if not valid.all():
        drops.add(obs.source, "no_return", int((~valid).sum()))
    ranges = np.asarray(obs.ranges_m, dtype=np.float64)
    bad = valid & ~(np.isfinite(ranges) & (ranges >= 0.0))
    if bad.any():
        drops.add(obs.source, "invalid_range", int(bad.sum()))
        valid = valid & ~bad
    offsets = np.asarray(obs.origins_m, dtype=np.float64)
    placed = np.isfinite(np.asarray(obs.angles_rad, dtype=np.float64)) & (
        np.abs(offsets) <= MAX_BEAM_OFFSET_M  # False for NaN too
    ).all(axis=1)
    bad = valid & ~placed
    if bad.any():
        drops.add(obs.source, "invalid_geometry", int(bad.sum()))
        valid = valid & ~bad
    return valid, ranges


def view_windows(
    model: RangeSensorModel, ranges_m: np.ndarray, config: FusionConfig, source: str
) -> BeamWindows:
    """The windows fused for readings ``ranges_m`` (m) of sensor ``source``: the sensor
    model's whole windows, or with ``inverse_model: surface`` those cut at the surface; the
    readings beyond the sensor's ``occupied_max_range_m`` as free space only."""
    r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
    if config.inverse_model == "surface":
        win = model.surface_windows(r, config.surface_renormalisation)
    else:
        win = model.windows(r)
    limit = config.occupied_max_range_m.get(source)
    if limit is None:
        return win
    far = r > limit
    if not far.any():
        return win
    free = model.free_space_windows(r[far], config.free_p())
    starts, masses, n_bins = win.window_start_m.copy(), win.masses.copy(), win.n_bins.copy()
    starts[far], n_bins[far] = free.window_start_m, free.n_bins
    masses[far] = 0.0
    masses[far, 0] = free.masses[:, 0]
    return BeamWindows(starts, masses, n_bins, win.bin_width_m)


def update_with_view(
    grid: OccupancyGrid,
    model: RangeSensorModel,
    obs: RangeObservation,
    pose: Pose2D,
    config: FusionConfig,
    drops: DropCounter,
) -> FusionStep:
    """Fuse one sensor view into ``grid`` (the global map, or a local sensor map), registered
    at ``pose``; the beams :func:`usable_beams` leaves out are dropped and counted."""
    valid, ranges = usable_beams(obs, drops)
    origins, angles = register_view(obs, pose)
    if not valid.any():
        return FusionStep(0, 0, origins, angles, valid)
    win = view_windows(model, ranges[valid], config, obs.source)
    batch = BeamBatch(
        origins_m=origins[valid],
        angles_rad=angles[valid],
        window_start_m=win.window_start_m,
        masses=win.masses,
        n_bins=win.n_bins,
        bin_width_m=win.bin_width_m,
    )
    updates = apply_beams(
        grid,
        batch,
        rasterizer=config.rasterizer,
        rule=config.rule,
        free_probability=config.free_p(),
        threads=config.threads,
        merge=config.two_core_merge,
    )
    return FusionStep(int(valid.sum()), updates, origins, angles, valid)


class GlobalGridFusion(FusionStrategy):
    """The thesis's own strategy: the only map is the global one (3.3.3 c)."""

    kind = "global_grid"
    Config = GlobalGridConfig

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self._global = self.make_grid()

    def integrate(self, obs: RangeObservation, pose: Pose2D) -> FusionStep:
        model = self.models.get(obs.source)
        if model is None:
            self.drops.add(obs.source, "no_sensor_model", obs.n_beams)
            return FusionStep(0, 0)
        return update_with_view(self._global, model, obs, pose, self.config, self.drops)

    def maps(self) -> dict[str, OccupancyGrid]:
        return {"global": self._global}
