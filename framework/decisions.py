"""Decision rules (thesis 3.2.3, 3.3.3 b): occupancy probabilities to labels.

Labels are ``uint8``: :data:`EMPTY` 0, :data:`OCCUPIED` 1, :data:`UNKNOWN` 2. Cells never
observed are unknown whatever their value. Rules compare log-odds against the logit of their
thresholds, so a cell exactly at 0.5 (log-odds 0.0) is decided exactly.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.grid import OccupancyGrid, logit

EMPTY, OCCUPIED, UNKNOWN = np.uint8(0), np.uint8(1), np.uint8(2)
LABEL_NAMES = {0: "empty", 1: "occupied", 2: "unknown"}

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class DecisionRule(ABC):
    """Base of every decision rule; ``kind`` is its name in pipeline YAML."""

    kind: ClassVar[str]
    Config: ClassVar[type[BaseModel]]

    @classmethod
    def from_config(cls, config: BaseModel) -> DecisionRule:
        return cls(**config.model_dump(exclude={"kind"}))

    @abstractmethod
    def _label(self, log_odds: np.ndarray) -> np.ndarray:
        """Labels for every cell from its log-odds, before masking the unobserved ones."""

    def decide(self, grid: OccupancyGrid) -> np.ndarray:
        """Labels ``(height, width)`` uint8 for ``grid``; never-observed cells are unknown."""
        labels = self._label(grid.log_odds)
        labels[~grid.observed] = UNKNOWN
        return labels


class MapDecisionConfig(BaseModel):
    model_config = STRICT
    kind: Literal["map"] = Field(description="Maximum a posteriori rule (3.21).")


class MapDecision(DecisionRule):
    """MAP (3.21): occupied above 0.5, empty below, unknown at exactly 0.5."""

    kind = "map"
    Config = MapDecisionConfig

    def _label(self, log_odds: np.ndarray) -> np.ndarray:
        labels = np.full(log_odds.shape, UNKNOWN, dtype=np.uint8)
        labels[log_odds > 0] = OCCUPIED
        labels[log_odds < 0] = EMPTY
        return labels


class BandDecisionConfig(BaseModel):
    model_config = STRICT
    kind: Literal["band"] = Field(description="An unknown band between two probabilities.")
    empty_below: float = Field(0.4, gt=0, lt=1, description="Empty when P(occ) < this.")
    occupied_above: float = Field(0.6, gt=0, lt=1, description="Occupied when P(occ) > this.")

    @model_validator(mode="after")
    def _ordered(self) -> BandDecisionConfig:
        if self.empty_below > self.occupied_above:
            raise ValueError("empty_below must not exceed occupied_above")
        return self


class BandDecision(DecisionRule):
    """Unknown band (3.3.3 b): empty below ``empty_below``, occupied above ``occupied_above``."""

    kind = "band"
    Config = BandDecisionConfig

    def __init__(self, empty_below: float = 0.4, occupied_above: float = 0.6) -> None:
        self.lo, self.hi = np.float32(logit(empty_below)), np.float32(logit(occupied_above))

    def _label(self, log_odds: np.ndarray) -> np.ndarray:
        labels = np.full(log_odds.shape, UNKNOWN, dtype=np.uint8)
        labels[log_odds > self.hi] = OCCUPIED
        labels[log_odds < self.lo] = EMPTY
        return labels


class ThresholdDecisionConfig(BaseModel):
    model_config = STRICT
    kind: Literal["threshold"] = Field(description="Binary map at a threshold (3.4.6: 60%).")
    threshold: float = Field(0.6, gt=0, lt=1, description="Occupied when P(occ) >= this.")


class ThresholdDecision(DecisionRule):
    """Binary map (3.4.6): occupied where P(occ) >= ``threshold``, empty elsewhere."""

    kind = "threshold"
    Config = ThresholdDecisionConfig

    def __init__(self, threshold: float = 0.6) -> None:
        self.t = np.float32(logit(threshold))

    def _label(self, log_odds: np.ndarray) -> np.ndarray:
        return np.where(log_odds >= self.t, OCCUPIED, EMPTY).astype(np.uint8)


BUILTIN_DECISION_RULES: tuple[type[DecisionRule], ...] = (
    MapDecision,
    BandDecision,
    ThresholdDecision,
)
