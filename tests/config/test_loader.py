"""The YAML -> pydantic loader: every rejection is a ConfigError located to FILE:LINE:COL.

Toy models stand in for the real pipeline; expected positions are computed from the
fixture text (``pos``), never copied from the loader's output.
"""

from __future__ import annotations

import pickle
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Literal, Union

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from framework.config import (
    DEFAULT_MAX_NODES,
    ConfigError,
    ConfigIssue,
    format_issues,
    load,
    read_yaml,
    validate,
)
from tests.config import hostile

# --------------------------------------------------------------------------- toy models

STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class Noise(BaseModel):
    model_config = STRICT
    sigma_m: float = Field(gt=0, description="Range noise, metres.")


class IrRotary(BaseModel):
    model_config = STRICT
    kind: Literal["ir_rotary"]
    name: str
    period_s: float
    model: Noise


class StaticPose(BaseModel):
    model_config = STRICT
    kind: Literal["static_pose"]
    name: str
    x_m: float = 0.0

    @model_validator(mode="after")
    def _inside_the_room(self) -> StaticPose:
        if abs(self.x_m) > 5:
            raise ValueError(f"x_m must be within 5 m of the origin, got {self.x_m}")
        return self


class Run(BaseModel):
    model_config = STRICT
    duration_s: float
    seed: int = 0
    gains: dict[int, float] = Field(default_factory=dict)


class PipelineBase(BaseModel):
    model_config = STRICT
    name: str
    run: Run

    @model_validator(mode="after")
    def _not_reserved(self) -> PipelineBase:
        if self.name == "reserved":
            raise ValueError("the name 'reserved' is reserved")
        return self


def pipeline_model(kinds: tuple[type[BaseModel], ...]) -> type[PipelineBase]:
    """A pipeline model built at run time, as the registry does once plugins are loaded."""
    sensor = Annotated[Union[kinds], Field(discriminator="kind")]  # type: ignore[valid-type]  # noqa: UP007
    return create_model(  # type: ignore[call-overload, no-any-return]
        "Pipeline", __base__=PipelineBase, sensors=(list[sensor], Field(min_length=1))
    )


Pipeline = pipeline_model((IrRotary, StaticPose))

VALID = """\
# a toy pipeline
name: demo
run:
  duration_s: 12.5
  seed: 3
sensors:
  - kind: ir_rotary
    name: front
    period_s: 0.5
    model:
      sigma_m: 0.02
  - kind: static_pose
    name: dock
    x_m: 1.5
"""

# --------------------------------------------------------------------------- helpers


def pos(text: str, needle: str, nth: int = 0) -> tuple[int, int]:
    """1-based (line, column) of the nth occurrence of ``needle`` in ``text``."""
    index = -1
    for _ in range(nth + 1):
        index = text.index(needle, index + 1)
    before = text[:index]
    return before.count("\n") + 1, index - (before.rfind("\n") + 1) + 1


@pytest.fixture
def write(tmp_path: Path) -> Callable[..., Path]:
    """Write a fixture file (str is dedented and UTF-8 encoded, bytes written as is)."""

    def _write(content: str | bytes, name: str = "pipeline.yaml") -> Path:
        path = tmp_path / name
        if isinstance(content, str):
            path.write_text(textwrap.dedent(content), encoding="utf-8")
        else:
            path.write_bytes(content)
        return path

    return _write


def issues_of(path: Path, model: type[BaseModel] = Pipeline, **limits: int) -> list[ConfigIssue]:
    with pytest.raises(ConfigError) as caught:
        if limits:
            validate(model, read_yaml(path, **limits))
        else:
            load(model, path)
    issues = caught.value.issues
    assert str(caught.value) == "\n".join(str(i) for i in issues)
    for issue in issues:
        assert str(issue).startswith(f"{path}:{issue.line}:{issue.column}: ")
    return issues


def only_issue(path: Path, model: type[BaseModel] = Pipeline, **limits: int) -> ConfigIssue:
    issues = issues_of(path, model, **limits)
    assert len(issues) == 1, format_issues(issues)
    return issues[0]


def at(issue: ConfigIssue) -> tuple[int, int]:
    return issue.line, issue.column


def edit(old: str, new: str, text: str = VALID) -> str:
    assert old in text
    return text.replace(old, new, 1)


# --------------------------------------------------------------------------- valid input


