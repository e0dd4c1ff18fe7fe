"""Slow, obvious reference implementations of the ray update kernels, for the tests.

Nothing here is clever: the traversal intersects the beam with every grid line in exact
rational arithmetic (``fractions.Fraction`` of the same float inputs the kernels see), the
exhaustive method sums the overlap of each chord with each pdf bin, the centre-point method
looks each bin centre up with ``floor``, and the update rules loop over cells in Python
floats. The few tolerances are the kernels' own documented ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from framework.grid import GridGeometry, OccupancyGrid
from framework.kernels._beam_update import FREE_TOL, THESIS_MIN_EVIDENCE
from framework.kernels._traverse import CHORD_EPS


@dataclass(frozen=True)
class Frame:
    """A beam in continuous cell coordinates (the kernels' formulas, so the same floats)."""

    cx: float
    cy: float
    dx: float
    dy: float
    uw: float  # window start, cells
    qc: float  # bin width, cells


@dataclass(frozen=True)
class Chord:
    ix: int
    iy: int
    t_enter: Fraction
    t_exit: Fraction

    @property
    def length(self) -> Fraction:
        return self.t_exit - self.t_enter


def frame(
    geometry: GridGeometry, origin_m, angle_rad: float, window_start_m: float, bin_width_m: float
) -> Frame:
    res = geometry.resolution_m
    return Frame(
        cx=(float(origin_m[0]) - geometry.origin_x_m) / res,
        cy=(float(origin_m[1]) - geometry.origin_y_m) / res,
        dx=math.cos(angle_rad),
        dy=math.sin(angle_rad),
        uw=float(window_start_m) / res,
        qc=float(bin_width_m) / res,
    )


def exact_chords(f: Frame, t_lo: float, t_hi: float, width: int, height: int) -> list[Chord]:
    """Every piece of the segment ``[t_lo, t_hi]`` between consecutive grid-line crossings
    that lies inside the grid, in order, with exact parameters (no tolerance at all)."""
    cx, cy, dx, dy = (Fraction(v) for v in (f.cx, f.cy, f.dx, f.dy))
    lo, hi = Fraction(t_lo), Fraction(t_hi)
    cuts = {lo, hi}
    for c, d, size in ((cx, dx, width), (cy, dy, height)):
        if d != 0:
            for k in range(size + 1):
                t = (k - c) / d
                if lo < t < hi:
                    cuts.add(t)
    ts = sorted(cuts)
    out = []
    for a, b in zip(ts, ts[1:], strict=False):
        mid = (a + b) / 2
        ix, iy = math.floor(cx + mid * dx), math.floor(cy + mid * dy)
        if 0 <= ix < width and 0 <= iy < height:
            out.append(Chord(ix, iy, a, b))
    return out


def crossed(f: Frame, t_lo: float, t_hi: float, width: int, height: int) -> list[Chord]:
    """The cells the segment passes through: chords longer than ``CHORD_EPS``."""
    return [c for c in exact_chords(f, t_lo, t_hi, width, height) if c.length > CHORD_EPS]


def free_chords(f: Frame, width: int, height: int, rasterizer: str = "exhaustive") -> list[Chord]:
    """Cells whose whole chord lies before the window start (exit <= uw + FREE_TOL); for
    ``center_point``, before the first bin centre (exit <= uw + qc/2 + FREE_TOL)."""
    start = Fraction(f.uw) + (Fraction(f.qc) / 2 if rasterizer == "center_point" else 0)
    limit = start + Fraction(FREE_TOL)
    return [c for c in crossed(f, 0.0, float(start) + 1.0, width, height) if c.t_exit <= limit]


def exhaustive(
    f: Frame, masses: list[float], width: int, height: int
) -> list[tuple[int, int, float]]:
    """Fig. 3.29/3.30: each cell crossed by the window (and not free) gets the integral of
    the piecewise-constant pdf (density ``m_k / q`` on bin ``k``) over its chord."""
    n = len(masses)
    uw, qc = Fraction(f.uw), Fraction(f.qc)
    limit = uw + Fraction(FREE_TOL)
    out = []
    for c in crossed(f, 0.0, f.uw + n * f.qc, width, height):
        if c.t_exit <= limit:
            continue
        total = Fraction(0)
        for k, m in enumerate(masses):
            a, b = uw + k * qc, uw + (k + 1) * qc
            overlap = min(b, c.t_exit) - max(a, c.t_enter)
            if overlap > 0:
                total += overlap / qc * Fraction(m)
        out.append((c.ix, c.iy, float(total)))
    return out


def exhaustive_numeric(
    f: Frame, masses: list[float], width: int, height: int, samples: int = 20000
) -> dict[tuple[int, int], float]:
    """The same integral by the midpoint rule over ``samples`` points of the window."""
    n = len(masses)
    length = n * f.qc
    out: dict[tuple[int, int], float] = {}
    for i in range(samples):
        s = (i + 0.5) * length / samples
        k = min(int(s / f.qc), n - 1)
        t = f.uw + s
        ix, iy = math.floor(f.cx + t * f.dx), math.floor(f.cy + t * f.dy)
        if 0 <= ix < width and 0 <= iy < height:
            out[(ix, iy)] = out.get((ix, iy), 0.0) + masses[k] / f.qc * length / samples
    return out


def center_point(
    f: Frame, masses: list[float], width: int, height: int
) -> list[tuple[int, int, float]]:
    """Fig. 3.31/3.32: bin ``k``'s whole mass to the cell holding its centre; consecutive
    bins in one cell summed; centres outside the grid dropped."""
    out: list[tuple[int, int, float]] = []
    for k, m in enumerate(masses):
        u = f.uw + (k + 0.5) * f.qc
        ix, iy = math.floor(f.cx + u * f.dx), math.floor(f.cy + u * f.dy)
        if not (0 <= ix < width and 0 <= iy < height):
            continue
        if out and out[-1][:2] == (ix, iy):
            out[-1] = (ix, iy, out[-1][2] + m)
        else:
            out.append((ix, iy, m))
    return out


def _logit(p: float, pmin: float, pmax: float) -> float:
    p = min(max(p, pmin), pmax)
    return math.log(p / (1.0 - p))


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def apply_one(
    grid: OccupancyGrid,
    free: list[tuple[int, int]],
    window: list[tuple[int, int, float]],
    rule: str,
    free_probability: float,
) -> int:
    """One beam's update rule, cell by cell in Python floats; returns the cell updates."""
    lo_cl, hi_cl = (float(v) for v in grid.clamp_log_odds)
    pmin, pmax = grid.clamp_min, grid.clamp_max
    L, obs = grid.log_odds, grid.observed

    def store(ix: int, iy: int, value: float) -> None:
        L[iy, ix] = np.float32(min(max(value, lo_cl), hi_cl))
        obs[iy, ix] = True

    free_value = _logit(free_probability, pmin, pmax)
    for ix, iy in free:
        store(ix, iy, float(L[iy, ix]) + free_value if rule == "bayes" else free_value)
    if rule == "bayes":
        cum = 0.0
        for ix, iy, m in window:
            cum += m
            store(ix, iy, float(L[iy, ix]) + _logit(0.5 * m + 0.5 * cum, pmin, pmax))
    else:
        post = [_sigmoid(float(L[iy, ix])) * m for ix, iy, m in window]
        s = max(sum(post), THESIS_MIN_EVIDENCE)
        cum = 0.0
        for (ix, iy, _), q in zip(window, post, strict=True):
            cum += q / s
            store(ix, iy, _logit(0.5 * (q / s) + 0.5 * cum, pmin, pmax))
    return len(free) + len(window)


def apply_beams(
    grid: OccupancyGrid, beams, rasterizer: str, rule: str, free_probability: float
) -> int:
    """Reference of ``framework.beam_update.apply_beams``: the beams one after the other."""
    g = grid.geometry
    total = 0
    for b in range(len(beams.angles_rad)):
        n = int(beams.n_bins[b])
        masses = [float(m) for m in beams.masses[b, :n]]
        f = frame(
            g,
            beams.origins_m[b],
            float(beams.angles_rad[b]),
            float(beams.window_start_m[b]),
            beams.bin_width_m,
        )
        free = [(c.ix, c.iy) for c in free_chords(f, g.width, g.height, rasterizer)]
        if rasterizer == "exhaustive":
            window = exhaustive(f, masses, g.width, g.height)
        else:
            window = center_point(f, masses, g.width, g.height)
        total += apply_one(grid, free, window, rule, free_probability)
    return total
