"""YAML forms of the range sensor models (a fixed, core set: ``gaussian``, ``histogram``,
``segmented``). A sensor's config holds one under ``model:``; ``bin_width_m`` defaults to the
grid resolution (the thesis's q = 0.1 m), filled in by :func:`build_sensor_model`."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from framework.sensor_models import (
    GaussianRangeModel,
    HistogramRangeModel,
    RangeSensorModel,
    SegmentedRangeModel,
)

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


def check_histogram(masses: list[float], center_bin: int | None) -> None:
    """A measured histogram's masses sum to 1 and its centre bin is one of its bins."""
    total = sum(masses)
    if abs(total - 1.0) > 1e-6:
        raise ValueError(f"masses must sum to 1, they sum to {total:.6g}")
    if center_bin is not None and center_bin >= len(masses):
        raise ValueError(f"center_bin {center_bin} outside 0..{len(masses) - 1}")


class GaussianModelConfig(BaseModel):
    model_config = STRICT
    kind: Literal["gaussian"] = Field(description="Gaussian surface pdf (Appendix A).")
    sigma_m: float = Field(ge=0, description="Standard deviation at zero range, metres.")
    sigma_per_m: float = Field(0.0, ge=0, description="Growth of sigma per metre of range.")
    sigma_per_m2: float = Field(0.0, ge=0, description="Growth of sigma per square metre.")
    half_width_sigmas: float = Field(3.0, gt=0, description="Window half-width in sigmas.")
    bin_width_m: float | None = Field(None, gt=0, description="Bin step q; default grid size.")


class HistogramModelConfig(BaseModel):
    model_config = STRICT
    kind: Literal["histogram"] = Field(description="Measured histogram (fig. 3.23-3.26).")
    masses: list[Annotated[float, Field(ge=0, le=1)]] = Field(
        min_length=1, description="Surface pdf mass per bin, summing to 1."
    )
    center_bin: int | None = Field(None, ge=0, description="Bin centred on the reading.")
    bias_m: float = Field(0.0, description="Offset of the centre bin from the reading, metres.")
    bin_width_m: float | None = Field(None, gt=0, description="Bin step q; default grid size.")

    @model_validator(mode="after")
    def _sums_to_one(self) -> HistogramModelConfig:
        check_histogram(self.masses, self.center_bin)
        return self


SimpleModelConfig = Annotated[
    GaussianModelConfig | HistogramModelConfig, Field(discriminator="kind")
]


class SegmentConfig(BaseModel):
    model_config = STRICT
    upper_m: float = Field(gt=0, description="Upper end of the segment's range interval, metres.")
    model: SimpleModelConfig = Field(description="Model used for readings in this segment.")


class SegmentedModelConfig(BaseModel):
    model_config = STRICT
    kind: Literal["segmented"] = Field(description="A model per range interval (3.4.5).")
    segments: list[SegmentConfig] = Field(min_length=1, description="Segments, near to far.")

    @model_validator(mode="after")
    def _increasing(self) -> SegmentedModelConfig:
        bounds = [s.upper_m for s in self.segments]
        if any(b <= a for a, b in zip(bounds, bounds[1:], strict=False)):
            raise ValueError(f"segment upper_m must increase, got {bounds}")
        return self


SensorModelConfig = Annotated[
    GaussianModelConfig | HistogramModelConfig | SegmentedModelConfig,
    Field(discriminator="kind"),
]


def build_sensor_model(
    cfg: GaussianModelConfig | HistogramModelConfig | SegmentedModelConfig,
    default_bin_width_m: float,
) -> RangeSensorModel:
    """Construct the model a config describes; ``bin_width_m`` falls back to the grid size."""
    if isinstance(cfg, SegmentedModelConfig):
        models = [build_sensor_model(s.model, default_bin_width_m) for s in cfg.segments]
        return SegmentedRangeModel([s.upper_m for s in cfg.segments], models)
    q = cfg.bin_width_m or default_bin_width_m
    if isinstance(cfg, GaussianModelConfig):
        return GaussianRangeModel(
            cfg.sigma_m, q, cfg.sigma_per_m, cfg.sigma_per_m2, cfg.half_width_sigmas
        )
    return HistogramRangeModel(cfg.masses, q, cfg.center_bin, cfg.bias_m)
