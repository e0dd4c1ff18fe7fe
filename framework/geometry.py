"""Planar rigid-body poses (SE(2)) used to register sensor views into the global map."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A pose in the plane: position in metres, heading ``theta`` in radians (CCW from +x)."""

    x: float
    y: float
    theta: float

    def compose(self, other: Pose2D) -> Pose2D:
        """``self * other``: ``other`` expressed in this pose's frame, in the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
        )

    def transform_points(self, xy: np.ndarray) -> np.ndarray:
        """Map points ``(n, 2)`` in metres from this pose's frame into the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.empty_like(pts)
        out[:, 0] = self.x + c * pts[:, 0] - s * pts[:, 1]
        out[:, 1] = self.y + s * pts[:, 0] + c * pts[:, 1]
        return out

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta], dtype=np.float64)


def wrap_angle(a: float) -> float:
    """Wrap an angle in radians to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def interpolate_pose(a: Pose2D, b: Pose2D, w: float) -> Pose2D:
    """Linear interpolation between two poses, heading on the shorter arc; ``w`` in [0, 1]."""
    dth = wrap_angle(b.theta - a.theta)
    return Pose2D(a.x + w * (b.x - a.x), a.y + w * (b.y - a.y), wrap_angle(a.theta + w * dth))
