"""Files a run writes besides the recording: the final maps as PNG (``--png DIR``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from framework.decisions import EMPTY, OCCUPIED

if TYPE_CHECKING:
    from framework.assembly import Assembly


def probability_image(p: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """8-bit greyscale, world +y up: occupied dark, empty white, never observed mid grey."""
    img = np.round(255.0 * (1.0 - p)).astype(np.uint8)
    img[~observed] = 128
    return np.flipud(img)


def decision_image(labels: np.ndarray) -> np.ndarray:
    """8-bit greyscale, world +y up: empty white, occupied black, unknown grey."""
    img = np.full(labels.shape, 128, dtype=np.uint8)
    img[labels == EMPTY] = 255
    img[labels == OCCUPIED] = 0
    return np.flipud(img)


def write_pngs(asm: Assembly, folder: Path, scale: int = 4) -> list[Path]:
    """Write ``<name>_probability.png`` and ``<name>_decision.png``, each cell ``scale`` px."""
    folder.mkdir(parents=True, exist_ok=True)
    grid = asm.fusion.global_map
    images = {
        "probability": probability_image(grid.probabilities(), grid.observed),
        "decision": decision_image(asm.decision.decide(grid)),
    }
    written = []
    for kind, img in images.items():
        big = np.kron(img, np.ones((scale, scale), dtype=np.uint8))
        path = folder / f"{asm.config.name}_{kind}.png"
        if not cv2.imwrite(str(path), big):
            raise OSError(f"could not write {path}")
        written.append(path)
    return written
