"""Path planning on the occupancy grid (issue 9 item 1; thesis 3.3.3 d).

A* over the cells with a cost that weighs distance against the occupancy probabilities
crossed, decided-occupied cells inflated by the vehicle's half-width forbidden, unknown
cells at their own cost; replanning by re-running A*; the cell path shortcut and filleted
into waypoints for the car-like vehicle's ``waypoints`` route.

- :mod:`.config`: :class:`PlannerConfig` (weights, inflation, turning radius).
- :mod:`.cost_map`: :class:`CostMap`, :func:`build_cost_map`, the inflation.
- :mod:`.segments`: exact cost and conservative blocking of straight segments.
- :mod:`.search`: :func:`search_cells`, the A* (and Dijkstra) search.
- :mod:`.smoothing`: shortcutting and corner arcs, :class:`SmoothedPath`.
- :mod:`.planner`: :func:`plan_path`, :class:`PlanResult`, :class:`Replanner`.
"""

from framework.planning.config import PlannerConfig
from framework.planning.cost_map import CostMap, build_cost_map, cost_map_from_grid, inflate
from framework.planning.planner import (
    PlanningError,
    PlanResult,
    PlanStatus,
    Replanner,
    plan_path,
)
from framework.planning.search import CellPath, search_cells
from framework.planning.segments import polyline_blocked, polyline_cost_m
from framework.planning.smoothing import SmoothedPath, smooth_path

__all__ = [
    "CellPath",
    "CostMap",
    "PlanResult",
    "PlanStatus",
    "PlannerConfig",
    "PlanningError",
    "Replanner",
    "SmoothedPath",
    "build_cost_map",
    "cost_map_from_grid",
    "inflate",
    "plan_path",
    "polyline_blocked",
    "polyline_cost_m",
    "search_cells",
    "smooth_path",
]
