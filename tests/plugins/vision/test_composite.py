"""The composite of snapshots from one vantage point (thesis fig. 3.38), built from their
known poses: rendered pillars appear at the bearings the geometry predicts, overlapping
snapshots agree where they overlap (and disagree when a pose is wrong), and the composite
is read back from the recording."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import rerun as rr

from framework.geometry import Pose2D
from framework.recording_readback import component_rows
from framework.sim.world import World, WorldConfig
from plugins.vision.composite import (
    VantageGroups,
    build_composite,
    composite_grid,
    log_composite,
    warp_snapshot,
)
from plugins.vision.render import StructuredLightRenderer
from plugins.vision.snapshots import Snapshot

VANTAGE = np.array([5.0, 5.0])
PILLAR_RANGE_M = 3.0
PILLAR_BEARINGS_DEG = (-28.0, -5.0, 20.0, 50.0, 62.0, 90.0, 105.0)  # 20, 50: in two
HEADINGS_DEG = (0.0, 40.0, 80.0)  # 65 degree camera: neighbours overlap by about 25


def _pillar_world() -> World:
    pillars = [
        {"kind": "circle", "radius_m": 0.05,
         "center_m": tuple(VANTAGE + PILLAR_RANGE_M * np.array([math.cos(b), math.sin(b)]))}
        for b in np.radians(PILLAR_BEARINGS_DEG)
    ]  # fmt: skip
    cfg = WorldConfig(name="pillars", bounds_m=(0.0, 0.0, 10.0, 10.0), obstacles=pillars)
    return World.from_config(cfg)


def _snapshots(rig, headings_deg=HEADINGS_DEG, turn_about_camera=True) -> list[Snapshot]:
    """The vehicle turning on the spot: about the camera's centre (kept at the vantage)
    or about the vehicle's origin (the camera then moves on a 5 cm circle)."""
    cam, proj = rig
    ren = StructuredLightRenderer(_pillar_world(), cam, proj)
    rng = np.random.default_rng(38)
    mount = np.array(cam.mount.position_m[:2])
    snaps = []
    for k, h in enumerate(np.radians(headings_deg)):
        rot = np.array([[math.cos(h), -math.sin(h)], [math.sin(h), math.cos(h)]])
        xy = VANTAGE - rot @ mount if turn_about_camera else VANTAGE
        pose = Pose2D(float(xy[0]), float(xy[1]), float(h))
        snaps.append(Snapshot(k * 1_000_000_000, ren.render(pose, rng), cam, pose))
    return snaps


@pytest.fixture(scope="module")
def snapshots(rig) -> list[Snapshot]:
    return _snapshots(rig)


def _pillar_columns(comp, rows=slice(170, 225)) -> np.ndarray:
    """Centroid column of each pillar in the composite, searched +-15 px about where the
    geometry puts it, over rows above the horizon (pillar on a black background)."""
    band = comp.image[rows].astype(np.float64).mean(axis=0)
    found = []
    for col in comp.column_of(np.radians(PILLAR_BEARINGS_DEG)):
        j = np.arange(max(0, int(col) - 15), min(len(band), int(col) + 16))
        w = np.maximum(band[j] - 5.0, 0.0)
        found.append(np.sum(w * j) / np.sum(w) if w.sum() > 0 else np.nan)
    return np.array(found)


def test_pillars_appear_at_the_bearings_the_geometry_predicts(snapshots) -> None:
    comp = build_composite(snapshots, surface_range_m=PILLAR_RANGE_M)
    span = math.degrees(comp.bearing_left_rad - comp.bearing_right_rad)
    assert 140 < span < 150  # 80 degrees of turn + one 65 degree field of view
    assert comp.coverage.max() == 2 and (comp.coverage == 0).mean() < 0.1
    predicted = comp.column_of(np.radians(PILLAR_BEARINGS_DEG))
    err = _pillar_columns(comp) - predicted
    print(
        f"\ncomposite {comp.image.shape}, span {span:.1f} deg; pillar column errors {err.round(2)}"
    )
    assert np.all(np.abs(err) < 0.5)  # pixels; 1 px = 0.11 degree


