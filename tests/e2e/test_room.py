"""The room experiment (issue 5, thesis 3.4.6): both fusion strategies on the same data, the
pose-uncertainty blur under raised drift, and the room's objects found in the decided map.

Each test runs ``pipelines/room.yaml``, ``room_thesis.yaml`` or ``room_opinion_pool.yaml``
with a few keys changed (written to a temporary file; the world path is made absolute),
seeded, without a recording.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from framework.assembly import assemble
from framework.compare import RawTapRunner
from framework.config.pipeline import load_pipeline
from framework.map_quality import assembly_map_quality
from framework.objects import find_objects
from framework.recording import Recorder
from framework.sim.world import WorldConfig
from tests.conftest import PIPELINES

ROOM = PIPELINES / "room.yaml"
ROOM_THESIS = PIPELINES / "room_thesis.yaml"
ROOM_POOL = PIPELINES / "room_opinion_pool.yaml"
WIDE_CLAMP = [1e-300, 1.0 - 1e-15]  # log-odds -690.8 / +34.5: never reached in these runs


def _set(doc: dict[str, Any], key: str, value: Any) -> None:
    cur: Any = doc
    parts = key.split(".")
    for p in parts[:-1]:
        cur = cur[int(p)] if p.isdigit() else cur.setdefault(p, {})
    last = parts[-1]
    if last.isdigit():
        cur[int(last)] = value
    else:
        cur[last] = value


def _variant(tmp: Path, base: Path, name: str, **changes: Any) -> Path:
    """``base`` with dotted keys changed (``sensors.3.backend`` -> ``sensors[3].backend``)."""
    doc = yaml.safe_load(base.read_text())
    doc["world"] = str((base.parent / doc["world"]).resolve())
    doc["name"] = name
    for key, value in changes.items():
        _set(doc, key.replace("__", "."), value)
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _run(path: Path, plugins) -> RawTapRunner:
    config = load_pipeline(path, plugins.registry)
    runner = RawTapRunner(assemble(config, plugins.registry, path), Recorder("t", path=None), None)
    runner.run()
    return runner


def _same_raw_data(a: RawTapRunner, b: RawTapRunner) -> None:
    assert set(a.raw_streams) == set(b.raw_streams)
    for source, stream in a.raw_streams.items():
        assert len(stream) > 0
        assert stream.digest == b.raw_streams[source].digest, source


def _pair(tmp: Path, plugins, clamp: list[float] | None) -> tuple[RawTapRunner, RawTapRunner]:
    common: dict[str, Any] = {"run__duration_s": 20.0, "sensors__3__backend": "sim"}
    if clamp is not None:
        # unclamped: a model that is never certain (the near Pentax segment is, p = 1 goes
        # straight to a clamp) and a short run, so that no cell reaches a clamp
        common["grid__clamp"] = clamp
        common["run__duration_s"] = 8.0
        common["sensors__3__model"] = {"kind": "histogram", "masses": [0.25, 0.5, 0.25]}
    gg = _run(_variant(tmp, ROOM_THESIS, "room_gg", **common), plugins)
    op = _run(
        _variant(
            tmp,
            ROOM_POOL,
            "room_op",
            fusion__registration="none",
            fusion__weights={},
            fusion__sensing_position={"every_s": 1.0, "every_m": None, "on_stop": True},
            **common,
        ),
        plugins,
    )
    _same_raw_data(gg, op)
    return gg, op


def test_opinion_pool_global_map_equals_global_grid_on_the_room(tmp_path, plugins):
    """bayes rule, unit weights, no blur, no clamping: the pool's global map is the shared
    grid's (3.3.3: the independent opinion pool is a sum of log-odds evidence)."""
    gg, op = _pair(tmp_path, plugins, WIDE_CLAMP)
    ref, got = gg.asm.fusion.global_map, op.asm.fusion.global_map
    assert op.asm.fusion.sensing_positions > 5
    lo, hi = ref.clamp_log_odds
    assert lo < ref.log_odds.min() and ref.log_odds.max() < hi  # the clamps never bind
    assert ref.log_odds.max() > 10.0 and ref.log_odds.min() < -10.0  # and evidence is strong
    assert np.array_equal(got.observed, ref.observed)
    diff = np.abs(got.log_odds - ref.log_odds)
    print(f"\nroom, unclamped: max |dL| {diff.max():.2e} over {int(ref.observed.sum())} cells")
    assert diff.max() < 1e-3  # float32 sums taken in another order


