"""The planner (issue 9 item 1; thesis 3.3.3 d): start and goal in metres to waypoints.

:func:`plan_path` snaps the start and goal to their cells, runs A*
(:mod:`framework.planning.search`) and smooths the polyline ``start -> centres of the
cells -> goal`` (:mod:`framework.planning.smoothing`). The result says why when there is
no path (start or goal outside the grid or in a forbidden cell, goal unreachable): it never
raises for those and the search always ends (it closes each cell at most once).

:class:`Replanner` keeps a goal and re-runs A* when the map changes. Re-running was chosen
over D* Lite by measurement: A* on the 250 x 200 room map takes well under the 50 ms bar
(``benchmarks/bench_planner.py``: 1.1 ms for A* through the door, 2,600 cells expanded), so
an incremental search would add a second, harder to verify algorithm for a small gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from framework.planning.config import PlannerConfig
from framework.planning.cost_map import CostMap
from framework.planning.search import search_cells
from framework.planning.smoothing import SmoothedPath, dedupe, smooth_path


class PlanStatus(StrEnum):
    OK = "ok"
    START_OUTSIDE = "start_outside_grid"
    GOAL_OUTSIDE = "goal_outside_grid"
    START_BLOCKED = "start_in_obstacle"
    GOAL_BLOCKED = "goal_in_obstacle"
    UNREACHABLE = "unreachable"


class PlanningError(RuntimeError):
    """Raised by :meth:`PlanResult.raise_for_status` when there is no path."""


@dataclass(frozen=True, slots=True)
class PlanResult:
    """A plan. ``cost_m`` is the optimal cell path's cost (metres: length plus the
    penalties crossed, ``inf`` without a path); ``cells`` ``(n, 2)`` its cells ``(ix, iy)``;
    ``raw_m`` the polyline start, cell centres, goal; ``smoothed`` the smoothing's output
    (None without a path or with ``smooth: false``); ``expanded`` cells closed by A*."""

    status: PlanStatus
    message: str
    cost_m: float = math.inf
    cells: np.ndarray = field(default_factory=lambda: np.empty((0, 2), dtype=np.int64))
    raw_m: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    smoothed: SmoothedPath | None = None
    expanded: int = 0

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.OK

    @property
    def waypoints_m(self) -> np.ndarray:
        """The path to drive ``(n, 2)`` metres: smoothed if smoothing ran, else ``raw_m``."""
        return self.smoothed.waypoints_m if self.smoothed is not None else self.raw_m

    def points_m(self) -> list[tuple[float, float]]:
        """The waypoints as ``plugins/vehicle``'s ``waypoints`` route takes them
        (``points_m``, world metres, no repeated point)."""
        return [(float(x), float(y)) for x, y in self.waypoints_m]

    def raise_for_status(self) -> PlanResult:
        if not self.ok:
            raise PlanningError(f"{self.status.value}: {self.message}")
        return self


def _endpoint_problem(cost_map: CostMap, xy: np.ndarray, name: str) -> PlanResult | None:
    geo = cost_map.geometry
    ix, iy = (int(v) for v in geo.world_to_cell(xy)[0])
    where = f"({xy[0]:.3f}, {xy[1]:.3f}) m, cell ({ix}, {iy})"
    outside = PlanStatus.START_OUTSIDE if name == "start" else PlanStatus.GOAL_OUTSIDE
    blocked = PlanStatus.START_BLOCKED if name == "start" else PlanStatus.GOAL_BLOCKED
    if not geo.contains_cell(ix, iy):
        return PlanResult(outside, f"{name} {where} is outside the grid")
    if cost_map.forbidden[iy, ix]:
        return PlanResult(
            blocked,
            f"{name} {where} is in a decided-occupied cell or within "
            f"{cost_map.inflation_m:.2f} m of one",
        )
    return None


def plan_path(
    cost_map: CostMap,
    start_xy: tuple[float, float] | np.ndarray,
    goal_xy: tuple[float, float] | np.ndarray,
    config: PlannerConfig | None = None,
) -> PlanResult:
    """Plan from ``start_xy`` to ``goal_xy`` (world metres) on ``cost_map`` (module doc)."""
    cfg = config or PlannerConfig()
    start = np.asarray(start_xy, dtype=np.float64).reshape(2)
    goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    if not (np.isfinite(start).all() and np.isfinite(goal).all()):
        raise ValueError(f"start and goal must be finite, got {start}, {goal}")
    for xy, name in ((start, "start"), (goal, "goal")):
        problem = _endpoint_problem(cost_map, xy, name)
        if problem is not None:
            return problem
    geo = cost_map.geometry
    (sx, sy), (tx, ty) = geo.world_to_cell(start)[0], geo.world_to_cell(goal)[0]
    s, t = (int(sx), int(sy)), (int(tx), int(ty))
    found = search_cells(cost_map, s, t)
    if not found.found:
        return PlanResult(
            PlanStatus.UNREACHABLE,
            f"no path from cell {s} to cell {t}: {found.expanded} cells reachable",
            expanded=found.expanded,
        )
    raw = dedupe(np.vstack([start, geo.cell_to_world(found.cells), goal]))
    smoothed = None
    if cfg.smooth and len(raw) >= 2:
        smoothed = smooth_path(
            cost_map, raw, cfg.min_turning_radius_m, cfg.fillet_radius_m, cfg.arc_step_m
        )
    return PlanResult(PlanStatus.OK, "ok", found.cost_m, found.cells, raw, smoothed, found.expanded)


class Replanner:
    """Keeps a goal and the last plan; :meth:`update` replans (A* re-run) whenever the cost
    map differs from the one the last plan was made on, and says why."""

    def __init__(self, goal_xy: tuple[float, float], config: PlannerConfig | None = None):
        self.goal_xy = (float(goal_xy[0]), float(goal_xy[1]))
        self.config = config or PlannerConfig()
        self.result: PlanResult | None = None
        self._penalty: np.ndarray | None = None
        self.replans = 0
        self.last_reason = ""

    def path_blocked(self, cost_map: CostMap) -> bool:
        """True if the last plan's cells or waypoints touch a cell ``cost_map`` forbids."""
        from framework.planning.segments import polyline_blocked

        if self.result is None or not self.result.ok:
            return False
        cells = self.result.cells
        if cost_map.forbidden[cells[:, 1], cells[:, 0]].any():
            return True
        return polyline_blocked(cost_map, self.result.waypoints_m)

    def update(self, cost_map: CostMap, position_xy: tuple[float, float]) -> PlanResult:
        """The plan from ``position_xy`` on ``cost_map``: a new one if the map changed (or
        there is none yet), else the last one. ``last_reason`` says which."""
        if self.result is None or self._penalty is None:
            reason = "first plan"
        elif self.path_blocked(cost_map):
            reason = "a new obstacle blocks the path"
        elif not np.array_equal(self._penalty, cost_map.penalty):
            reason = "the map changed"
        else:
            self.last_reason = "map unchanged"
            return self.result
        self.result = plan_path(cost_map, position_xy, self.goal_xy, self.config)
        self._penalty = cost_map.penalty.copy()
        self.replans += 1
        self.last_reason = reason
        return self.result
