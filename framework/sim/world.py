"""Simulated worlds (DESIGN "Simulation"): obstacles read from YAML, as exact geometry.

A world is a set of solid obstacles in the plane, in world metres: circles (solid discs, or
annuli for hollow cylinders such as the thesis fig. 3.34 world) and polygons (boxes, simple
polygons, and walls, each wall segment a rectangle). Simulated sensors cast rays into it
(:meth:`World.raycast`) and the ground-truth raster samples it (:meth:`World.contains`).
``bounds_m`` is the extent of the simulated world; it is not an obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from framework.sim.raycast import (
    RayScene,
    cast_rays,
    cast_rays_in_scene,
    points_inside,
    prepare_scene,
)

_MODEL_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)

Point2 = tuple[float, float]


class CircleObstacle(BaseModel):
    """A solid disc, or an annulus (hollow cylinder) when ``thickness_m`` is given."""

    model_config = _MODEL_CONFIG
    kind: Literal["circle"] = Field(description="Obstacle type key.")
    center_m: Point2 = Field(description="Centre (x, y) in world metres.")
    radius_m: float = Field(
        gt=0, description="Radius of the disc; of an annulus, the inner radius, metres."
    )
    thickness_m: float | None = Field(
        default=None,
        gt=0,
        description="Wall thickness of a hollow cylinder, metres: the wall lies between "
        "radius_m and radius_m + thickness_m. Omit for a solid disc.",
    )


class BoxObstacle(BaseModel):
    """A solid rectangle, rotated about its centre."""

    model_config = _MODEL_CONFIG
    kind: Literal["box"] = Field(description="Obstacle type key.")
    center_m: Point2 = Field(description="Centre (x, y) in world metres.")
    size_m: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] = Field(
        description="Side lengths (along its own x, along its own y) in metres, both > 0."
    )
    angle_deg: float = Field(
        default=0.0, description="Rotation of the box about its centre, degrees CCW from +x."
    )


class PolygonObstacle(BaseModel):
    """A solid simple polygon; vertices in either winding order, not repeated at the end."""

    model_config = _MODEL_CONFIG
    kind: Literal["polygon"] = Field(description="Obstacle type key.")
    vertices_m: list[Point2] = Field(
        min_length=3, description="Vertices (x, y) in world metres, at least 3, not self-crossing."
    )

    @field_validator("vertices_m")
    @classmethod
    def _simple_and_non_degenerate(cls, v: list[Point2]) -> list[Point2]:
        pts = np.asarray(v, dtype=np.float64)
        if len(pts) > 3 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]  # tolerate an explicitly closed ring
        nxt = np.roll(pts, -1, axis=0)
        if np.any(np.all(pts == nxt, axis=1)):
            raise ValueError("polygon has repeated consecutive vertices")
        if _has_self_intersection(pts):
            raise ValueError("polygon is not simple (edges cross)")
        area = 0.5 * abs(float(np.sum(pts[:, 0] * nxt[:, 1] - nxt[:, 0] * pts[:, 1])))
        scale = float(np.ptp(pts, axis=0).max())
        if area <= 1e-12 * max(scale * scale, 1e-300):
            raise ValueError("polygon is degenerate (zero area)")
        return [tuple(p) for p in pts.tolist()]


class WallObstacle(BaseModel):
    """A polyline of walls of a given thickness (a room's walls; leave gaps for doors)."""

    model_config = _MODEL_CONFIG
    kind: Literal["wall"] = Field(description="Obstacle type key.")
    points_m: list[Point2] = Field(
        min_length=2, description="Polyline vertices (x, y) in world metres, at least 2."
    )
    thickness_m: float = Field(gt=0, description="Wall thickness in metres, centred on the line.")

    @field_validator("points_m")
    @classmethod
    def _distinct_consecutive(cls, v: list[Point2]) -> list[Point2]:
        if any(a == b for a, b in zip(v, v[1:], strict=False)):
            raise ValueError("wall has repeated consecutive points (zero-length segment)")
        return v


Obstacle = Annotated[
    CircleObstacle | BoxObstacle | PolygonObstacle | WallObstacle, Field(discriminator="kind")
]


class WorldConfig(BaseModel):
    """A simulated world file (``pipelines/worlds/*.yaml``)."""

    model_config = _MODEL_CONFIG
    name: str = Field(min_length=1, description="Short name of the world.")
    description: str = Field(default="", description="What the world is, e.g. the thesis figure.")
    bounds_m: tuple[float, float, float, float] = Field(
        description="xmin, ymin, xmax, ymax of the simulated world in metres; not an obstacle."
    )
    obstacles: list[Obstacle] = Field(
        default_factory=list, description="Solid obstacles, each keyed by `kind`."
    )

    @model_validator(mode="after")
    def _bounds_ordered(self) -> WorldConfig:
        xmin, ymin, xmax, ymax = self.bounds_m
        if not (xmin < xmax and ymin < ymax):
            raise ValueError(
                f"bounds_m must satisfy xmin < xmax and ymin < ymax, got {self.bounds_m}"
            )
        return self


@dataclass(frozen=True, slots=True, eq=False)
class Annulus:
    """Points at distance ``r_in <= d <= r_out`` from ``center``; ``r_in == 0`` is a solid disc."""

    center: tuple[float, float]
    r_in: float
    r_out: float

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        cx, cy = self.center
        return (cx - self.r_out, cy - self.r_out, cx + self.r_out, cy + self.r_out)


@dataclass(frozen=True, slots=True, eq=False)
class Polygon:
    """A solid simple polygon, ``vertices`` ``(m, 2)`` metres, implicitly closed."""

    vertices: np.ndarray

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    @property
    def edges(self) -> np.ndarray:
        """Edges ``(m, 4)`` as ``x0, y0, x1, y1``, edge ``i`` from vertex ``i`` to ``i + 1``."""
        return np.hstack([self.vertices, np.roll(self.vertices, -1, axis=0)])


class World:
    """A simulated world: bounds and obstacles as :class:`Annulus` and :class:`Polygon`."""

    def __init__(
        self,
        name: str,
        bounds_m: tuple[float, float, float, float],
        circles: list[Annulus],
        polygons: list[Polygon],
        description: str = "",
    ) -> None:
        self.name = name
        self.description = description
        self.bounds_m = bounds_m
        self.circles = tuple(circles)
        self.polygons = tuple(polygons)
        self._circle_array = np.array(
            [(c.center[0], c.center[1], c.r_in, c.r_out) for c in self.circles], dtype=np.float64
        ).reshape(-1, 4)
        self._segments = (
            np.vstack([p.edges for p in self.polygons]) if self.polygons else np.empty((0, 4))
        )
        self._polygon_starts = np.concatenate(
            [[0], np.cumsum([len(p.vertices) for p in self.polygons], dtype=np.int64)]
        ).astype(np.int64)
        # the ray caster's layout of the obstacles, built once (None: not finite, so every
        # raycast goes through cast_rays and raises there)
        self._scene: RayScene | None
        try:
            self._scene = prepare_scene(self._circle_array, self._segments)
        except ValueError:
            self._scene = None

    @classmethod
    def from_config(cls, cfg: WorldConfig) -> World:
        circles: list[Annulus] = []
        polygons: list[Polygon] = []
        for ob in cfg.obstacles:
            if isinstance(ob, CircleObstacle):
                if ob.thickness_m is None:
                    circles.append(Annulus(ob.center_m, 0.0, ob.radius_m))
                else:
                    circles.append(Annulus(ob.center_m, ob.radius_m, ob.radius_m + ob.thickness_m))
            elif isinstance(ob, BoxObstacle):
                polygons.append(Polygon(_box_vertices(ob.center_m, ob.size_m, ob.angle_deg)))
            elif isinstance(ob, PolygonObstacle):
                polygons.append(Polygon(np.asarray(ob.vertices_m, dtype=np.float64)))
            else:
                polygons.extend(Polygon(v) for v in _wall_rectangles(ob.points_m, ob.thickness_m))
        return cls(cfg.name, cfg.bounds_m, circles, polygons, cfg.description)

    @property
    def segments(self) -> np.ndarray:
        """All polygon edges ``(E, 4)`` as ``x0, y0, x1, y1`` metres (read-only view)."""
        v = self._segments.view()
        v.flags.writeable = False
        return v

    def primitives(self) -> tuple[Annulus | Polygon, ...]:
        """Every obstacle primitive: annuli first, then polygons."""
        return self.circles + self.polygons

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point ``(n, 2)`` (metres) lies inside any obstacle, bool ``(n,)``.

        Circle rims count as inside; a point exactly on a polygon edge may go either way.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return points_inside(pts, self._circle_array, self._segments, self._polygon_starts)

    def raycast(
        self,
        origins: np.ndarray,
        angles_rad: np.ndarray,
        max_range_m: float | np.ndarray,
    ) -> np.ndarray:
        """Distance (metres) along each ray to the first obstacle surface, float64 ``(n,)``.

        ``origins`` ``(n, 2)`` (or one ``(2,)`` origin for all rays) in world metres,
        ``angles_rad`` ``(n,)`` CCW from world +x. ``np.inf`` where nothing is hit within
        ``max_range_m`` (a scalar or ``(n,)``); the world bounds stop nothing. A ray that
        starts inside an obstacle returns ``0.0``.
        """
        angles = np.asarray(angles_rad, dtype=np.float64).reshape(-1)
        org = np.asarray(origins, dtype=np.float64)
        if org.shape != (len(angles), 2):
            org = np.broadcast_to(org, (len(angles), 2))
        if self._scene is None:
            dist = cast_rays(org, angles, self._circle_array, self._segments, max_range_m)
        else:
            dist = cast_rays_in_scene(org, angles, self._scene, max_range_m)
        dist[self.contains(org)] = 0.0
        return dist

    def outlines(self) -> list[np.ndarray]:
        """Closed polylines ``(m, 2)`` for drawing (last point repeats the first): circles as
        72-gons, both rims of an annulus, every polygon (each wall segment separately)."""
        theta = np.linspace(0.0, 2.0 * math.pi, 73)
        ring = np.column_stack([np.cos(theta), np.sin(theta)])
        ring[-1] = ring[0]
        out: list[np.ndarray] = []
        for c in self.circles:
            for r in (c.r_out, c.r_in) if c.r_in > 0 else (c.r_out,):
                out.append(np.asarray(c.center) + r * ring)
        out.extend(np.vstack([p.vertices, p.vertices[:1]]) for p in self.polygons)
        return out

    def __repr__(self) -> str:
        return (
            f"World({self.name!r}, bounds_m={self.bounds_m}, "
            f"{len(self.circles)} circles, {len(self.polygons)} polygons)"
        )


def load_world(path: str | Path) -> World:
    """Read and validate a world YAML file (errors name FILE:LINE:COL) and build the World."""
    from framework.config.loader import load  # lazy: keeps the geometry importable on its own

    return World.from_config(load(WorldConfig, path))


def _box_vertices(center: Point2, size: tuple[float, float], angle_deg: float) -> np.ndarray:
    hx, hy = 0.5 * size[0], 0.5 * size[1]
    local = np.array([(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)], dtype=np.float64)
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return local @ rot.T + np.asarray(center, dtype=np.float64)


def _wall_rectangles(points: list[Point2], thickness: float) -> list[np.ndarray]:
    """One rectangle per segment, ``thickness`` wide; at interior joints each segment is
    extended by half the thickness so corners close (free ends are not extended, so door
    gaps keep their width)."""
    pts = np.asarray(points, dtype=np.float64)
    half = 0.5 * thickness
    rects = []
    for i in range(len(pts) - 1):
        p0, p1 = pts[i].copy(), pts[i + 1].copy()
        u = (p1 - p0) / np.linalg.norm(p1 - p0)
        if i > 0:
            p0 -= half * u
        if i < len(pts) - 2:
            p1 += half * u
        n = half * np.array([-u[1], u[0]])
        rects.append(np.array([p0 - n, p1 - n, p1 + n, p0 + n]))
    return rects


def _has_self_intersection(pts: np.ndarray) -> bool:
    """Whether any two non-adjacent edges of the closed ring ``pts`` touch or cross."""
    m = len(pts)
    a, b = pts, np.roll(pts, -1, axis=0)
    i, j = np.triu_indices(m, k=2)
    keep = ~((i == 0) & (j == m - 1))  # first and last edges share a vertex
    i, j = i[keep], j[keep]
    p, r = a[i], b[i] - a[i]
    q, s = a[j], b[j] - a[j]

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    # orientation tests: segments cross when each straddles the other's line
    d1, d2 = cross(r, q - p), cross(r, q + s - p)
    d3, d4 = cross(s, p - q), cross(s, p + r - q)
    collinear = (d1 == 0) & (d2 == 0)
    crossing = (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~collinear
    # collinear edges overlap when their projections on r overlap
    rr = np.einsum("ij,ij->i", r, r)
    t0 = np.einsum("ij,ij->i", q - p, r) / rr
    t1 = np.einsum("ij,ij->i", q + s - p, r) / rr
    overlap = collinear & (np.maximum(t0, t1) >= 0) & (np.minimum(t0, t1) <= 1)
    return bool(np.any(crossing | overlap))
