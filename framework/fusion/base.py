"""The fusion-strategy base: sensor views in, grids out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from framework.blackboard import DropCounter
from framework.geometry import Pose2D
from framework.grid import OccupancyGrid
from framework.observations import RangeObservation
from framework.sensor_models import RangeSensorModel


class FusionConfig(BaseModel):
    """Fields every fusion section has; strategies subclass it and add ``kind``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    rasterizer: Literal["exhaustive", "center_point"] = Field(
        "center_point", description="Beam-to-cell method (3.4.5, fig. 3.29-3.33)."
    )
    rule: Literal["bayes", "thesis"] = Field(
        "bayes", description="Update rule: binary Bayes in log-odds (3.19) or Appendix C."
    )
    free_probability: float | None = Field(
        None,
        ge=0,
        le=1,
        description="P(occ) given to cells before the pdf window (default 0.3 for bayes, "
        "0.0 for thesis, as Appendix C sets them to 0).",
    )
    threads: Literal[1, 2, "auto"] = Field(
        1,
        description="Cores for the beam updates: 1, 2 (two spatial tiles, bit-identical "
        "maps) or auto (two where a view's batch is large enough by a cost estimate, see "
        "framework.beam_update.plan_threads). Default 1: on the machine measured, two cores "
        "did not pay (bench_kernels two-core rows).",
    )

    def free_p(self) -> float:
        if self.free_probability is not None:
            return self.free_probability
        return 0.3 if self.rule == "bayes" else 0.0


@dataclass
class FusionStep:
    """What one sensor view did: beams fused, cell updates, and the world-frame beam geometry
    (for recording)."""

    beams: int
    cell_updates: int
    origins_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    angles_world: np.ndarray = field(default_factory=lambda: np.zeros(0))


GridFactory = Callable[[], OccupancyGrid]


class FusionStrategy(ABC):
    """Base of every fusion strategy; ``maps()`` names every grid it keeps (``global`` first)."""

    kind: ClassVar[str]
    Config: ClassVar[type[FusionConfig]]

    def __init__(
        self,
        config: Any,
        make_grid: GridFactory,
        models: dict[str, RangeSensorModel],
        drops: DropCounter,
    ) -> None:
        self.config = config
        self.make_grid = make_grid
        self.models = models
        self.drops = drops

    @abstractmethod
    def integrate(self, obs: RangeObservation, pose: Pose2D) -> FusionStep:
        """Fuse one sensor view taken at vehicle pose ``pose`` (the pose at its stamp)."""

    @abstractmethod
    def maps(self) -> dict[str, OccupancyGrid]:
        """Every grid this strategy keeps, by name; ``"global"`` is the global map."""

    def set_pose_covariance(self, covariance: np.ndarray | None) -> None:  # noqa: B027
        """The pose covariance (3x3, x y theta) at the next view's stamp; for strategies that
        blur by pose uncertainty (3.3.3 d). Called by the runner before each ``integrate``."""

    def finish(self) -> bool:
        """End of the run: compose what is still pending; True if the maps changed."""
        return False

    @property
    def global_map(self) -> OccupancyGrid:
        return self.maps()["global"]
