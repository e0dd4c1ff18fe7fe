"""The plugin system: entry points, throwaway plugins, failures reported by name."""

from __future__ import annotations

import importlib.metadata
import inspect
import sys
import textwrap
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from pydantic import Field

from framework import hookspecs, plugin_manager
from framework.assembly import assemble
from framework.hookspecs import hookimpl
from framework.observations import RangeObservation
from framework.plugin_manager import PluginLoadError, load_plugins
from framework.recording import Recorder
from framework.registry import Command
from framework.runner import Runner
from framework.sensor_models import GaussianRangeModel
from framework.sensors import TOPIC_RANGE, LogicalSensor, SensorConfig


class ThrowawayConfig(SensorConfig):
    kind: Literal["throwaway_ranger"] = Field(description="Test-only sensor.")
    range_m: float = Field(1.0, gt=0, description="Constant reading.")


class ThrowawaySensor(LogicalSensor):
    """One beam straight ahead reading a constant range, with a Gaussian model."""

    kind = "throwaway_ranger"
    Config = ThrowawayConfig
    posts = (TOPIC_RANGE,)

    def sensor_model(self) -> GaussianRangeModel:
        return GaussianRangeModel(0.05, self.context.grid_resolution_m)

    def poll(self, stamp_ns: int) -> list:
        obs = RangeObservation(
            stamp_ns, self.name, origins_m=np.zeros((1, 2)), angles_rad=np.zeros(1),
            ranges_m=np.array([self.config.range_m]), valid=np.ones(1, dtype=bool),
        )  # fmt: skip
        return [(TOPIC_RANGE, obs)]


class ThrowawayPlugin:
    @hookimpl
    def gridfuse_register_sensors(self, registry: Any) -> None:
        registry.add(ThrowawaySensor)


def test_builtin_plugins_load_strictly_and_provide_their_kinds():
    plugins = load_plugins(strict=True)
    assert not plugins.failures
    assert {"core", "ir_pentax"} <= set(plugins.names())
    provided = plugins.registry.provided_by()
    assert "ir_rotary" in provided["ir_pentax"]["sensors"]
    assert "global_grid" in provided["core"]["fusion"]
    assert set(provided["core"]["decisions"]) == {"map", "band", "threshold"}


def test_throwaway_plugin_adds_a_sensor_kind_a_pipeline_can_use(tmp_path: Path):
    from framework.config.pipeline import load_pipeline

    plugins = load_plugins(strict=True, extra=[("throwaway", ThrowawayPlugin())])
    try:
        assert "throwaway_ranger" in plugins.registry.sensors
        path = tmp_path / "p.yaml"
        path.write_text(
            textwrap.dedent(
                """\
                name: t
                run: {duration_s: 1.0}
                grid: {width_cells: 50, height_cells: 50, origin_m: [-2.5, -2.5]}
                fusion: {kind: global_grid}
                sensors:
                  - {name: pose, kind: true_pose, period_s: 0.1}
                  - {name: r, kind: throwaway_ranger, period_s: 0.1, range_m: 2.0}
                """
            )
        )
        cfg = load_pipeline(path, plugins.registry)
        assert cfg.sensors[1].range_m == 2.0
        assert isinstance(cfg.sensors[1], ThrowawayConfig)
        runner = Runner(assemble(cfg, plugins.registry, path), Recorder("t", path=None), None)
        runner.run()
        assert runner.counters.observations["r"] == {"range": 10}
        assert runner.counters.beams == 10 and runner.counters.cell_updates > 0
        grid = runner.asm.fusion.global_map
        ix, iy = grid.geometry.world_to_cell(np.array([[2.0, 0.0]]))[0]
        assert grid.probabilities()[iy, ix] > 0.5  # the reading's cell, 2 m ahead
    finally:
        plugins.manager.unregister(name="throwaway")


def _fake_entry_point(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, body: str) -> None:
    (tmp_path / "gridfuse_broken_plugin.py").write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("gridfuse_broken_plugin", None)
    real = list(plugin_manager._entry_points())
    fake = importlib.metadata.EntryPoint(
        name="broken", value="gridfuse_broken_plugin", group=plugin_manager.ENTRY_POINT_GROUP
    )
    monkeypatch.setattr(plugin_manager, "_entry_points", lambda: [*real, fake])


