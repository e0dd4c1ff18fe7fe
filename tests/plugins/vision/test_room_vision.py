"""The vision sensors in a pipeline: the recording holds the camera image, its pinhole and
pose, and the vision ranges; drops are counted; IR + vision against IR alone."""

from __future__ import annotations

from pathlib import Path

import yaml

from framework.assembly import assemble
from framework.compare import compare_pipelines
from framework.config.pipeline import load_pipeline
from framework.recording import Recorder
from framework.recording_readback import component_rows, entity_paths, static_value
from framework.runner import run_pipeline
from tests.conftest import PIPELINES


def _short(tmp_path: Path, name: str, duration_s: float) -> Path:
    data = yaml.safe_load((PIPELINES / f"{name}.yaml").read_text())
    data["world"] = str(PIPELINES / data["world"])
    data["run"]["duration_s"] = duration_s
    data["name"] = f"{data['name']}_short"
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_recording_holds_image_pinhole_pose_and_ranges(plugins, tmp_path) -> None:
    path = _short(tmp_path, "room_vision", 3.0)
    asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
    rrd = tmp_path / "run.rrd"
    rec = Recorder("test", path=rrd)
    try:
        summary = run_pipeline(asm, rec, progress=None)
    finally:
        rec.close()
    assert rec.write_error is None
    paths = entity_paths(rrd)
    assert {"/world/cameras/vision", "/world/cameras/vision/image"} <= paths
    images = component_rows(rrd, "world/cameras/vision/image", "Image:buffer")
    assert [t for t, _ in images] == [0, 1_000_000_000, 2_000_000_000]  # one per frame
    assert len(images[0][1][0]) == 640 * 480
    k = static_value(rrd, "world/cameras/vision/image", "Pinhole:image_from_camera")
    assert k is not None and abs(k[0][0] - 500.0) < 1e-6
    poses = component_rows(rrd, "world/cameras/vision", "Transform3D:translation")
    assert [t for t, _ in poses] == [0, 1_000_000_000, 2_000_000_000]
    x0 = component_rows(rrd, "world/cameras/vision", "vehicle_x_m")
    assert abs(x0[0][1][0] - 12.5) < 1e-9  # room.yaml's start pose
    assert abs(poses[0][1][0][0] - (12.5 - 0.05)) < 1e-5  # camera 5 cm behind the origin
    hits = component_rows(rrd, "world/sensors/vision/hits", "Points2D:positions")
    assert len(hits) == 3 and all(len(v) > 10 for _, v in hits)
    by_reason = summary.as_dict()["drops"]["by_source"]["vision"]
    assert set(by_reason) <= {"short_segment", "thick", "local_bump", "no_light_plane",
                              "ambiguous_plane", "floor", "beyond_max_range",
                              "duplicate_in_column"}  # fmt: skip
    assert by_reason.get("short_segment", 0) > 0  # noise specks, counted
    # room_vision.yaml stitches each vantage point's snapshots (0.7 m): the three frames
    # lie 0.3 m apart, one group, made into a composite when the run closes
    comp = component_rows(rrd, "world/cameras/vision/composite", "snapshots")
    assert [(t, v[0]) for t, v in comp] == [(2_000_000_000, 3)]
    assert summary.as_dict()["sensors"]["vision"]["composites"] == 1


def test_ir_and_vision_beat_ir_alone_on_the_room(plugins, tmp_path) -> None:
    # the whole 45 s loop, as shipped (seed 0): both pipelines calibrate the wheel scale from
    # their own views (with the camera's ranges among them in room_vision.yaml)
    a, b = _short(tmp_path, "room", 45.0), _short(tmp_path, "room_vision", 45.0)
    result = compare_pipelines([a, b], plugins, confine_paths=False)
    assert result.raw_identical
    ir, both = (r.metrics for r in result.runs)
    key = "metrics.map_quality.{}".format
    print(f"\naccuracy {ir[key('accuracy_observed')]:.4f} -> {both[key('accuracy_observed')]:.4f}"
          f", cross-entropy {ir[key('cross_entropy_observed')]:.4f} -> "
          f"{both[key('cross_entropy_observed')]:.4f}")  # fmt: skip
    assert both[key("accuracy_observed")] > ir[key("accuracy_observed")]
    assert both[key("cross_entropy_observed")] < ir[key("cross_entropy_observed")]


def test_the_range_sensor_reads_its_rig_only_through_the_path_policy(tmp_path) -> None:
    from types import SimpleNamespace

    from plugins.vision.rig import RigConfig
    from plugins.vision.sensors import StructuredLightRangeConfig, StructuredLightRangeSensor

    allowed = tmp_path / "resolved" / "rig.yaml"  # where the policy sends ``rig:``
    allowed.parent.mkdir()
    allowed.write_text(yaml.safe_dump(RigConfig(min_range_m=0.4).model_dump(mode="json")))
    asked = []

    def resolve(path: str, key: str) -> Path:
        asked.append((path, key))
        return allowed

    cfg = StructuredLightRangeConfig(name="vision", kind="structured_light", camera="cam",
                                     rig="written.yaml")  # fmt: skip
    context = SimpleNamespace(resolve_path=resolve, config_dir=tmp_path, grid_resolution_m=0.1)
    sensor = StructuredLightRangeSensor(cfg, context)  # written.yaml itself does not exist
    assert asked == [("written.yaml", "rig")]
    assert sensor.triangulator.min_range_m == 0.4


def test_snapshots_are_placed_in_the_map_frame(plugins, tmp_path, monkeypatch) -> None:
    # the snapshots go where the recording draws the vehicle: the dead-reckoning pose through
    # the fusion's map_pose (with fusion.wheel_scale, the published candidate's track). A
    # map_pose that shifts every pose 1 m east shows in every snapshot's vehicle pose
    import plugins.vision.sensors as vision_sensors
    from framework.geometry import Pose2D

    snaps = []
    original = vision_sensors.log_snapshot

    def capture(stream, sensor, snap):
        snaps.append((snap, asm.vehicle.true_pose(snap.stamp_ns)))
        original(stream, sensor, snap)

    monkeypatch.setattr(vision_sensors, "log_snapshot", capture)
    path = _short(tmp_path, "room_vision", 3.0)
    asm = assemble(load_pipeline(path, plugins.registry), plugins.registry, path)
    asm.fusion.map_pose = lambda p: Pose2D(p.x + 1.0, p.y, p.theta)  # type: ignore[method-assign]
    rec = Recorder("test", path=tmp_path / "run.rrd")
    try:
        run_pipeline(asm, rec, progress=None)
    finally:
        rec.close()
    assert len(snaps) == 3
    for snap, true in snaps:
        assert abs(snap.vehicle_pose.x - 1.0 - true.x) < 0.05  # odometry + 1 m, 3 s of drift
        assert abs(snap.vehicle_pose.y - true.y) < 0.05