def test_with_clamping_the_difference_on_the_room_is_measured(tmp_path, plugins):
    """With the default clamps (P 0.001..0.999) the pool clamps each robot view's evidence
    once per sensing position and the shared grid after every beam: they differ."""
    gg, op = _pair(tmp_path, plugins, None)
    a, b = gg.asm.fusion.global_map, op.asm.fusion.global_map
    observed = a.observed
    diff = np.abs(a.log_odds - b.log_odds)[observed]
    dp = np.abs(a.probabilities() - b.probabilities())[observed]
    la, lb = gg.asm.decision.decide(a), op.asm.decision.decide(b)
    differ = int((la != lb)[observed].sum())
    print(
        f"\nroom, clamped {a.clamp_log_odds}: {int((diff > 1e-4).sum())} of {observed.sum()} "
        f"observed cells differ, max |dL| {diff.max():.3f}, max |dP| {dp.max():.4f}, "
        f"{differ} decided labels differ"
    )
    assert diff.max() > 0.1
    assert differ < 0.05 * observed.sum()  # the decisions barely move


def test_global_registration_beats_none_when_drift_is_raised(tmp_path, plugins):
    """Wheel scale error 2 % (default 0.5 %): blurring each robot view by the global pose
    covariance (3.3.3 d) scores a lower cross-entropy against the truth than no blur."""
    drift = {
        "run__duration_s": 60.0,
        "sensors__3__backend": "sim",
        "sensors__0__slip_sigma": 0.02,  # the wheel's true scale error
        "sensors__2__slip_sigma": 0.02,  # and the odometry's declared one
    }
    scores = {}
    for reg in ("none", "global"):
        runner = _run(
            _variant(tmp_path, ROOM_POOL, f"room_{reg}", fusion__registration=reg, **drift),
            plugins,
        )
        scores[reg] = assembly_map_quality(runner.asm)
    for reg, q in scores.items():
        print(
            f"\nregistration {reg:6s}: cross-entropy (observed) {q.cross_entropy_observed:.4f}"
            f" nats, Brier {q.brier_observed:.4f}, accuracy {q.accuracy_observed:.4f}"
        )
    assert scores["global"].cross_entropy_observed < 0.8 * scores["none"].cross_entropy_observed
    assert scores["global"].brier_observed < scores["none"].brier_observed


@pytest.fixture(scope="module")
def default_room(plugins) -> RawTapRunner:
    """The room pipeline as shipped (emulator backend, odometry, threshold 0.6)."""
    return _run(ROOM, plugins)


def _map_bars(asm) -> tuple[float, float]:
    """Issue 5's two figures: accuracy of the decided observed cells and the fraction of the
    wall cells the beams reached that are decided occupied."""
    from framework.map_quality import wall_cells_reached
    from framework.sim.ground_truth import ground_truth_raster

    grid = asm.fusion.global_map
    labels = asm.decision.decide(grid)
    quality = assembly_map_quality(asm, labels)
    walls = wall_cells_reached(labels, ground_truth_raster(asm.world, asm.geometry), grid.observed)
    return quality.accuracy_observed, walls.fraction


def test_the_room_with_default_noise_meets_both_map_bars(default_room):
    # issue 5: global_grid, threshold 0.6, default noise (seed 0 draws a wheel scale error
    # of +0.81 %), the views registered by dead reckoning with the wheel scale calibrated
    accuracy, walls = _map_bars(default_room.asm)
    report = default_room.asm.fusion.calibration_report()
    print(
        f"\nroom: accuracy {accuracy:.4f}, walls {walls:.3f}, wheel scale {report['estimate']:+.4%}"
    )
    assert accuracy >= 0.95
    assert walls >= 0.80


