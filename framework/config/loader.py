"""Validate YAML documents against pydantic models, reporting ``FILE:LINE:COL: path: message``.

``validate`` runs ``model.model_validate`` on the plain data of a ``YamlDocument`` and turns
every pydantic error into a located ``ConfigIssue``: the error's ``loc`` is walked through
the node tree (skipping the union tags pydantic inserts), unknown discriminator values list
the valid kinds, unknown keys point at the key and suggest the closest field name. It is
pure: nothing is built beyond the model, no file is written.
"""

from __future__ import annotations

import difflib
import types
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo
from pydantic_core import ErrorDetails

from .errors import ConfigError, ConfigIssue
from .yaml_source import Loc, YamlDocument, read_yaml

__all__ = ["load", "validate"]

M = TypeVar("M", bound=BaseModel)

_UNION_ORIGINS = (Union, types.UnionType)
_SEQUENCE_ORIGINS = (list, tuple, set, frozenset, Sequence)
_MAPPING_ORIGINS = (dict, Mapping)


def load(model: type[M], path: str | Path, *, context: dict[str, Any] | None = None) -> M:
    """Read ``path`` with ``read_yaml`` (default limits) and validate it as ``model``."""
    return validate(model, read_yaml(path), context=context)


def validate(model: type[M], doc: YamlDocument, *, context: dict[str, Any] | None = None) -> M:
    """Validate ``doc.data`` as ``model``; raise ``ConfigError`` with every located issue."""
    try:
        return model.model_validate(doc.data, context=context)
    except ValidationError as exc:
        issues = [_to_issue(model, doc, error) for error in exc.errors(include_url=False)]
        raise ConfigError(issues) from None


def _to_issue(model: type[BaseModel], doc: YamlDocument, error: ErrorDetails) -> ConfigIssue:
    loc: Loc = tuple(error["loc"])
    kind = error["type"]
    ctx = error.get("ctx") or {}
    discriminator = str(ctx.get("discriminator", "")).strip("'\"")
    if kind == "union_tag_invalid" and discriminator:
        where = doc.locate((*loc, discriminator))
        message = (
            f"unknown {discriminator} {ctx.get('tag')!r}; "
            f"valid {discriminator}s: {ctx.get('expected_tags')}"
        )
    elif kind == "union_tag_not_found" and discriminator:
        where = doc.locate(loc)
        tags = _union_tags(_type_at(model, loc), discriminator)
        message = f"missing key {discriminator!r}" + (
            f"; valid {discriminator}s: {tags}" if tags else ""
        )
    elif kind == "extra_forbidden":
        where = doc.locate(loc, key=True)
        message = _unknown_key(model, doc, loc, where.path)
    elif kind == "missing" and loc:
        where = doc.locate(loc)
        what = "item" if isinstance(loc[-1], int) else "key"
        message = f"missing required {what} {loc[-1]!r}"
    else:
        where = doc.locate(loc)
        message = error["msg"].removeprefix("Value error, ") + _got(kind, error.get("input"))
    path = ".".join(str(part) for part in where.path)
    return ConfigIssue(str(doc.path), where.line, where.column, path, message)


def _got(kind: str, value: Any) -> str:
    """A short note on the offending input, where it helps read a type error."""
    if kind in ("value_error", "assertion_error"):
        return ""
    if value is None or isinstance(value, (str, int, float, bool)):
        text = repr(value)
        return f" (got {text if len(text) <= 40 else text[:37] + '...'})"
    if kind.endswith("_type") and isinstance(value, (dict, list)):
        return " (got a mapping)" if isinstance(value, dict) else " (got a list)"
    return ""


def _unknown_key(model: type[BaseModel], doc: YamlDocument, loc: Loc, path: Loc) -> str:
    key = path[-1] if path else loc[-1]
    message = f"unknown key {key!r}"
    owner = _type_at(model, loc[:-1])
    if not (isinstance(owner, type) and issubclass(owner, BaseModel)):
        return message
    present = _data_at(doc.data, path[:-1])
    names = [n for n in _field_names(owner) if not (isinstance(present, dict) and n in present)]
    close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.6)
    return message + (f"; did you mean {close[0]!r}?" if close else "")


def _data_at(data: Any, path: Loc) -> Any:
    for part in path:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _strip(tp: Any) -> Any:
    """Remove Annotated wrappers and a None member of an Optional."""
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            tp = get_args(tp)[0]
        elif origin in _UNION_ORIGINS:
            members = [m for m in get_args(tp) if m is not type(None)]
            if len(members) != 1:
                return tp
            tp = members[0]
        else:
            return tp


def _field(model: type[BaseModel], name: str | int) -> FieldInfo | None:
    for field_name, info in model.model_fields.items():
        if name in (field_name, info.alias, info.validation_alias):
            return info
    return None


def _field_names(model: type[BaseModel]) -> list[str]:
    return [info.alias or name for name, info in model.model_fields.items()]


def _literals(model: type[BaseModel], field_name: str | None = None) -> list[Any]:
    """Literal values of one field (or of every field) of ``model``."""
    infos = [_field(model, field_name)] if field_name else list(model.model_fields.values())
    values: list[Any] = []
    for info in infos:
        if info is not None and get_origin(_strip(info.annotation)) is Literal:
            values.extend(get_args(_strip(info.annotation)))
    return values


def _models_of(union: Any) -> list[type[BaseModel]]:
    members = [_strip(m) for m in get_args(union)]
    return [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]


def _type_at(model: type[BaseModel], loc: Loc) -> Any:
    """Best-effort type expected at ``loc`` (pydantic error location), or None."""
    tp: Any = model
    for part in loc:
        tp = _strip(tp)
        origin, args = get_origin(tp), get_args(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            info = _field(tp, part)
            if info is None:
                return None
            tp = info.annotation
        elif origin in _UNION_ORIGINS:  # part is the tag pydantic put in loc
            chosen = [m for m in _models_of(tp) if part == m.__name__ or part in _literals(m)]
            if not chosen:
                return None
            tp = chosen[0]
        elif origin in _SEQUENCE_ORIGINS and isinstance(part, int) and args:
            fixed = origin is tuple and args[-1] is not Ellipsis
            tp = args[part] if fixed and part < len(args) else args[0]
        elif origin in _MAPPING_ORIGINS and len(args) == 2:
            tp = args[1]
        else:
            return None
    return _strip(tp)


def _union_tags(union: Any, discriminator: str) -> str:
    if get_origin(union) not in _UNION_ORIGINS:
        return ""
    tags = [tag for m in _models_of(union) for tag in _literals(m, discriminator)]
    return ", ".join(repr(tag) for tag in tags)
