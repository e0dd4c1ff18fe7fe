"""The gridfuse viewer layout (rerun blueprint): the operator's views of the thesis.

Left, the global map: a 2D world view (+y up, rooted at ``/`` so the y flip on ``world``
applies) and a 3D tab (GridMaps, the objects as wire frames: the pseudo-3-D display of fig.
3.43), plus one 2D tab per further map (robot view, local sensor maps). Middle, the
operator's local map in the vehicle frame, forward up (fig. 3.27), above the vehicle's speed
(m/s) and steering angle (degrees). Right, metrics, raw readings and the event log.

Entity filters only take a trailing ``/**`` wildcard, so per-map exclusions name the maps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import rerun.blueprint as rrb

GROUND_TRUTH = "world/ground_truth"
LOCAL_MAP = "world/vehicle/local_map"
OPERATOR = "world/vehicle/operator"
SPEED = "vehicle/speed_m_s"
STEERING = "vehicle/steering_deg"
RASTER_LEAVES = ("probability", "decision", "objects")


def blueprint(map_names: Sequence[str], map_path: Callable[..., str]) -> rrb.Blueprint:
    """The layout for the maps ``map_names`` (fusion names; ``map_path(name, leaf=None)``
    gives their entity paths). The world 2D view shows the global map's rasters and hides
    every GridMap (3D-only) and the other maps' rasters, which get a tab each."""
    names = list(dict.fromkeys(map_names))
    others = [n for n in names if n != "global"]
    hide_gridmaps = [f"- /{map_path(n)}" for n in names]
    hide_others = [f"- /{map_path(n, leaf)}" for n in others for leaf in RASTER_LEAVES]
    hide_rasters = [f"- /{map_path(n, leaf)}" for n in names for leaf in RASTER_LEAVES]
    view2d = rrb.Spatial2DView(
        name="global map",
        origin="/",
        contents=["+ /world/**", f"- /{LOCAL_MAP}", *hide_gridmaps, *hide_others],
    )
    view3d = rrb.Spatial3DView(
        name="world 3D (GridMap, objects)",
        origin="/world",
        contents=["+ /world/**", f"- /{GROUND_TRUTH}", f"- /{LOCAL_MAP}", *hide_rasters],
    )
    tabs = [view2d, view3d]
    for n in others:
        tabs.append(
            rrb.Spatial2DView(
                name=map_path(n).removeprefix("world/maps/"),
                origin="/",
                contents=[
                    f"+ /{map_path(n, 'probability')}",
                    f"+ /{map_path(n, 'decision')}",
                    "+ /world/vehicle/**",
                    f"- /{LOCAL_MAP}",
                    "+ /world/objects",
                ],
            )
        )
    operator = rrb.Vertical(
        rrb.Spatial2DView(
            name="local map (vehicle frame, forward up)",
            origin=f"/{OPERATOR}",
            contents=["+ /world/vehicle/**", "+ /world/sensors/**"],
        ),
        rrb.TimeSeriesView(name="speed (m/s)", origin=f"/{SPEED}"),
        rrb.TimeSeriesView(name="steering angle (deg)", origin=f"/{STEERING}"),
        row_shares=[3, 1, 1],
    )
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="metrics", origin="/metrics"),
        rrb.TimeSeriesView(name="raw", origin="/raw"),
        rrb.TextLogView(name="events", origin="/log"),
    )
    return rrb.Blueprint(rrb.Horizontal(rrb.Tabs(*tabs), operator, plots, column_shares=[3, 2, 2]))
