"""``gridfuse compare``: pipelines side by side on identical (or, when told so, differing) raw
data, from small copies of pipelines/cylinder.yaml shortened to two turns (1.44 s)."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from framework.compare import (
    RawStream,
    compare_pipelines,
    configure,
    flatten_metrics,
    format_comparison,
    run,
)
from framework.observations import RawReading
from tests.conftest import PIPELINES

CYLINDER = (PIPELINES / "cylinder.yaml").read_text()
TURNS_2 = 144  # 1.44 s at one sample every 0.01 s


def variant(tmp_path: Path, name: str, **edits: str) -> Path:
    """The cylinder pipeline named ``name``, two turns long, with ``old=new`` line edits."""
    text = CYLINDER.replace("name: cylinder\n", f"name: {name}\n", 1)
    text = text.replace("duration_s: 7.2 ", "duration_s: 1.44", 1)
    # its 10-turn snapshot lies past this run's end: a config error
    text = text.replace('      - {label: "10 turns", at_s: 7.2}\n', "", 1)
    for old, new in edits.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    (tmp_path / "worlds").mkdir(exist_ok=True)
    shutil.copy(PIPELINES / "worlds" / "cylinder.yaml", tmp_path / "worlds" / "cylinder.yaml")
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("compare")


@pytest.fixture(scope="module")
def rules(tmp, plugins):
    a = variant(tmp, "bayes")
    b = variant(tmp, "thesis", **{"rule: bayes ": "rule: thesis "})
    return compare_pipelines([a, b], plugins)


NOISY = {"noise_sigma_m: 0.0 ": "noise_sigma_m: 0.02"}


def noisy_pair(tmp: Path) -> list[Path]:
    a = variant(tmp, "noisy0", **NOISY)
    b = variant(tmp, "noisy1", **NOISY, **{"seed: 0": "seed: 1"})
    return [a, b]


def test_two_update_rules_see_identical_raw_data(rules):
    assert [r.label for r in rules.runs] == ["bayes", "thesis"]
    assert [r.config["rule"] for r in rules.runs] == ["bayes", "thesis"]
    assert rules.raw_identical
    (ir,) = [c for c in rules.raw if c.source == "ir"]
    assert ir.equal and ir.readings == {"bayes": TURNS_2, "thesis": TURNS_2}
    a, b = (r.raw_streams["ir"] for r in rules.runs)
    assert a.digest == b.digest and a.stamps_ns == b.stamps_ns
    assert a.stamps_ns[:2] == [0, 10_000_000]


def test_table_lists_both_columns_and_the_metrics(rules):
    text = format_comparison(rules)
    lines = text.splitlines()
    assert lines[0].split() == ["metric", "bayes", "thesis"]
    rows = {line.split()[0]: line.split()[1:] for line in lines[1:] if line[:1] != " "}
    assert rows["rule"] == ["bayes", "thesis"]
    assert rows["beams"] == [str(TURNS_2), str(TURNS_2)]
    for key in ("metrics.decision.empty", "metrics.observed_cells", "wall_s", "realtime_factor"):
        assert len(rows[key]) == 2, key
    assert "raw streams: identical" in text
    assert f"  ir: equal (bayes {TURNS_2}, thesis {TURNS_2} readings)" in lines
    # lists (the radial profile's rings) and strings are not metric rows
    assert not any(k.startswith("metrics.radial_profile") for k in rules.metric_keys())


def test_different_seed_with_noise_gives_different_raw_data(tmp, plugins):
    result = compare_pipelines(noisy_pair(tmp), plugins)
    assert not result.raw_identical
    (ir,) = [c for c in result.raw if c.source == "ir"]
    # every reading is noisy, the first one already differs
    assert ir.reference == "noisy0" and ir.differences == {"noisy1": 0}
    assert "  ir: DIFFERENT (noisy0 144, noisy1 144 readings): noisy1 from reading 0 vs noisy0" in (
        format_comparison(result).splitlines()
    )
    # the same seed for both makes them equal again
    same = compare_pipelines(noisy_pair(tmp), plugins, seed_override=7)
    assert same.raw_identical and [r.config["seed"] for r in same.runs] == [7, 7]


def test_flatten_metrics_keeps_numbers_only():
    tree = {"a": 1, "b": {"c": 2.5, "d": "x", "e": [1, 2], "f": {"g": 3}}, "h": True, "i": None}
    assert flatten_metrics(tree, "m.") == {"m.a": 1, "m.b.c": 2.5, "m.b.f.g": 3}


def test_raw_stream_digest_sees_stamp_dtype_and_values():
    def stream(*readings: RawReading) -> RawStream:
        s = RawStream("ir")
        for r in readings:
            s.add(r)
        return s

    base = stream(RawReading(0, "ir", np.array([1.0, 2.0]), "m"))
    assert base.first_difference(stream(RawReading(0, "ir", np.array([1.0, 2.0]), "m"))) is None
    for other in (
        RawReading(1, "ir", np.array([1.0, 2.0]), "m"),
        RawReading(0, "ir", np.array([1.0, 2.5]), "m"),
        RawReading(0, "ir", np.array([1.0, 2.0], dtype=np.float32), "m"),
        RawReading(0, "ir", np.array([1.0, 2.0]), "V"),
    ):
        assert base.first_difference(stream(other)) == 0
    longer = stream(base_reading := RawReading(0, "ir", np.array([1.0, 2.0]), "m"), base_reading)
    assert base.first_difference(longer) == 1


def test_command_exit_codes_and_json(tmp, plugins, capsys):
    parser = argparse.ArgumentParser()
    configure(parser)
    out = tmp / "cmp.json"
    args = parser.parse_args([*map(str, noisy_pair(tmp)), "--json", str(out)])
    args.plugins = plugins
    assert run(args) == 0
    data = json.loads(out.read_text())
    assert data["raw_identical"] is False and [r["label"] for r in data["runs"]] == [
        "noisy0",
        "noisy1",
    ]
    assert "raw streams: DIFFERENT" in capsys.readouterr().out
    args.require_identical_raw = True
    assert run(args) == 1
    args.seed = 3
    assert run(args) == 0
    args.pipelines = args.pipelines[:1]
    assert run(args) == 2
    bad = tmp / "bad.yaml"
    bad.write_text(CYLINDER.replace("angle_step_deg", "angle_stp_deg"))
    args.pipelines = [bad, bad]
    assert run(args) == 2
    assert "angle_stp_deg" in capsys.readouterr().err
