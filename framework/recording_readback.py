"""Read a finished gridfuse .rrd back (tests, end-to-end checks): rows, paths, times.

Built on ``rerun.chunk.RrdReader`` (rerun-sdk 0.41). The file must be complete (the
``Recorder`` closed): without its footer ``RrdReader.store()`` refuses it. Entity paths may be
given with or without the leading ``/``; component names are ``Archetype:field`` as stored in
the chunks, e.g. ``GridMap:data`` or ``Image:buffer``; ``AnyValues`` columns are bare names
(``mass``). :func:`component_rows` and :func:`static_value` read values back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from rerun.chunk import Chunk, RrdReader

_FOOTER_MAGIC = b"RRF2FOOT"  # rerun 0.41 ends a complete .rrd with this footer tag


def _entity(entity: str) -> str:
    return "/" + entity.strip("/")


def entity_chunks(path: str | Path, entity: str) -> list[Chunk]:
    """All chunks of exactly ``entity`` (not its children) in the first recording."""
    return RrdReader(path).stream().filter(content=_entity(entity)).to_chunks()


def read_entity_rows(
    path: str | Path, entity: str, component: str | None = None, *, static: bool | None = None
) -> int:
    """Rows logged to ``entity`` (one per ``log`` call), static and temporal together.

    With ``component`` (e.g. ``"GridMap:data"``) only rows where that component is set count;
    ``static=True`` / ``False`` counts only static / temporal rows.
    """
    total = 0
    for chunk in entity_chunks(path, entity):
        if static is not None and chunk.is_static != static:
            continue
        if component is None:
            total += chunk.num_rows
            continue
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            column = batch.column(component)
            total += len(column) - column.null_count
    return total


def entity_paths(path: str | Path) -> set[str]:
    """Every entity path in the first recording, with the leading ``/``."""
    return set(RrdReader(path).store().schema().entity_paths())


def is_static(path: str | Path, entity: str) -> bool:
    """True if ``entity`` has data and all of it was logged static."""
    chunks = entity_chunks(path, entity)
    return bool(chunks) and all(c.is_static for c in chunks)


def timeline_values(path: str | Path, entity: str, timeline: str = "sim_time") -> list[int]:
    """Sorted values of ``timeline`` on ``entity``'s rows (nanoseconds for ``sim_time``)."""
    values: list[int] = []
    for chunk in entity_chunks(path, entity):
        batch = chunk.to_record_batch()
        if timeline in batch.schema.names:
            column = batch.column(timeline)
            if pa.types.is_duration(column.type) or pa.types.is_timestamp(column.type):
                column = column.cast(pa.int64())
            values.extend(int(v) for v in column.to_pylist() if v is not None)
    return sorted(values)


def component_rows(
    path: str | Path, entity: str, component: str, timeline: str = "sim_time"
) -> list[tuple[int | None, Any]]:
    """``(time, value)`` of every temporal row of ``entity`` where ``component`` is set,
    sorted by ``timeline`` (ns for ``sim_time``; rows without it first, ``None``); a value
    is the row's list of instances, e.g. one ``[x, y, z]`` per translation."""
    rows: list[tuple[int | None, Any]] = []
    for chunk in entity_chunks(path, entity):
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        values = batch.column(component).to_pylist()
        times: list[int | None] = [None] * len(values)
        if timeline in batch.schema.names:
            column = batch.column(timeline)
            if pa.types.is_duration(column.type) or pa.types.is_timestamp(column.type):
                column = column.cast(pa.int64())
            times = column.to_pylist()
        rows.extend((t, v) for t, v in zip(times, values, strict=True) if v is not None)
    return sorted(rows, key=lambda r: (r[0] is not None, r[0] or 0))


def static_value(path: str | Path, entity: str, component: str) -> Any:
    """The static value of ``entity``'s ``component`` (its list of instances), or None."""
    for chunk in entity_chunks(path, entity):
        batch = chunk.to_record_batch()
        if chunk.is_static and component in batch.schema.names:
            values = [v for v in batch.column(component).to_pylist() if v is not None]
            if values:
                return values[-1]
    return None


def footer_error(path: Path) -> str | None:
    """A message naming ``path`` if the file is missing, empty or lacks rerun's footer."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            f.seek(max(0, size - 64))
            tail = f.read()
    except OSError as e:
        return f"recording {path} cannot be read back: {e}"
    if _FOOTER_MAGIC not in tail:
        return f"recording {path} is incomplete ({size} bytes, no footer): was the disk full?"
    return None