def test_valid_document_loads_to_the_right_values(write: Callable[..., Path]) -> None:
    config = load(Pipeline, write(VALID))
    assert config.name == "demo"
    assert config.run.duration_s == 12.5 and config.run.seed == 3
    front, dock = config.sensors  # type: ignore[attr-defined]
    assert isinstance(front, IrRotary) and isinstance(dock, StaticPose)
    assert (front.name, front.period_s, front.model.sigma_m) == ("front", 0.5, 0.02)
    assert (dock.name, dock.x_m) == ("dock", 1.5)


def test_read_yaml_keeps_positions_and_plain_data(write: Callable[..., Path]) -> None:
    path = write(VALID)
    doc = read_yaml(path)
    assert doc.path == path
    assert doc.data["sensors"][0]["model"] == {"sigma_m": 0.02}
    assert doc.mark(("sensors", 0, "model", "sigma_m")) == pos(VALID, "0.02")
    assert doc.mark(("sensors", 1)) == pos(VALID, "kind: static_pose")
    # a missing key points at the mapping that should hold it
    assert doc.mark(("run", "nope")) == pos(VALID, "duration_s")
    # the union tag pydantic inserts is skipped; key=True points at the key, not the value
    assert doc.mark(("sensors", 0, "ir_rotary", "period_s")) == pos(VALID, "0.5")
    assert doc.mark(("sensors", 0, "ir_rotary", "period_s"), key=True) == pos(VALID, "period_s")
    assert doc.locate(("sensors", 0, "ir_rotary", "nope")).path == ("sensors", 0, "nope")
    assert doc.mark(()) == pos(VALID, "name: demo")


# --------------------------------------------------------------------------- validation


def test_misspelled_key_is_unknown_and_the_real_one_missing(write: Callable[..., Path]) -> None:
    text = edit("period_s: 0.5", "perod_s: 0.5")
    missing, unknown = issues_of(write(text))
    assert at(missing) == pos(text, "kind: ir_rotary")
    assert missing.path == "sensors.0.period_s"
    assert missing.message == "missing required key 'period_s'"
    assert at(unknown) == pos(text, "perod_s")
    assert unknown.path == "sensors.0.perod_s"
    assert unknown.message == "unknown key 'perod_s'; did you mean 'period_s'?"


def test_unknown_key_without_a_close_match_has_no_suggestion(write: Callable[..., Path]) -> None:
    text = edit("  seed: 3\n", "  seed: 3\n  colour: red\n")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "colour"), "run.colour")
    assert issue.message == "unknown key 'colour'"


def test_wrong_type_points_at_the_value(write: Callable[..., Path]) -> None:
    text = edit("seed: 3", "seed: three")
    issue = only_issue(write(text))
    assert at(issue) == pos(text, "three")
    assert issue.path == "run.seed"
    assert "valid integer" in issue.message and "'three'" in issue.message


def test_constraint_on_nested_model_value(write: Callable[..., Path]) -> None:
    text = edit("sigma_m: 0.02", "sigma_m: -0.02")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "-0.02"), "sensors.0.model.sigma_m")
    assert "greater than 0" in issue.message


def test_unknown_kind_lists_the_valid_kinds(write: Callable[..., Path]) -> None:
    text = edit("kind: ir_rotary", "kind: ir_rotry")
    issue = only_issue(write(text))
    assert at(issue) == pos(text, "ir_rotry")
    assert issue.path == "sensors.0.kind"
    assert issue.message == "unknown kind 'ir_rotry'; valid kinds: 'ir_rotary', 'static_pose'"


def test_missing_kind_lists_the_valid_kinds(write: Callable[..., Path]) -> None:
    text = edit("  - kind: static_pose\n    name: dock", "  - name: dock")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "name: dock"), "sensors.1")
    assert issue.message == "missing key 'kind'; valid kinds: 'ir_rotary', 'static_pose'"


def test_model_validator_points_at_the_enclosing_mapping(write: Callable[..., Path]) -> None:
    text = edit("x_m: 1.5", "x_m: 9.0")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "kind: static_pose"), "sensors.1")
    assert issue.message == "x_m must be within 5 m of the origin, got 9.0"

    text = edit("name: demo", "name: reserved")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "name: reserved"), "")
    assert issue.message == "the name 'reserved' is reserved"
    assert str(issue) == f"{write(text)}:{issue.line}:{issue.column}: {issue.message}"


