"""Config fields that name another sensor of the pipeline, and their check.

A plugin marks such a field with ``json_schema_extra=SENSOR_REFERENCE`` (the odometry's
``wheel_source``, the structured-light sensor's ``camera``, the vehicle's ``avoidance.sensor``,
...). :func:`framework.config.pipeline.load_pipeline` then refuses a name no sensor has, as a
located config error: a misspelt name used to run to the end with that part silently idle.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from pydantic import BaseModel

SENSOR_REFERENCE: dict[str, Any] = {"sensor_reference": True}
"""``json_schema_extra`` of a field whose value (a string, or None for "none") must be the
name of one of the pipeline's sensors."""

Loc = tuple[str | int, ...]


def sensor_references(model: BaseModel, loc: Loc = ()) -> Iterator[tuple[Loc, str]]:
    """``(loc, name)`` of every marked field set to a name, in ``model`` and every model
    nested in it (fields, lists and tuples), ``loc`` as pydantic's error locations."""
    for field, info in type(model).model_fields.items():
        value = getattr(model, field)
        extra = info.json_schema_extra
        if isinstance(extra, dict) and extra.get("sensor_reference"):
            if value is not None:
                yield (*loc, field), str(value)
        elif isinstance(value, BaseModel):
            yield from sensor_references(value, (*loc, field))
        elif isinstance(value, list | tuple):
            for i, item in enumerate(value):
                if isinstance(item, BaseModel):
                    yield from sensor_references(item, (*loc, field, i))


def unknown_references(config: BaseModel, names: list[str]) -> list[tuple[Loc, str]]:
    """``(loc, message)`` for every marked field of ``config`` naming no sensor in ``names``."""
    return [
        (loc, f"no sensor named {name!r}; the pipeline's sensors: {', '.join(names)}")
        for loc, name in sensor_references(config)
        if name not in names
    ]
