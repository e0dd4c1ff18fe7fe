"""The fusion-strategy base: sensor views in, grids out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.blackboard import DropCounter
from framework.geometry import Pose2D
from framework.grid import OccupancyGrid
from framework.observations import RangeObservation
from framework.sensor_models import SURFACE_RENORMALISATION, RangeSensorModel


class WheelScaleConfig(BaseModel):
    """``fusion.wheel_scale``: the candidate wheel scale errors (fractions of travel)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    span: float = Field(
        0.015,
        gt=0,
        le=0.2,
        description="Largest scale error tried, either sign (0.015 = 1.5 %: 3 sigma of the "
        "default wheel's).",
    )
    step: float = Field(0.0025, gt=0, description="Spacing of the candidates (0.0025 = 0.25 %).")

    @model_validator(mode="after")
    def _some_candidates(self) -> WheelScaleConfig:
        if self.step > self.span:
            raise ValueError(f"wheel_scale: step {self.step} is larger than span {self.span}")
        n = self.span / self.step  # counted before anything is built: a tiny step is an error
        if not n <= 100.0 + 1e-9:
            raise ValueError(
                f"wheel_scale: span {self.span} / step {self.step} gives more than 201 "
                "candidates (at most 201)"
            )
        return self

    def errors(self) -> np.ndarray:
        """The candidate scale errors ``e_k``, ascending, symmetric about 0 and holding 0:
        ``k * step`` for ``|k| <= span / step`` (a span that is not a whole number of steps
        ends at the last whole step)."""
        n = int(np.floor(self.span / self.step + 1e-9))
        return np.arange(-n, n + 1, dtype=np.float64) * self.step


class FusionConfig(BaseModel):
    """Fields every fusion section has; strategies subclass it and add ``kind``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    rasterizer: Literal["exhaustive", "center_point"] = Field(
        "center_point", description="Beam-to-cell method (3.4.5, fig. 3.29-3.33)."
    )
    rule: Literal["bayes", "thesis"] = Field(
        "bayes", description="Update rule: binary Bayes in log-odds (3.19) or Appendix C."
    )
    inverse_model: Literal["thesis", "surface"] = Field(
        "thesis",
        description="The windows fused: the sensor model's whole window (Appendix A's "
        "occupancy transform, evidence behind the reading too) or 'surface' "
        "(RangeSensorModel.surface_windows: cut after the reading's bin, which "
        "starts at the reading; no evidence behind the surface).",
    )
    surface_renormalisation: float = Field(
        SURFACE_RENORMALISATION,
        ge=0,
        le=1,
        description="With inverse_model 'surface': the kept masses are divided by the kept "
        "mass to this power (0: cut only, 1: renormalised to sum 1). The bayes rule only: "
        "the thesis rule normalises the posterior, so a scale of the masses cancels.",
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
        description="Cores for the beam updates: 1, 2 (the rule 'bayes' only: the second "
        "core composes part of each view's batch into per-cell clamp maps, the maps equal to "
        "one core's up to float32 rounding) or auto (two where a view's batch is large "
        "enough by a cost estimate, see framework.beam_update.plan_threads). Default 1: a "
        "view of a few hundred beams never pays for the hand-over, and one core gives the "
        "same maps on every machine to the bit.",
    )
    two_core_merge: Literal["composed", "increments"] = Field(
        "composed",
        description="How the second core's part reaches the grid (framework.beam_update."
        "apply_beams): composed per-cell clamp maps (every clamp in order, as one core) or "
        "summed increments added and clamped once (faster, nearer twice one core; equal to "
        "one core while no clamp binds, but where the second part drives a cell into a clamp "
        "and back the overshoot stays: a cell at the free clamp that a view then hits often "
        "can end occupied on one core and still free here, or the other way round; where the "
        "two cores split a view depends on their timing, so runs do not repeat to the bit).",
    )
    occupied_max_range_m: dict[str, Annotated[float, Field(gt=0)]] = Field(
        default_factory=dict,
        description="Per range sensor (its name: metres): readings longer than this are "
        "fused as free space only, free up to the start of their sensor-model window and "
        "no evidence in or behind it (RangeSensorModel.free_space_windows): far readings "
        "are too noisy to place a surface in a cell. The rule 'bayes' only. Empty: every "
        "reading is evidence of both.",
    )

    wheel_scale: WheelScaleConfig | None = Field(
        None,
        description="Calibrate the odometry's wheel scale online by the maps' self-"
        "consistency (framework.fusion.wheel_scale): the views are fused under candidate "
        "scale errors and the least-conflict candidate's maps published. None: off.",
    )

    @model_validator(mode="after")
    def _two_cores_need_bayes(self) -> FusionConfig:
        if self.threads == 2 and self.rule != "bayes":
            raise ValueError(
                "threads: 2 needs rule: bayes (the thesis rule reads each cell's prior, so a "
                "view's beams cannot be split between cores); use threads: 1 or auto"
            )
        return self

    @model_validator(mode="after")
    def _free_only_needs_bayes(self) -> FusionConfig:
        if self.occupied_max_range_m and self.rule != "bayes":
            raise ValueError(
                "occupied_max_range_m needs rule: bayes (the thesis rule normalises each "
                "window's posterior, so a window of free space alone would come out occupied)"
            )
        return self

    def free_p(self) -> float:
        if self.free_probability is not None:
            return self.free_probability
        return 0.3 if self.rule == "bayes" else 0.0


@dataclass
class FusionStep:
    """What one sensor view did: beams fused, cell updates, and the world-frame beam geometry
    and the mask of the beams fused (for recording; ``fused`` None: the runner takes the
    beams :func:`framework.fusion.global_grid.usable_beams` keeps)."""

    beams: int
    cell_updates: int
    origins_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    angles_world: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fused: np.ndarray | None = None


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
        unknown = sorted(set(getattr(config, "occupied_max_range_m", {})) - set(models))
        if unknown:
            raise ValueError(
                f"fusion.occupied_max_range_m names {unknown}, which are not range sensors "
                f"of this pipeline; valid choices: {sorted(models)}"
            )

    @abstractmethod
    def integrate(self, obs: RangeObservation, pose: Pose2D) -> FusionStep:
        """Fuse one sensor view taken at vehicle pose ``pose`` (the pose at its stamp)."""

    @abstractmethod
    def maps(self) -> dict[str, OccupancyGrid]:
        """Every grid this strategy keeps, by name; ``"global"`` is the global map."""

    def set_pose_covariance(self, covariance: np.ndarray | None) -> None:  # noqa: B027
        """The pose covariance (3x3, x y theta) at the next view's stamp; for strategies that
        blur by pose uncertainty (3.3.3 d). Called by the runner before each ``integrate``."""

    def map_pose(self, pose: Pose2D) -> Pose2D:
        """The vehicle pose ``pose`` (the pose track's, i.e. dead reckoning's) in the frame of
        the global map: itself, unless the strategy re-registers the views
        (:class:`framework.fusion.wheel_scale.WheelScaleFusion`). What the recording draws
        over the map and navigation plans from."""
        return pose

    def finish(self) -> bool:
        """End of the run: compose what is still pending; True if the maps changed."""
        return False

    def warm_up(self) -> None:  # noqa: B027
        """Compile (or load from numba's cache) the kernels this strategy calls besides the
        beam update's, before the run's clock starts (the runner counts it as start-up)."""

    @property
    def global_map(self) -> OccupancyGrid:
        return self.maps()["global"]
