"""The room pipeline made to run for an hour of simulated time (IR backend ``sim``), for the
tests and the benchmark that stop or kill a run part-way (signals, checkpoint parts)."""

from __future__ import annotations

from pathlib import Path

import yaml

PIPELINES = Path(__file__).resolve().parents[1] / "pipelines"


def long_room(folder: Path, checkpoint_s: float | None = None) -> Path:
    """Write ``long_room.yaml`` into ``folder`` (world path absolute) and return its path;
    ``checkpoint_s`` sets ``recording.checkpoint_every_s`` (default: the pipeline's)."""
    doc = yaml.safe_load((PIPELINES / "room.yaml").read_text())
    doc["world"] = str(PIPELINES / "worlds" / "room.yaml")
    doc["run"]["duration_s"] = 3600.0  # far longer than anything waits
    doc["sensors"][3]["backend"] = "sim"
    if checkpoint_s is not None:
        doc["recording"]["checkpoint_every_s"] = checkpoint_s
    path = Path(folder) / "long_room.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path
