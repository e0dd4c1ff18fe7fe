"""Config paths are resolved against the config's folder and confined (issue 8, item 6), and
a recording is not overwritten without ``--overwrite``."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from framework.assembly import AssemblyError, assemble
from framework.cli import main
from framework.config.paths import PathNotAllowed, PathPolicy
from framework.config.pipeline import load_pipeline
from tests.conftest import PIPELINES

CYLINDER = (PIPELINES / "cylinder.yaml").read_text()
WORLD = PIPELINES / "worlds" / "cylinder.yaml"


def _pipeline(folder: Path, world: str) -> Path:
    """The cylinder pipeline in ``folder`` with ``world:`` set to ``world`` (as written)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "cyl.yaml"
    path.write_text(CYLINDER.replace("world: worlds/cylinder.yaml", f"world: {world}", 1))
    return path


@pytest.fixture
def project(tmp_path: Path) -> Path:
    """A project folder holding ``pipelines/worlds/cylinder.yaml``; a sibling folder holds
    another copy of the world, outside the project."""
    root = tmp_path / "project"
    (root / "pipelines" / "worlds").mkdir(parents=True)
    shutil.copy(WORLD, root / "pipelines" / "worlds" / "cylinder.yaml")
    (tmp_path / "elsewhere").mkdir()
    shutil.copy(WORLD, tmp_path / "elsewhere" / "cylinder.yaml")
    return root


def test_relative_paths_resolve_against_the_configs_folder(project: Path):
    policy = PathPolicy.for_config(project / "pipelines" / "x.yaml", project_root=project)
    got = policy.resolve("worlds/cylinder.yaml", "world")
    assert got == (project / "pipelines" / "worlds" / "cylinder.yaml").resolve()
    # up out of the config's folder but still inside the project is fine
    assert policy.resolve("../pipelines/worlds/cylinder.yaml", "world") == got


@pytest.mark.parametrize("written", ["../../elsewhere/cylinder.yaml", "/etc/hostname"])
def test_paths_leaving_the_project_are_refused_naming_the_key(project: Path, written: str):
    policy = PathPolicy.for_config(project / "pipelines" / "x.yaml", project_root=project)
    with pytest.raises(PathNotAllowed, match=r"^world: .*outside the config's folder"):
        policy.resolve(written, "world")
    open_policy = PathPolicy.for_config(
        project / "pipelines" / "x.yaml", project_root=project, confine=False
    )
    assert open_policy.resolve(written, "world").is_absolute()


def test_a_link_that_leads_out_is_refused(project: Path, tmp_path: Path):
    link = project / "pipelines" / "worlds" / "out.yaml"
    link.symlink_to(tmp_path / "elsewhere" / "cylinder.yaml")
    policy = PathPolicy.for_config(project / "pipelines" / "x.yaml", project_root=project)
    with pytest.raises(PathNotAllowed, match="elsewhere"):
        policy.resolve("worlds/out.yaml", "world")


def test_assemble_refuses_a_world_outside_and_names_it(project: Path, plugins):
    path = _pipeline(project / "pipelines", "../../elsewhere/cylinder.yaml")
    config = load_pipeline(path, plugins.registry)
    policy = PathPolicy.for_config(path, project_root=project)
    with pytest.raises(AssemblyError, match=r"^world: '\.\./\.\./elsewhere/cylinder\.yaml'"):
        assemble(config, plugins.registry, path, paths=policy)
    asm = assemble(config, plugins.registry, path, paths=PathPolicy.for_config(path, confine=False))
    assert asm.world is not None


def test_a_sensors_calibration_path_is_confined_too(project: Path, plugins, tmp_path: Path):
    text = (PIPELINES / "ir_static.yaml").read_text()
    assert "backend: emulator" in text
    outside = tmp_path / "elsewhere" / "table.yaml"
    outside.write_text("not read: refused first\n")
    text = text.replace("backend: emulator", f"backend: sim\n    calibration: {outside}", 1)
    folder = project / "pipelines"
    shutil.copytree(PIPELINES / "worlds", folder / "worlds", dirs_exist_ok=True)
    path = folder / "ir.yaml"
    path.write_text(text)
    config = load_pipeline(path, plugins.registry)
    with pytest.raises(AssemblyError, match=r"sensors\.\d+ \('ir'.*calibration: .*outside"):
        assemble(config, plugins.registry, path, paths=PathPolicy.for_config(path, project))


def test_cli_run_refuses_then_allows_with_the_flag(project: Path, capsys):
    # the working directory (the repository) is the project here; the world lies outside it
    # and outside the config's folder
    path = _pipeline(project / "pipelines", "../../elsewhere/cylinder.yaml")
    rrd = project / "runs" / "c.rrd"
    assert main(["run", str(path), "--rrd", str(rrd)]) == 2
    assert "--allow-outside-paths" in capsys.readouterr().err
    assert not rrd.exists()
    assert main(["run", str(path), "--no-record", "--allow-outside-paths"]) == 0


def test_an_existing_recording_is_kept_without_overwrite(tmp_path: Path, capsys):
    rrd = tmp_path / "c.rrd"
    rrd.write_bytes(b"an earlier run")
    args = ["run", str(PIPELINES / "cylinder.yaml"), "--rrd", str(rrd)]
    assert main(args) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert rrd.read_bytes() == b"an earlier run"
    assert main([*args, "--overwrite"]) == 0
    assert rrd.read_bytes() != b"an earlier run" and rrd.stat().st_size > 1000