def test_nan_and_inf_are_located_errors(write: Callable[..., Path]) -> None:
    text = edit("duration_s: 12.5", "duration_s: .nan")
    text = edit("x_m: 1.5", "x_m: -.inf", text)
    text = edit("period_s: 0.5", "period_s: .Inf", text)
    duration, period, x = issues_of(write(text))
    assert (at(duration), duration.path) == (pos(text, ".nan"), "run.duration_s")
    assert (at(period), period.path) == (pos(text, ".Inf"), "sensors.0.period_s")
    assert (at(x), x.path) == (pos(text, "-.inf"), "sensors.1.x_m")
    assert all("finite number" in i.message for i in (duration, period, x))


def test_invalid_mapping_key_points_at_the_key(write: Callable[..., Path]) -> None:
    text = edit("  seed: 3\n", "  seed: 3\n  gains:\n    2: 0.5\n    two: 0.5\n")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "two"), "run.gains.two")
    assert "valid integer" in issue.message


def test_issues_are_sorted_by_position(write: Callable[..., Path]) -> None:
    text = edit("x_m: 1.5", "x_m: big")
    text = edit("seed: 3", "seed: 3.5", text)
    text = edit("kind: ir_rotary", "kind: laser", text)
    issues = issues_of(write(text))
    assert [at(i) for i in issues] == [pos(text, "3.5"), pos(text, "laser"), pos(text, "big")]
    assert [i.path for i in issues] == ["run.seed", "sensors.0.kind", "sensors.1.x_m"]


# --------------------------------------------------------------------------- YAML rules


def test_duplicate_keys_top_level_and_nested(write: Callable[..., Path]) -> None:
    text = VALID + "name: again\n"
    text = edit("    name: front\n", "    name: front\n    name: back\n", text)
    nested, top = issues_of(write(text))
    assert (at(nested), nested.path) == (pos(text, "name: back"), "sensors.0.name")
    first_line = pos(text, "name: front")[0]
    assert nested.message.startswith(f"duplicate key 'name' (first defined at line {first_line},")
    assert (at(top), top.path) == (pos(text, "name: again"), "name")
    assert f"first defined at line {pos(text, 'name: demo')[0]}," in top.message


def test_syntax_error_uses_the_problem_mark(write: Callable[..., Path]) -> None:
    text = edit("name: demo", "name: demo: two")
    issue = only_issue(write(text))
    assert at(issue) == pos(text, ": two")
    assert issue.path == "" and "mapping values are not allowed here" in issue.message


def test_unclosed_flow_sequence_is_a_located_error(write: Callable[..., Path]) -> None:
    text = "name: demo\nrun: [1, 2\n"
    issue = only_issue(write(text))
    assert issue.line == 3 and "invalid YAML" in issue.message  # end of input
    assert "line 2, column 6" in issue.message  # where the flow sequence started


@pytest.mark.parametrize(
    ("value", "tag"),
    [
        ('!!python/object/apply:os.system ["touch {sentinel}"]', "!!python/object/apply:os.system"),
        ("!!python/name:os.system", "!!python/name:os.system"),
        ("!!python/object:pathlib.Path {{}}", "!!python/object:pathlib.Path"),
        ("!include other.yaml", "!include"),
        ("!!binary aGVsbG8=", "!!binary"),
    ],
)
def test_unsafe_and_custom_tags_are_rejected(
    write: Callable[..., Path], tmp_path: Path, value: str, tag: str
) -> None:
    sentinel = tmp_path / "pwned"
    text = edit("name: front", "name: " + value.format(sentinel=sentinel))
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, tag), "sensors.0.name")
    assert issue.message.startswith(f"tag {tag} is not allowed")
    assert not sentinel.exists()


def test_explicit_standard_tags_are_fine_but_must_fit(write: Callable[..., Path]) -> None:
    assert load(Pipeline, write(edit("name: demo", "name: !!str demo"))).name == "demo"
    text = edit("seed: 3", "seed: !!int three")
    issue = only_issue(write(text))
    assert (at(issue), issue.path) == (pos(text, "!!int"), "run.seed")
    assert issue.message == "'three' is not a valid !!int"


def test_merge_keys_are_rejected(write: Callable[..., Path]) -> None:
    text = "defaults: &d {seed: 1}\nname: demo\nrun:\n  <<: *d\n  duration_s: 1.0\n"
    issue = only_issue(write(text), max_depth=64)
    assert (at(issue), issue.path) == (pos(text, "<<"), "run")
    assert "merge keys" in issue.message


def test_aliases_resolve_and_errors_point_at_the_anchored_value(
    write: Callable[..., Path],
) -> None:
    # a second IR sensor reusing the first one's noise model through an alias
    text = VALID.replace("      sigma_m: 0.02\n", "      &noise {sigma_m: -1.0}\n") + (
        "  - {kind: ir_rotary, name: back, period_s: 1.0, model: *noise}\n"
    )
    first, second = issues_of(write(text))
    assert at(first) == at(second) == pos(text, "-1.0")
    assert (first.path, second.path) == ("sensors.0.model.sigma_m", "sensors.2.model.sigma_m")


