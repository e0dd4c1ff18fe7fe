"""Map quality against ground truth (DESIGN "Simulation"; thesis 3.4.6, fig. 3.36-3.37).

Scores a fused map and its decided labels against the ground-truth raster of a simulated
world. Truth convention (:data:`TRUTH_CONVENTION`): a cell is occupied when an obstacle
covers any part of it, found by supersampling the cell (``framework.sim.ground_truth``).

Cell sets, for a grid of ``N`` cells with truth ``T`` (occupied) and labels ``L``:

* observed ``O``: ``grid.observed``; decided ``D = O & (L != UNKNOWN)``, the observed cells
  labelled empty or occupied; undecided ``O & (L == UNKNOWN)`` (e.g. inside an unknown band).
* a decided cell is *correct* when ``L == OCCUPIED`` and ``T``, or ``L == EMPTY`` and not ``T``.

Metrics (keys of :meth:`MapQuality.as_dict`, stable; ``None`` where a denominator is 0):

* ``coverage`` ``|O| / N``; ``coverage_free`` ``|O & ~T| / |~T|``; ``coverage_occupied``
  ``|O & T| / |T|``.
* ``undecided_observed`` ``|O & L==UNKNOWN| / |O|``.
* ``accuracy_observed`` ``correct / |D|``: accuracy of the decisions made (undecided observed
  cells are left out here and counted by ``undecided_observed``).
* ``accuracy_all`` ``correct / N``: every cell not decided correctly is wrong, so unknown
  cells (observed or not) count as errors.
* ``false_occupied_rate`` ``|D & L==OCCUPIED & ~T| / |D|``; ``false_empty_rate``
  ``|D & L==EMPTY & T| / |D|``. Together with ``accuracy_observed`` they sum to 1.
* ``cross_entropy_observed`` / ``cross_entropy_all``: mean binary cross-entropy in nats,
  ``-[t ln p + (1 - t) ln(1 - p)]`` of ``p = P(occ)`` (``grid.probabilities()``, clipped to
  ``[1e-6, 1 - 1e-6]``) against ``t = T``, over ``O`` / over all cells (unobserved cells keep
  their prior, so a prior of 0.5 costs ``ln 2`` each).
* ``brier_observed`` / ``brier_all``: mean ``(p - t)^2`` over ``O`` / all cells (unclipped p).

Cell counts are reported too (``cells``, ``observed_cells``, ``decided_cells``,
``truth_occupied_cells``). Everything is computed in float64 from integer counts, so the
numbers are deterministic for a given grid.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import OccupancyGrid

if TYPE_CHECKING:
    from framework.assembly import Assembly

TRUTH_CONVENTION = "any_part_covered_supersampled"
P_CLIP = 1e-6
_DIGITS = 9  # rounding of rates in as_dict(): stable JSON, far below any meaningful change


def _ratio(num: int, den: int) -> float | None:
    return None if den == 0 else num / den


def _round(v: float | None) -> float | None:
    return None if v is None else round(float(v), _DIGITS)


@dataclass(frozen=True, slots=True)
class MapQuality:
    """Scores of one decided map against ground truth (definitions: module docstring)."""

    cells: int
    observed_cells: int
    decided_cells: int
    truth_occupied_cells: int
    coverage: float
    coverage_free: float | None
    coverage_occupied: float | None
    undecided_observed: float | None
    accuracy_observed: float | None
    accuracy_all: float
    false_occupied_rate: float | None
    false_empty_rate: float | None
    cross_entropy_observed: float | None
    cross_entropy_all: float
    brier_observed: float | None
    brier_all: float
    truth_convention: str = TRUTH_CONVENTION

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``metrics.map_quality`` in the summary); rates rounded to 1e-9."""
        return {k: (_round(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def _check(grid: OccupancyGrid, labels: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, ...]:
    shape = grid.geometry.shape
    lab, tru = np.asarray(labels), np.asarray(truth)
    if lab.shape != shape or tru.shape != shape:
        raise ValueError(
            f"labels {lab.shape} and truth {tru.shape} must both have the grid's shape {shape}"
        )
    if tru.dtype != np.bool_:
        raise ValueError(f"truth_occupied must be a bool array, got {tru.dtype}")
    if np.any(lab > UNKNOWN):
        raise ValueError("labels must be EMPTY (0), OCCUPIED (1) or UNKNOWN (2)")
    return lab, tru


def _cross_entropy(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    pc = np.clip(p, P_CLIP, 1.0 - P_CLIP)
    return -np.where(t, np.log(pc), np.log1p(-pc))


def map_quality(grid: OccupancyGrid, labels: np.ndarray, truth_occupied: np.ndarray) -> MapQuality:
    """Score ``labels`` (``decision.decide(grid)``) and ``grid``'s P(occ) against
    ``truth_occupied`` (bool ``[iy, ix]``, e.g. ``ground_truth_raster(world, geometry)``)."""
    lab, truth = _check(grid, labels, truth_occupied)
    observed = np.asarray(grid.observed, dtype=np.bool_)
    decided = observed & (lab != UNKNOWN)
    said_occ, said_empty = decided & (lab == OCCUPIED), decided & (lab == EMPTY)
    n = int(truth.size)
    n_obs, n_dec = int(observed.sum()), int(decided.sum())
    n_true_occ = int(truth.sum())
    correct = int((said_occ & truth).sum() + (said_empty & ~truth).sum())
    p = grid.probabilities().astype(np.float64)
    t = truth.astype(np.float64)
    ce, sq = _cross_entropy(p, truth), (p - t) ** 2
    return MapQuality(
        cells=n,
        observed_cells=n_obs,
        decided_cells=n_dec,
        truth_occupied_cells=n_true_occ,
        coverage=n_obs / n,
        coverage_free=_ratio(int((observed & ~truth).sum()), n - n_true_occ),
        coverage_occupied=_ratio(int((observed & truth).sum()), n_true_occ),
        undecided_observed=_ratio(n_obs - n_dec, n_obs),
        accuracy_observed=_ratio(correct, n_dec),
        accuracy_all=correct / n,
        false_occupied_rate=_ratio(int((said_occ & ~truth).sum()), n_dec),
        false_empty_rate=_ratio(int((said_empty & truth).sum()), n_dec),
        cross_entropy_observed=float(ce[observed].mean()) if n_obs else None,
        cross_entropy_all=float(ce.mean()),
        brier_observed=float(sq[observed].mean()) if n_obs else None,
        brier_all=float(sq.mean()),
    )


@dataclass(frozen=True, slots=True)
class WallsReached:
    """Of the truth-occupied cells among the ``reached`` ones, how many were decided occupied."""

    reached_cells: int
    truth_occupied_reached: int
    decided_occupied: int
    fraction: float | None  # decided_occupied / truth_occupied_reached; None if 0 reached

    def as_dict(self) -> dict[str, Any]:
        return {k: (_round(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def _reached_mask(reached: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    r = np.asarray(reached)
    if r.dtype == np.bool_:
        if r.shape != shape:
            raise ValueError(f"reached mask has shape {r.shape}, the grid is {shape}")
        return r
    idx = r.reshape(-1, 2).astype(np.int64)
    inside = (idx[:, 0] >= 0) & (idx[:, 0] < shape[1]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[0])
    mask = np.zeros(shape, dtype=np.bool_)
    mask[idx[inside, 1], idx[inside, 0]] = True
    return mask


def wall_cells_reached(
    labels: np.ndarray, truth_occupied: np.ndarray, reached: np.ndarray
) -> WallsReached:
    """Recall of obstacles where the sensors could see them.

    ``reached`` is either a bool mask ``[iy, ix]`` of the grid's shape or integer cell
    indices ``(n, 2)`` as ``(ix, iy)`` (duplicates and cells outside the grid are ignored),
    e.g. the cells the beams' pdf windows covered. Returns how many truth-occupied cells
    were reached and the fraction of those labelled :data:`OCCUPIED`.
    """
    lab, truth = np.asarray(labels), np.asarray(truth_occupied, dtype=np.bool_)
    if lab.shape != truth.shape:
        raise ValueError(f"labels {lab.shape} and truth {truth.shape} differ in shape")
    mask = _reached_mask(reached, truth.shape)
    walls = mask & truth
    n_walls = int(walls.sum())
    hit = int((walls & (lab == OCCUPIED)).sum())
    return WallsReached(int(mask.sum()), n_walls, hit, _ratio(hit, n_walls))


def assembly_map_quality(asm: Assembly, labels: np.ndarray | None = None) -> MapQuality | None:
    """:func:`map_quality` of an assembled pipeline's global map against its world's ground
    truth; ``None`` when the pipeline has no simulated world. ``labels`` default to
    ``asm.decision.decide(asm.fusion.global_map)``."""
    if asm.world is None:
        return None
    from framework.sim.ground_truth import ground_truth_raster

    grid = asm.fusion.global_map
    if labels is None:
        labels = asm.decision.decide(grid)
    return map_quality(grid, labels, ground_truth_raster(asm.world, asm.geometry))