def test_the_wheel_scale_calibration_is_what_lifts_the_room_over_the_bars(tmp_path, plugins):
    # the same pipeline with the calibration off (plain dead reckoning): seed 0's 0.81 % wheel
    # scale error smears the walls, and the map misses the walls bar (the accuracy, 0.957,
    # scrapes over its own: the far readings placing nothing, less is placed wrong)
    asm = _run(_variant(tmp_path, ROOM, "room_plain", fusion__wheel_scale=None), plugins).asm
    accuracy, walls = _map_bars(asm)
    print(f"\nroom without the calibration: accuracy {accuracy:.4f}, walls {walls:.3f}")
    assert walls < 0.80


def test_far_readings_fused_as_free_space_only_lift_the_walls(tmp_path, plugins, default_room):
    # fusion.occupied_max_range_m {ir: 2.0}: readings beyond 2 m (std 27 mm and growing,
    # Table 3.1) place no surface; without it they blur the wall faces by a cell outwards
    # and their free parts clear the walls' own cells
    limited = _map_bars(default_room.asm)
    asm = _run(
        _variant(tmp_path, ROOM, "room_all_ranges", fusion__occupied_max_range_m={}), plugins
    ).asm
    every = _map_bars(asm)
    print(f"\nroom: limit 2 m {limited}, every reading placing its surface {every}")
    assert limited[0] > every[0] + 0.005 and limited[1] > every[1] + 0.05


@pytest.fixture(scope="module")
def thesis_room(plugins) -> RawTapRunner:
    """``room_thesis.yaml`` as shipped: the thesis's whole windows, plain dead reckoning."""
    return _run(ROOM_THESIS, plugins)


def test_every_box_and_the_table_is_found_within_0_2_m(thesis_room):
    # with the thesis's windows (fig. 3.43-3.44's map): the evidence behind each face fills
    # the objects in. room.yaml's surface windows mark only the faces the route sees, and
    # the table's west and north faces are never seen: its centre there is 0.35 m east
    world = WorldConfig.model_validate(
        yaml.safe_load((PIPELINES / "worlds" / "room.yaml").read_text())
    )
    boxes = [ob for ob in world.obstacles if ob.kind == "box"]
    assert len(boxes) == 3  # the table and two boxes
    asm = thesis_room.asm
    objects = find_objects(asm.decision.decide(asm.fusion.global_map), asm.geometry)
    for box in boxes:
        dist = [math.dist(o.centre_m, box.center_m) for o in objects]
        k = int(np.argmin(dist))
        print(f"\nbox at {box.center_m}: object at {objects[k].centre_m}, {dist[k]:.3f} m off")
        assert dist[k] <= 0.2 + 1e-9  # cell centres: 0.2 m is two cells, up to rounding
        # the object is the box, not a wall it merged with
        assert max(objects[k].size_m) < max(box.size_m) + 0.5


def test_surface_windows_at_the_true_pose_meet_both_map_bars_and_the_thesis_ones_do_not(
    tmp_path, plugins
):
    # issue 5's bars (accuracy >= 0.95 of decided observed cells, >= 80 % of the reached wall
    # cells decided occupied) with the drift taken away: the surface windows meet both,
    # Appendix A's whole windows miss the accuracy (the band behind every wall)
    true_pose = {"name": "odo", "kind": "true_pose", "period_s": 0.02}
    figures = {}
    for name, base in (("surface", ROOM), ("thesis", ROOM_THESIS)):
        path = _variant(
            tmp_path, base, f"tp_{name}", sensors__2=true_pose, fusion__wheel_scale=None
        )
        figures[name] = _map_bars(_run(path, plugins).asm)
    accuracy, walls = figures["surface"]
    assert accuracy >= 0.95 and walls >= 0.80, figures
    assert figures["thesis"][0] < 0.95, figures