def test_alias_bomb_is_rejected_before_expanding(write: Callable[..., Path]) -> None:
    levels = "abcdefghij"  # a: 9 strings, then 9 levels of 9 aliases: ~9**10 values
    lines = ["a: &a [" + ", ".join(['"lol"'] * 9) + "]"]
    for prev, cur in zip(levels, levels[1:], strict=False):
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 9) + "]")
    text = "\n".join(lines) + "\n"
    sizes = [10]  # expanded values of each level: the list plus its items
    while sizes[-1] <= DEFAULT_MAX_NODES:
        sizes.append(1 + 9 * sizes[-1])
    first_too_big = levels[len(sizes) - 1]
    issue = only_issue(write(text))
    assert at(issue) == pos(text, f"&{first_too_big} ")
    assert "alias" in issue.message and str(DEFAULT_MAX_NODES) in issue.message


def test_too_many_aliases(write: Callable[..., Path]) -> None:
    text = "x: &x 1\nname: demo\nmany: [" + ", ".join(["*x"] * 11) + "]\n"
    issue = only_issue(write(text), max_aliases=10)
    assert at(issue) == pos(text, "*x", nth=10)
    assert issue.message == "more than 10 aliases"


def test_recursive_alias_is_rejected(write: Callable[..., Path]) -> None:
    text = "name: demo\nloop: &loop [1, *loop]\n"
    issue = only_issue(write(text))
    assert at(issue) == pos(text, "&loop")
    assert "recursive alias" in issue.message


def test_too_deep_nesting(write: Callable[..., Path]) -> None:
    text = "deep: " + "[" * 64 + "]" * 64 + "\n"  # depth 1 is the top mapping
    issue = only_issue(write(text))
    assert at(issue) == (1, text.index("[") + 64)  # the 64th bracket is at depth 65
    assert issue.message == "nested deeper than 64 levels"

    text = "a:\n  b:\n    c:\n      d: 1\n"
    issue = only_issue(write(text), max_depth=3)
    assert at(issue) == pos(text, "d: 1")


def test_nesting_through_aliases_counts(write: Callable[..., Path]) -> None:
    text = "a: &a [[[1]]]\nb: [[*a]]\n"
    read_yaml(write(text), max_depth=6)
    issue = only_issue(write(text), max_depth=5)
    assert at(issue) == pos(text, "[*a]")
    assert "counting aliased values" in issue.message


def test_oversize_file(write: Callable[..., Path]) -> None:
    text = "name: demo\n" + "".join(f"k{i}: {i}\n" for i in range(40))
    size = len(text.encode())
    issue = only_issue(write(text), max_bytes=100)
    assert at(issue) == (1, 1) and issue.path == ""
    assert issue.message == f"file is {size} bytes, over the limit of 100 bytes"
    read_yaml(write(text), max_bytes=size)  # exactly at the limit is fine


@pytest.mark.parametrize(
    ("text", "needle", "kind"),
    [("- a\n- b\n", "- a", "sequence"), ("# just\nhello\n", "hello", "single value")],
)
def test_top_level_must_be_a_mapping(
    write: Callable[..., Path], text: str, needle: str, kind: str
) -> None:
    issue = only_issue(write(text))
    assert at(issue) == pos(text, needle)
    assert issue.message.endswith(f"must be a mapping (key: value lines), not a {kind}")


@pytest.mark.parametrize("text", ["", "# only a comment\n", "---\n", "\n\n"])
def test_empty_file(write: Callable[..., Path], text: str) -> None:
    issue = only_issue(write(text))
    assert at(issue) == (1, 1) and issue.message.startswith("empty file")


def test_non_utf8_file_names_the_file_and_the_byte(write: Callable[..., Path]) -> None:
    raw = b"name: demo\nrun: caf\xe9\n"
    path = write(raw)
    issue = only_issue(path)
    assert at(issue) == (2, len("run: caf") + 1)
    assert issue.file == str(path) and "not UTF-8" in issue.message and "0xe9" in issue.message


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    issue = only_issue(tmp_path / "nope.yaml")
    assert issue.file == str(tmp_path / "nope.yaml") and "cannot read file" in issue.message


def test_multiple_documents_are_rejected(write: Callable[..., Path]) -> None:
    text = "name: demo\n---\nname: other\n"
    issue = only_issue(write(text))
    assert at(issue) == pos(text, "---") and "another document" in issue.message