def test_overlapping_snapshots_agree_where_they_overlap(snapshots) -> None:
    grid = composite_grid(snapshots, surface_range_m=PILLAR_RANGE_M)
    layers = [warp_snapshot(grid, s) for s in snapshots]

    def disagreement(a, b) -> tuple[float, float]:
        """Mean |difference| over the overlap, and over its edges (a horizontal step of more
        than 8 grey levels in ``a``: pillar sides, stripe ends), where a misfit shows."""
        both = a[1] & b[1]
        assert both.sum() > 50_000  # they do overlap (about 100,000 pixels)
        diff = np.abs(a[0] - b[0])
        edge = both & (np.abs(np.diff(a[0], axis=1, append=0.0)) > 8.0)
        assert edge.sum() > 200
        return float(diff[both].mean()), float(diff[edge].mean())

    good = [disagreement(layers[i], layers[i + 1]) for i in range(len(layers) - 1)]
    wrong = snapshots[1]
    off = Snapshot(wrong.stamp_ns, wrong.image, wrong.camera,
                   Pose2D(wrong.vehicle_pose.x, wrong.vehicle_pose.y,
                          wrong.vehicle_pose.theta + math.radians(1.0)))  # fmt: skip
    bad = disagreement(layers[0], warp_snapshot(grid, off))
    print(f"\nmean |difference| (all, edges) in overlaps: {np.round(good, 2).tolist()} grey "
          f"levels; second pose off by 1 degree: {np.round(bad, 2).tolist()}")  # fmt: skip
    assert max(g[0] for g in good) < 2.0  # read noise of 2 grey levels, bilinear resampling
    assert max(g[1] for g in good) < 6.0
    assert bad[1] > 3 * max(g[1] for g in good)
    predicted = grid.column_of(np.radians(PILLAR_BEARINGS_DEG))
    for k, layer in enumerate(layers):  # each snapshot alone puts its pillars where predicted
        err = _pillar_columns(_layer_composite(grid, layer)) - predicted
        seen = np.isfinite(err)
        assert seen.sum() >= 3 and np.all(np.abs(err[seen]) < 0.4), (k, err)
    # the renderer's bearings are quantised to 0.03 degree (0.26 px): 0.3 px per snapshot


def _layer_composite(grid, layer):
    values, _ = layer
    return dataclasses.replace(grid, image=np.clip(np.rint(values), 0, 255).astype(np.uint8))


def test_turning_about_the_vehicle_origin_leaves_the_pillars_within_parallax(rig) -> None:
    snaps = _snapshots(rig, turn_about_camera=False)  # camera moves on a 5 cm circle
    comp = build_composite(snaps, surface_range_m=PILLAR_RANGE_M, vantage_m=np.r_[VANTAGE, 0.45])
    err = _pillar_columns(comp) - comp.column_of(np.radians(PILLAR_BEARINGS_DEG))
    assert np.all(np.abs(err) < 0.5)  # the surface is at the pillars' range: no parallax


def test_the_logged_composite_reads_back_from_the_recording(snapshots, tmp_path) -> None:
    comp = build_composite(snapshots, surface_range_m=PILLAR_RANGE_M)
    rrd = tmp_path / "composite.rrd"
    stream = rr.RecordingStream("gridfuse_test_composite", recording_id="composite")
    stream.save(rrd)
    log_composite(stream, "vision", comp)
    stream.disconnect()
    images = component_rows(rrd, "world/cameras/vision/composite", "Image:buffer")
    assert [t for t, _ in images] == [2_000_000_000]  # at the last snapshot's stamp
    h, w = comp.image.shape
    back = np.asarray(images[0][1][0], np.uint8).reshape(h, w)
    np.testing.assert_array_equal(back, comp.image)
    fmt = component_rows(rrd, "world/cameras/vision/composite", "Image:format")
    assert fmt[0][1][0]["width"] == w and fmt[0][1][0]["height"] == h
    names = ("vantage_x_m", "bearing_left_rad", "bearing_right_rad", "snapshots")
    read = {k: component_rows(rrd, "world/cameras/vision/composite", k)[0][1][0] for k in names}
    assert read["snapshots"] == 3
    assert abs(read["vantage_x_m"] - VANTAGE[0]) < 1e-9
    assert abs(read["bearing_left_rad"] - comp.bearing_left_rad) < 1e-12
    assert abs(read["bearing_right_rad"] - comp.bearing_right_rad) < 1e-12


def test_snapshots_are_grouped_by_vantage_point(rig) -> None:
    cam, _ = rig
    image = np.zeros(cam.intrinsics.shape, np.uint8)

    def snap(x: float) -> Snapshot:
        return Snapshot(int(x * 1e9), image, cam, Pose2D(x, 0.0, 0.0))

    groups = VantageGroups(radius_m=0.5, min_snapshots=2, max_snapshots=3)
    done = [groups.add(snap(x)) for x in (0.0, 0.2, 0.4, 0.6, 2.0, 2.1, 2.2, 2.3, 2.4)]
    made = [[s.vehicle_pose.x for s in g] for g in done if g is not None]
    # 0.6 leaves the first group's radius; 2.0 ends a group of one (too small); 2.3 a full one
    assert made == [[0.0, 0.2, 0.4], [2.0, 2.1, 2.2]]
    assert [s.vehicle_pose.x for s in groups.flush()] == [2.3, 2.4]
    assert groups.flush() is None
    with pytest.raises(ValueError):
        VantageGroups(radius_m=0.5, min_snapshots=3, max_snapshots=2)


def test_a_composite_config_needs_min_at_most_max() -> None:
    from pydantic import ValidationError

    from plugins.vision.sensors import CompositeConfig

    assert CompositeConfig(min_snapshots=3, max_snapshots=3).max_snapshots == 3
    with pytest.raises(ValidationError, match="min_snapshots .5. is more than max_snapshots"):
        CompositeConfig(min_snapshots=5, max_snapshots=3)
