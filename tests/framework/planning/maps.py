"""Random cost maps for the planner's tests, all from fixed seeds."""

from __future__ import annotations

import numpy as np

from framework.decisions import EMPTY, OCCUPIED, UNKNOWN
from framework.grid import GridGeometry


def random_labels(rng: np.random.Generator, shape: tuple[int, int], p_occ: float, p_unk: float):
    """Labels with independent cells occupied / unknown, probabilities to match."""
    u = rng.random(shape)
    labels = np.full(shape, EMPTY, dtype=np.uint8)
    labels[u < p_occ + p_unk] = UNKNOWN
    labels[u < p_occ] = OCCUPIED
    prob = np.where(labels == OCCUPIED, 0.9, rng.uniform(0.0, 0.45, shape))
    prob[labels == UNKNOWN] = 0.5
    return labels, prob


def boxes_map(rng: np.random.Generator, width: int, height: int, n_boxes: int, res: float = 0.1):
    """A map of ``n_boxes`` random rectangles, everything else observed empty."""
    geo = GridGeometry(res, width, height)
    labels = np.full(geo.shape, EMPTY, dtype=np.uint8)
    for _ in range(n_boxes):
        x0, y0 = rng.integers(0, width - 4), rng.integers(0, height - 4)
        labels[y0 : y0 + rng.integers(2, 12), x0 : x0 + rng.integers(2, 12)] = OCCUPIED
    prob = np.where(labels == OCCUPIED, 0.95, rng.uniform(0.0, 0.3, geo.shape))
    return geo, labels, prob