def test_yaml11_gotchas_are_kept(write: Callable[..., Path]) -> None:
    doc = read_yaml(write("a: on\nb: 010\nc: 1e3\nd: 0o10\ne: =\nf: 1:30\n"))
    assert doc.data == {"a": True, "b": 8, "c": "1e3", "d": "0o10", "e": "=", "f": 90}


# --------------------------------------------------------------------------- error types


def test_issue_and_error_formatting() -> None:
    issue = ConfigIssue("p.yaml", 3, 7, "run.seed", "bad")
    assert str(issue) == "p.yaml:3:7: run.seed: bad"
    assert str(ConfigIssue("p.yaml", 1, 1, "", "empty")) == "p.yaml:1:1: empty"
    error = ConfigError([issue, ConfigIssue("p.yaml", 1, 2, "", "first")])
    assert [i.message for i in error.issues] == ["first", "bad"]
    assert str(error) == "p.yaml:1:2: first\np.yaml:3:7: run.seed: bad"
    assert format_issues(error.issues) == str(error)
    assert pickle.loads(pickle.dumps(error)).issues == error.issues


# --------------------------------------------------------------------------- property

_keys = st.from_regex(r"[a-z][a-z_]{0,7}", fullmatch=True).filter(
    lambda k: k not in {"y", "n", "yes", "no", "on", "off", "true", "false", "null"}
)
_trees = st.recursive(
    st.integers(-1000, 1000),
    lambda children: (
        st.dictionaries(_keys, children, min_size=1, max_size=4)
        | st.lists(children, min_size=1, max_size=4)
    ),
    max_leaves=20,
)


def _leaves(tree: object, path: tuple[str | int, ...] = ()):  # type: ignore[no-untyped-def]
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(tree, list):
        for index, value in enumerate(tree):
            yield from _leaves(value, (*path, index))
    else:
        yield path, tree


@settings(max_examples=60, deadline=None)
@given(tree=st.dictionaries(_keys, _trees, min_size=1, max_size=4), flow=st.booleans())
def test_every_value_maps_back_to_its_text(tmp_path_factory, tree, flow) -> None:  # type: ignore[no-untyped-def]
    text = yaml.safe_dump(tree, default_flow_style=flow, width=10_000)
    path = tmp_path_factory.mktemp("prop") / "tree.yaml"
    path.write_text(text, encoding="utf-8")
    doc = read_yaml(path)
    assert doc.data == tree
    lines = text.splitlines()
    for loc, value in _leaves(tree):
        line, column = doc.mark(loc)
        assert lines[line - 1][column - 1 :].startswith(str(value)), (loc, text)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (hostile.alias_bomb, "alias"),
        (hostile.oversize, "over the limit of 1000000 bytes"),
        (hostile.deep, "nested deeper than 64 levels"),
    ],
    ids=["alias_bomb", "10_MB", "10000_levels"],
)
def test_hostile_files_are_rejected_with_a_clear_message(tmp_path: Path, make, message) -> None:
    """Issue 8: each is rejected with a located message; how fast is measured by
    ``benchmarks/bench_config.py`` (bar: 100 ms each), not asserted here."""
    path = tmp_path / "hostile.yaml"
    path.write_text(make())
    with pytest.raises(ConfigError) as exc:
        read_yaml(path)
    assert str(exc.value).startswith(f"{path}:")
    assert message in str(exc.value)


def test_a_python_object_apply_config_runs_no_code(tmp_path: Path, plugins) -> None:
    sentinel = tmp_path / hostile.SENTINEL_NAME
    path = tmp_path / "evil.yaml"
    path.write_text(hostile.python_payload(str(sentinel)))
    from framework.config.pipeline import load_pipeline

    with pytest.raises(ConfigError, match="python/object/apply"):
        load_pipeline(path, plugins.registry)
    assert not sentinel.exists()  # the payload did not run
    with pytest.raises(ConfigError):
        read_yaml(path)
    assert not sentinel.exists()


def test_brackets_in_strings_and_comments_do_not_count_as_nesting(tmp_path: Path) -> None:
    deep = "[" * 100
    text = f"name: demo  # {deep}\nnote: \"{deep}\"\nother: '{deep} it''s'\nlist: [[1], [2]]\n"
    path = tmp_path / "ok.yaml"
    path.write_text(text)
    doc = read_yaml(path)
    assert doc.data["note"] == deep and doc.data["list"] == [[1], [2]]