def test_plugin_that_raises_on_import_is_reported_by_name(monkeypatch, tmp_path):
    _fake_entry_point(monkeypatch, tmp_path, "raise RuntimeError('boom at import')\n")
    plugins = load_plugins(strict=False)
    assert [f.name for f in plugins.failures] == ["broken"]
    assert "boom at import" in str(plugins.failures[0])
    assert "ir_rotary" in plugins.registry.sensors  # the others still loaded
    with pytest.raises(PluginLoadError, match="'broken'.*boom at import"):
        load_plugins(strict=True)


def test_misspelled_hook_is_caught_by_check_pending(monkeypatch, tmp_path):
    body = (
        "from framework.hookspecs import hookimpl\n"
        "@hookimpl\n"
        "def gridfuse_register_sensor(registry):\n"
        "    pass\n"
    )
    _fake_entry_point(monkeypatch, tmp_path, body)
    plugins = load_plugins(strict=False)
    assert [f.name for f in plugins.failures] == ["broken"]
    assert "gridfuse_register_sensor" in plugins.failures[0].error
    with pytest.raises(PluginLoadError, match="broken"):
        load_plugins(strict=True)


def test_two_components_with_one_kind_are_rejected():
    class Clash:
        @hookimpl
        def gridfuse_register_sensors(self, registry: Any) -> None:
            registry.add(type("Other", (ThrowawaySensor,), {"kind": "true_pose"}))

    with pytest.raises(PluginLoadError, match="'true_pose'.*'core'.*'clash'"):
        load_plugins(strict=True, extra=[("clash", Clash())])
    plugins = load_plugins(strict=False, extra=[("clash", Clash())])
    assert [f.name for f in plugins.failures] == ["clash"]
    assert plugins.registry.sensors.owner("true_pose") == "core"


def test_a_hook_that_fails_halfway_registers_none_of_its_kinds():
    class Half:
        @hookimpl
        def gridfuse_register_sensors(self, registry: Any) -> None:
            registry.add(ThrowawaySensor)
            raise RuntimeError("broken after the first add")

    plugins = load_plugins(strict=False, extra=[("half", Half())])
    assert [f.name for f in plugins.failures] == ["half"]
    assert "throwaway_ranger" not in plugins.registry.sensors
    assert "ir_rotary" in plugins.registry.sensors


def test_every_hook_is_documented_and_exercised():
    specs = [
        n for n, f in inspect.getmembers(hookspecs, inspect.isfunction) if n.startswith("gridfuse_")
    ]
    assert sorted(specs) == sorted(hookspecs.HOOKS_BY_CATEGORY.values())
    for name in specs:
        doc = inspect.getdoc(getattr(hookspecs, name)) or ""
        assert "registry" in doc and "Called" in doc, name
    plugins = load_plugins(strict=True, extra=[("cmd", CommandPlugin())])
    for category, reg in plugins.registry.categories().items():
        assert len(reg) > 0, f"no plugin implements the hook for {category}"


class CommandPlugin:
    @hookimpl
    def gridfuse_register_commands(self, registry: Any) -> None:
        def configure(parser: Any) -> None:
            parser.add_argument("--times", type=int, default=1)

        def run(args: Any) -> int:
            print("hello " * args.times)
            return 7

        registry.add(Command("hello", "say hello", configure, run))


def test_a_plugin_command_becomes_a_subcommand(monkeypatch, capsys):
    from framework import cli

    real = cli.load_plugins
    monkeypatch.setattr(
        cli, "load_plugins", lambda strict: real(strict=strict, extra=[("cmd", CommandPlugin())])
    )
    assert cli.main(["hello", "--times", "2"]) == 7
    assert capsys.readouterr().out.strip() == "hello hello"
    assert cli.main(["plugins"]) == 0
    assert "commands: hello" in capsys.readouterr().out
