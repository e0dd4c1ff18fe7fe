"""The exploration's guard on the decided map (issue 9 item 3): what the IR reflex cannot see.

The eight IR sensors all look ahead (within 35 deg of the heading), so the reflex
(:mod:`plugins.vehicle.avoidance`) never sees what the front corners swing into in a tight
turn, nor anything behind. The exploring car knows more: its own decided global map. The
guard keeps the decided-occupied cells near the car (refreshed at every replan, carried into
the simulation's frame like the path) and answers, with the same swept-footprint test as
the reflex (:func:`~plugins.vehicle.avoidance.free_travel_m`, each cell taken as its centre
with the footprint grown by half a cell):

- forward: whether the car must stop now, at its speed, to stay ``margin_m`` short of a
  mapped obstacle along the current steering arc;
- backward: how far it may back up, straight or at a given steering angle, keeping
  ``margin_m`` behind and beside it, from the mapped obstacles and from the cells never
  observed (decided unknown): nothing looks back, so the car backs only into space its
  map has seen empty. Unknown cells under the car's own footprint at the replan (those it
  stands on, never in a beam) do not count.
"""

from __future__ import annotations

import math

import numpy as np

from framework.decisions import OCCUPIED, UNKNOWN
from framework.geometry import Pose2D
from framework.grid import GridGeometry
from plugins.vehicle.avoidance import free_travel_m

Rect = tuple[float, float, float, float]
NEAR_M = 4.0  # cells farther than this from the car at a replan are not kept
STEP_M = 0.05


def to_vehicle(pose: Pose2D, points: np.ndarray) -> np.ndarray:
    """World points ``(n, 2)`` into the frame of ``pose``."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    dx, dy = points[:, 0] - pose.x, points[:, 1] - pose.y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


class MapGuard:
    """Mapped obstacles near the car and the two swept tests (module doc)."""

    def __init__(self, rect: Rect, wheelbase_m: float, margin_m: float) -> None:
        self.rect, self.wheelbase_m, self.margin_m = rect, wheelbase_m, margin_m
        self.points = np.empty((0, 2))  # simulation frame
        self.unseen = np.empty((0, 2))  # unknown cells near the car, simulation frame
        self._grown = rect
        self._half_cell = 0.0

    def update(
        self, labels: np.ndarray, geometry: GridGeometry, map_pose: Pose2D, to_sim: Pose2D
    ) -> None:
        """Keep the decided-occupied cells within :data:`NEAR_M` of ``map_pose`` (map frame),
        and the unknown ones but those under the footprint there, moved into the simulation's
        frame by ``to_sim``."""
        h = self._half_cell = 0.5 * geometry.resolution_m
        x0, x1, y0, y1 = self.rect
        self._grown = (x0 - h, x1 + h, y0 - h, y1 + h)
        self.points = to_sim.transform_points(self._near(labels == OCCUPIED, geometry, map_pose))
        unseen = self._near(labels == UNKNOWN, geometry, map_pose)
        local = to_vehicle(map_pose, unseen)
        under = (
            (local[:, 0] >= x0 - h) & (local[:, 0] <= x1 + h)
            & (local[:, 1] >= y0 - h) & (local[:, 1] <= y1 + h)
        )  # fmt: skip
        self.unseen = to_sim.transform_points(unseen[~under])

    @staticmethod
    def _near(mask: np.ndarray, geometry: GridGeometry, map_pose: Pose2D) -> np.ndarray:
        """Centres (map frame) of the ``mask`` cells within :data:`NEAR_M` of the pose."""
        r = int(math.ceil(NEAR_M / geometry.resolution_m)) + 1
        ix0, iy0 = (int(v) for v in geometry.world_to_cell(np.array([[map_pose.x, map_pose.y]]))[0])
        y0, x0 = max(iy0 - r, 0), max(ix0 - r, 0)
        iy, ix = np.nonzero(mask[y0 : iy0 + r + 1, x0 : ix0 + r + 1])
        if len(ix) == 0:
            return np.empty((0, 2))
        pts = geometry.cell_to_world(np.column_stack([ix + x0, iy + y0]))
        near = np.hypot(pts[:, 0] - map_pose.x, pts[:, 1] - map_pose.y) < NEAR_M
        return pts[near]

    def _kappa(self, steering_rad: float) -> float:
        return math.tan(steering_rad) / self.wheelbase_m

    def forward_free_m(self, pose: Pose2D, steering_rad: float, max_m: float) -> float:
        """Free travel ahead (m, up to ``max_m``) along the steering arc."""
        local = to_vehicle(pose, self.points)
        return free_travel_m(local, self._grown, self._kappa(steering_rad), max_m, STEP_M)

    def must_stop(self, pose: Pose2D, steering_rad: float, stopping_m: float) -> float | None:
        """The free distance (m) if it is less than ``stopping_m + margin_m``, else None."""
        need = stopping_m + self.margin_m
        free = self.forward_free_m(pose, steering_rad, need + STEP_M)
        return free if free < need else None

    def backward_room_m(self, pose: Pose2D, steering_rad: float, max_m: float) -> float:
        """How far (m, up to ``max_m``) the car may back up, straight and at
        ``steering_rad`` (the lesser), keeping ``margin_m`` behind and beside it. A mapped
        obstacle already within the side margin at the start (the car nosed up beside a
        box) is tested against the footprint itself, as the reflex does: backing away from
        it is what the car needs."""
        h = self._half_cell
        x0, x1, y0, y1 = self.rect
        rect = (x0 - self.margin_m - h, x1 + h, y0 - h, y1 + h)  # each cell as its centre
        local = to_vehicle(pose, np.vstack([self.points, self.unseen]))
        return min(
            free_travel_m(
                local, rect, self._kappa(k), -max_m, STEP_M, lateral_margin_m=self.margin_m
            )
            for k in (0.0, steering_rad)
        )
