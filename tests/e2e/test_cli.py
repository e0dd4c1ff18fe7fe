"""The ``gridfuse`` command line on good and bad pipeline files."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from framework.cli import main
from tests.conftest import PIPELINES

GOOD = (PIPELINES / "cylinder.yaml").read_text()


def bad_copy(tmp_path: Path, old: str, new: str) -> tuple[Path, str]:
    """The cylinder pipeline with one edit, beside a copy of its world; returns (path, text)."""
    assert old in GOOD, old
    text = GOOD.replace(old, new, 1)
    (tmp_path / "worlds").mkdir(exist_ok=True)
    shutil.copy(PIPELINES / "worlds" / "cylinder.yaml", tmp_path / "worlds" / "cylinder.yaml")
    path = tmp_path / "cylinder.yaml"
    path.write_text(text)
    return path, text


def position_of(text: str, needle: str) -> tuple[int, int]:
    """1-based line and column of the first occurrence of ``needle``."""
    idx = text.index(needle)
    line = text.count("\n", 0, idx) + 1
    col = idx - (text.rfind("\n", 0, idx) + 1) + 1
    return line, col


CASES = {
    "misspelled key": (
        "angle_step_deg: 5.0",
        "angle_stp_deg: 5.0",
        "angle_stp_deg",
        "sensors.1.angle_stp_deg",
        "unknown key",
    ),
    "wrong type": (
        "period_s: 0.01             # 72",
        "period_s: fast               # 72",
        "fast",
        "sensors.1.period_s",
        "number",
    ),
    "unknown kind": (
        "kind: ir_rotary",
        "kind: ir_rotry",
        "ir_rotry",
        "sensors.1.kind",
        "valid kinds",
    ),
    "duplicate key": (
        "  rule: bayes",
        "  rule: bayes\n  rule: thesis",
        "rule: thesis",
        "fusion.rule",
        "duplicate key",
    ),
    "NaN": (
        "noise_sigma_m: 0.0",
        "noise_sigma_m: .nan",
        ".nan",
        "sensors.1.noise_sigma_m",
        "finite",
    ),
    # a period that rounds to 0 ns polled one stamp for ever; 1e300 s overflowed to inf ns
    "period too short": (
        "period_s: 0.01             # 72",
        "period_s: 1.0e-12             # 72",
        "1.0e-12",
        "sensors.1.period_s",
        "must lie in [1e-06, 1e+09] s",
    ),
    "time too long": (
        "duration_s: 7.2",
        "duration_s: 1.0e+300",
        "1.0e+300",
        "run.duration_s",
        "less than or equal to 1000000000",
    ),
    # a time the run never reaches was ignored without a word
    "snapshot after the end": (
        "at_s: 7.2",
        "at_s: 72.0",
        "72.0",
        "report.radial_profile.snapshots.1.at_s",
        "after the run's end (7.2 s): the snapshot would never be taken",
    ),
    "first sample after the end": (
        "period_s: 0.01             # 72",
        "period_s: 0.01\n    phase_s: 8.0             # 72",
        "8.0",
        "sensors.1.phase_s",
        "sensor 'ir' would never be polled",
    ),
    "python tag": (
        "seed: 0",
        "seed: !!python/object/apply:os.system ['true']",
        "!!python",
        "",
        "not allowed",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_configs_give_file_line_col_and_fail(case, tmp_path, capsys):
    old, new, needle, dotted, message = CASES[case]
    path, text = bad_copy(tmp_path, old, new)
    line, col = position_of(text, needle)
    assert main(["validate", str(path)]) != 0
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:{line}:{col}: "), err
    if dotted:
        assert f": {dotted}: " in err, err
    assert message in err, err


def test_yaml_syntax_error_has_a_position(tmp_path, capsys):
    path, text = bad_copy(tmp_path, "  prior: 0.5", "  prior: [0.5")
    assert main(["validate", str(path)]) != 0
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:"), err
    line = int(err.split(":")[1])
    assert line >= position_of(text, "prior: [0.5")[0]


def test_run_refuses_a_bad_config_without_running(tmp_path, capsys):
    path, _ = bad_copy(tmp_path, "kind: ir_rotary", "kind: ir_rotry")
    assert main(["run", str(path), "--rrd", str(tmp_path / "x.rrd")]) != 0
    assert not (tmp_path / "x.rrd").exists()


def test_validate_accepts_the_shipped_pipelines(capsys):
    for path in sorted(PIPELINES.glob("*.yaml")):
        assert main(["validate", str(path)]) == 0, path
    assert "ok" in capsys.readouterr().out


def test_plugins_lists_kinds(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "ir_pentax" in out and "ir_rotary" in out and "global_grid" in out


def test_run_writes_json_png_and_recording(tmp_path, capsys):
    rrd, js, png = tmp_path / "c.rrd", tmp_path / "s.json", tmp_path / "png"
    assert (
        main(
            [
                "run",
                str(PIPELINES / "cylinder.yaml"),
                "--rrd",
                str(rrd),
                "--json",
                str(js),
                "--png",
                str(png),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "radial occupancy profile" in out and "10 turns" in out
    # the start-up breakdown issue 7 asks for (bench_cli reads it)
    start = re.search(r"start-up +imports and plugins ([\d.]+) s, config and assembly "
                      r"([\d.]+) s, kernels ([\d.]+) s", out)  # fmt: skip
    assert start is not None
    imports, assembly, kernels = (float(v) for v in start.groups())
    # kernels already loaded by an earlier test of this process may print 0.000
    assert imports > 0 and assembly > 0 and kernels >= 0
    data = json.loads(js.read_text())
    for key in ("observations", "drops", "wall_s", "sim_s", "realtime_factor", "metrics"):
        assert key in data
    snaps = data["metrics"]["radial_profile"]["snapshots"]
    assert {"2 turns", "10 turns"} <= set(snaps)
    assert rrd.stat().st_size > 0
    assert {p.name for p in png.iterdir()} == {"cylinder_probability.png", "cylinder_decision.png"}


def test_a_bad_world_file_is_a_located_error_not_a_traceback(tmp_path, capsys):
    path, _ = bad_copy(tmp_path, "kind: ir_rotary", "kind: ir_rotary")
    world = tmp_path / "worlds" / "cylinder.yaml"
    text = world.read_text().replace("radius_m: 1.0", "radius_m: -1.0")
    world.write_text(text)
    assert main(["run", str(path), "--no-record"]) == 2
    err = capsys.readouterr().err
    line, col = position_of(text, "-1.0")
    assert f"world: {world}:{line}:{col}: obstacles.0.radius_m: " in err, err
    world.unlink()
    assert main(["run", str(path), "--no-record"]) == 2
    assert "world: " in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--json", "--png"])
def test_an_output_path_that_cannot_be_written_is_refused_before_the_run(flag, tmp_path, capsys):
    # a --json folder or a --png file used to fail with a traceback after the whole run
    target = tmp_path / "taken"
    if flag == "--json":
        target.mkdir()
    else:
        target.write_text("a file")
    rrd = tmp_path / "c.rrd"
    argv = ["run", str(PIPELINES / "cylinder.yaml"), "--rrd", str(rrd), flag, str(target)]
    assert main(argv) == 2
    assert f"gridfuse run: {flag} {target}: " in capsys.readouterr().err
    assert not rrd.exists()  # nothing ran


@pytest.mark.parametrize(
    "old, new, needle, dotted",
    [
        ("    camera: cam\n", "    camera: camm\n", "camm", "camera"),
        (
            "{name: odo, kind: odometry, start: true_pose}",
            "{name: odo, kind: odometry, start: true_pose, wheel_source: wheell}",
            "wheell",
            "wheel_source",
        ),  # fmt: skip
    ],
)
def test_a_field_naming_a_sensor_the_pipeline_lacks_is_a_located_error(
    old, new, needle, dotted, tmp_path, capsys
):
    # a misspelt name used to run to the end with that sensor (or the odometry) idle
    text = (PIPELINES / "room_vision.yaml").read_text()
    assert old in text
    text = text.replace(old, new, 1)
    path = tmp_path / "room_vision.yaml"
    path.write_text(text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    line, col = position_of(text, needle)
    assert err.startswith(f"{path}:{line}:{col}: sensors."), err
    assert f".{dotted}: no sensor named {needle!r}; the pipeline's sensors: " in err, err


def test_times_past_the_end_are_judged_in_the_runners_nanoseconds():
    # a phase a tenth of a ns before the end rounds onto it (never polled); a snapshot a
    # tenth of a ns after it rounds onto it too (taken as the run closes)
    from types import SimpleNamespace as NS

    from framework.config.pipeline import times_past_the_end

    profile = NS(snapshots=[NS(at_s=0.3000000001)])
    cfg = NS(run=NS(duration_s=0.3), report=NS(radial_profile=profile),
             sensors=[NS(name="s", period_s=0.1, phase_s=0.2999999999)])  # fmt: skip
    assert [loc for loc, _ in times_past_the_end(cfg)] == [("sensors", 0, "phase_s")]  # type: ignore[arg-type]
