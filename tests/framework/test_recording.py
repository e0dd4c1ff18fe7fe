"""framework.recording: record a short run headless, read the .rrd back, check paths and rows."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from framework import recording_readback as rb
from framework.geometry import Pose2D
from framework.grid import GridGeometry, OccupancyGrid
from framework.objects import find_objects
from framework.recording import (
    LABEL_EMPTY,
    LABEL_OCCUPIED,
    LABEL_UNKNOWN,
    Recorder,
    footer_error,
)
from framework.recording_views import VehicleWindow

DOC = Path(__file__).resolve().parents[2] / "docs" / "recording.md"
# Exact ns stamps, the last beyond float64's integer precision in seconds.
STAMPS_NS = [0, 1_000_000_007, 1_700_000_000_123_456_789]
GEO = GridGeometry(resolution_m=0.1, width=8, height=6, origin_x_m=-0.4, origin_y_m=-0.3)
PLACEHOLDERS = {"<sensor>": "ir", "<name>": "global", "<key>": "rmse"}
STATIC_PATHS = [
    "world",
    "world/maps",
    "world/objects",
    "world/ground_truth",
    "world/vehicle/footprint",
    "world/vehicle/ir/mount",
    "world/vehicle/operator",
]


def _grid(step: int) -> OccupancyGrid:
    grid = OccupancyGrid(GEO)
    grid.log_odds[2, 3] = 2.0  # cell ix=3, iy=2: P = 0.881 -> 88
    grid.log_odds[0, 0] = -2.0  # cell ix=0, iy=0: P = 0.119 -> 12
    grid.observed[:, : 2 + step] = True
    grid.observed[2, 3] = True
    return grid


def _labels() -> np.ndarray:
    labels = np.full(GEO.shape, LABEL_UNKNOWN, np.uint8)
    labels[0, 0], labels[2, 3] = LABEL_EMPTY, LABEL_OCCUPIED
    return labels


def _record(path: Path | None) -> Recorder:
    rec = Recorder("gridfuse_test", path=path, recording_id="test-run")
    rec.log_world(
        [np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])], np.eye(6, 8, dtype=bool), GEO
    )
    rec.log_sensor_mounting("ir", np.array([[0.1, 0.0], [0.0, 0.1]]), np.array([0.0, 1.57]))
    for step, stamp in enumerate(STAMPS_NS):
        rec.set_time(stamp)
        rec.set_step(step)
        rec.log_vehicle_pose(Pose2D(0.1 * step, 0.0, 0.3), footprint_m=(0.4, 0.3))
        rec.log_raw("ir", np.array([0.5, 1.0, 1.5]) + step)
        rec.log_sensor_view(
            "ir",
            np.zeros((3, 2)),
            np.array([0.0, 1.0, 2.0]),
            np.array([1.0, np.inf, 0.5]),
            np.array([True, False, True]),
        )
        rec.log_beam_windows(
            "ir", np.array([[0.05, 0.05], [0.15, 0.05]]), np.array([0.25, 0.75]), GEO.resolution_m
        )
        rec.log_vehicle_state(0.1 * step, 0.05 * step)
        if step < 2:
            rec.log_map("global", _grid(step))
            rec.log_local_map(_grid(step), Pose2D(0.0, 0.0, 0.0), VehicleWindow(0.3, 0.2, 0.1))
            rec.log_map_objects("global", find_objects(_labels(), GEO), 0.5)
        rec.log_decision("global", _labels(), GEO)
        rec.log_scalars({"rmse": 0.1 * step, "cells/observed": float(step)})
        rec.log_text("warning", f"step {step}")
    rec.send_blueprint()
    return rec


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "nested" / "dir" / "run.rrd"
    with _record(path) as rec:
        assert rec.enabled
    assert rec.write_error is None
    return path


def _documented_paths() -> list[str]:
    paths = re.findall(r"^\| `([^`]+)` \|", DOC.read_text(), flags=re.MULTILINE)
    assert len(paths) >= 15, "entity-path table not found in docs/recording.md"
    out = []
    for p in paths:
        for placeholder, value in PLACEHOLDERS.items():
            p = p.replace(placeholder, value)
        out.append("/" + p)
    return out


def _column(path: Path, entity: str, component: str) -> list:
    values = []
    for chunk in rb.entity_chunks(path, entity):
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            values.extend(batch.column(component).to_pylist())
    return values


def test_every_documented_entity_path_is_recorded(rrd: Path) -> None:
    recorded = rb.entity_paths(rrd)
    missing = [p for p in _documented_paths() if p not in recorded]
    assert not missing
    assert "/metrics/cells/observed" in recorded


def test_one_row_per_call(rrd: Path) -> None:
    assert rb.read_entity_rows(rrd, "world/maps/global", "GridMap:data") == 2
    assert rb.read_entity_rows(rrd, "world/maps/global") == 2
    assert rb.read_entity_rows(rrd, "/world/maps/global/probability", "Image:buffer") == 2
    assert rb.read_entity_rows(rrd, "world/maps/global/decision", "SegmentationImage:buffer") == 3
    assert rb.read_entity_rows(rrd, "raw/ir", "Scalars:scalars") == 3
    assert rb.read_entity_rows(rrd, "raw/ir", static=True) == 1  # series names
    assert rb.read_entity_rows(rrd, "world/sensors/ir/beams") == 3
    assert rb.read_entity_rows(rrd, "metrics/rmse") == 3
    assert rb.read_entity_rows(rrd, "log/events") == 3
    assert rb.read_entity_rows(rrd, "world/no/such/entity") == 0


def test_static_entities_are_static_and_the_rest_is_not(rrd: Path) -> None:
    for entity in STATIC_PATHS:
        assert rb.is_static(rrd, entity), entity
    temporal = {
        "world/vehicle": 3,
        "world/maps/global": 2,
        "world/sensors/ir/hits": 3,
        "world/maps/global/objects": 2,
        "world/maps/global/wireframes": 2,
        "vehicle/speed_m_s": 3,
        "vehicle/steering_deg": 3,
    }
    for entity, rows in temporal.items():
        assert not rb.is_static(rrd, entity), entity
        assert rb.read_entity_rows(rrd, entity, static=False) == rows, entity
    assert not rb.is_static(rrd, "raw/ir")  # static series names, temporal values


def test_sim_time_carries_the_exact_ns_stamps(rrd: Path) -> None:
    assert rb.timeline_values(rrd, "world/vehicle") == STAMPS_NS
    assert rb.timeline_values(rrd, "world/maps/global") == STAMPS_NS[:2]
    assert rb.timeline_values(rrd, "metrics/rmse", "step") == [0, 1, 2]
    assert rb.timeline_values(rrd, "world/objects") == []  # static: no time


def test_gridmap_rows_are_flipped_and_images_are_not(rrd: Path) -> None:
    h, w = GEO.shape
    first = np.array(_column(rrd, "world/maps/global", "GridMap:data")[0][0], np.uint8)
    gridmap = first.reshape(h, w)[::-1]  # back to [iy, ix]
    assert gridmap[2, 3] == 88 and gridmap[0, 0] == 12
    assert gridmap[0, 1] == 50 and gridmap[0, 2] == 255  # observed prior; never observed
    buf = _column(rrd, "world/maps/global/probability", "Image:buffer")[0][0]
    grey = np.array(buf, np.uint8).reshape(h, w)
    assert grey[2, 3] == round(255 * (1 - 0.8808)) and grey[0, 2] == 128
    assert _column(rrd, "world/maps/global", "GridMap:translation")[0][0] == pytest.approx(
        [-0.4, -0.3, 0.0]
    )
    t = _column(rrd, "world/maps/global/probability", "Transform3D:translation")[0][0]
    s = _column(rrd, "world/maps/global/probability", "Transform3D:scale")[0][0]
    assert t == pytest.approx([-0.4, -0.3, 0.0]) and s == pytest.approx([0.1, 0.1, 1.0])
    assert _column(rrd, "world", "Transform3D:scale")[0][0] == pytest.approx([1, -1, 1])


def test_beams_hits_and_window_masses(rrd: Path) -> None:
    strips = _column(rrd, "world/sensors/ir/beams", "LineStrips2D:strips")[0]
    assert len(strips) == 2  # the infinite range is not drawn
    hits = _column(rrd, "world/sensors/ir/hits", "Points2D:positions")[0]
    expected = [[1.0, 0.0], [0.5 * np.cos(2.0), 0.5 * np.sin(2.0)]]
    np.testing.assert_allclose(hits, expected, atol=1e-6)
    assert _column(rrd, "world/sensors/ir/pdf", "mass")[0] == pytest.approx([0.25, 0.75])
    radii = _column(rrd, "world/sensors/ir/pdf", "Points2D:radii")[0]
    assert radii == pytest.approx([0.045])
    # colours packed 0xRRGGBBAA: valid beams orange; the heaviest window cell viridis yellow
    assert _column(rrd, "world/sensors/ir/beams", "LineStrips2D:colors")[0] == [0xFF9600FF] * 2
    assert _column(rrd, "world/sensors/ir/pdf", "Points2D:colors")[0][1] == 0xFDE725FF


def test_file_has_its_blueprint_and_recording_id(rrd: Path) -> None:
    reader = RrdReader(rrd)
    assert [r.recording_id for r in reader.recordings()] == ["test-run"]
    assert len(reader.blueprints()) == 1
    assert footer_error(rrd) is None


def test_rerun_cli_verifies_the_file(rrd: Path) -> None:
    cli = Path(sys.executable).with_name("rerun")  # rerun-sdk installs it beside python
    assert cli.exists(), cli
    env = {**os.environ, "RERUN_ANALYTICS": "disabled"}
    done = subprocess.run(
        [str(cli), "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_disabled_recorder_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    rec = _record(None)
    rec.close()
    rec.close()
    assert not rec.enabled and rec.write_error is None
    assert list(tmp_path.iterdir()) == []


def test_close_is_idempotent_and_later_calls_are_no_ops(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    rec = Recorder("gridfuse_test", path=path)
    rec.set_time(1)
    rec.log_scalars({"a": 1.0})
    rec.close()
    size = path.stat().st_size
    rec.close()
    rec.log_scalars({"a": 2.0})
    assert path.stat().st_size == size
    assert rb.read_entity_rows(path, "metrics/a") == 1


def test_unusable_paths_raise_oserror_naming_the_path(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    with pytest.raises(OSError, match="a_file"):
        Recorder("gridfuse_test", path=blocker / "sub" / "run.rrd")
    with pytest.raises(OSError, match=re.escape(str(tmp_path))):
        Recorder("gridfuse_test", path=tmp_path)  # a directory, not a file


def test_truncated_file_is_reported(rrd: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])
    message = footer_error(cut)
    assert message is not None and "cut.rrd" in message
    assert "cannot be read" in (footer_error(tmp_path / "missing.rrd") or "")


def test_bad_names_and_shapes_are_refused(tmp_path: Path) -> None:
    with Recorder("gridfuse_test", path=tmp_path / "run.rrd") as rec:
        with pytest.raises(ValueError, match="entity path"):
            rec.log_raw("ir/3", np.zeros(2))
        with pytest.raises(ValueError, match="shape"):
            rec.log_decision("global", np.zeros((2, 2), np.uint8), GEO)
        with pytest.raises(ValueError, match="geometry"):
            rec.log_world([], np.zeros(GEO.shape), None)


def test_no_objects_log_empty_columns(rrd: Path) -> None:
    # one occupied cell (0.01 m2) is below find_objects' minimum area: no objects, and the
    # columns are logged empty (not left out, which would keep the last objects' values)
    assert _column(rrd, "world/maps/global/objects", "centre_x_m") == [[], []]
    assert _column(rrd, "world/maps/global/wireframes", "LineStrips3D:strips") == [[], []]
