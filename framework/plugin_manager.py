"""Loading plugins from the ``gridfuse.plugins`` entry-point group into a :class:`Registry`.

Built-in plugins are registered exactly like third-party ones. Entry points are iterated one
by one (not with pluggy's bulk loader) so that a plugin that fails to import, or whose hook
implementations do not validate, is reported by name while the others load. Registration hooks run
in registration order (entry points sorted by name, then extra plugins), so when two plugins
claim one kind, the later one is the one reported. In strict mode
(used by the tests and ``--strict-plugins``) any such failure raises :class:`PluginLoadError`.
"""

from __future__ import annotations

import importlib.metadata
import traceback
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import pluggy

from framework import hookspecs
from framework.registry import Registry

ENTRY_POINT_GROUP = "gridfuse.plugins"


class PluginLoadError(RuntimeError):
    """A plugin could not be loaded or registered (raised in strict mode)."""


@dataclass(frozen=True, slots=True)
class PluginFailure:
    name: str
    error: str
    traceback: str = ""  # where it failed, for the report (the plugin's own frames)

    def __str__(self) -> str:
        return f"plugin {self.name!r} failed to load: {self.error}"


@dataclass
class Plugins:
    """The loaded plugin manager, the filled registry and the plugins that failed."""

    manager: pluggy.PluginManager
    registry: Registry
    failures: list[PluginFailure] = field(default_factory=list)

    def names(self) -> list[str]:
        return [n for n, _ in self.manager.list_name_plugin()]


def _entry_points() -> Iterable[importlib.metadata.EntryPoint]:
    return importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)


def _fail(failures: list[PluginFailure], strict: bool, name: str, exc: BaseException) -> None:
    tb = "".join(traceback.format_exception(exc))
    failure = PluginFailure(name, f"{type(exc).__name__}: {exc}", tb)
    if strict:
        raise PluginLoadError(str(failure)) from exc
    failures.append(failure)


def load_plugins(
    *, strict: bool = False, extra: Iterable[tuple[str, object]] = (), entry_points: bool = True
) -> Plugins:
    """Load every entry-point plugin (and ``extra`` ``(name, plugin)`` pairs), then fill the
    registry. A broken plugin is reported in ``failures`` (or raised when ``strict``)."""
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    failures: list[PluginFailure] = []
    candidates: list[tuple[str, Any]] = []
    if entry_points:
        for ep in sorted(_entry_points(), key=lambda e: e.name):
            try:
                candidates.append((ep.name, ep.load()))
            except Exception as exc:  # noqa: BLE001 - any import error is the plugin's
                _fail(failures, strict, ep.name, exc)
    candidates.extend(extra)
    for name, plugin in candidates:
        _register_checked(pm, name, plugin, failures, strict)
    registry = Registry()
    _fill_registry(pm, registry, failures, strict)
    return Plugins(pm, registry, failures)


def _register_checked(
    pm: pluggy.PluginManager, name: str, plugin: object, failures: list[PluginFailure], strict: bool
) -> None:
    try:
        pm.register(plugin, name=name)
        pm.check_pending()
    except Exception as exc:  # noqa: BLE001
        if pm.is_registered(plugin):
            pm.unregister(plugin)
        _fail(failures, strict, name, exc)


def _fill_registry(
    pm: pluggy.PluginManager, registry: Registry, failures: list[PluginFailure], strict: bool
) -> None:
    """Call each registration hook implementation one at a time so that every kind is
    attributed to its plugin and a plugin whose hook raises is reported by name."""
    for category, hook_name in hookspecs.HOOKS_BY_CATEGORY.items():
        target = registry.categories()[category]
        for impl in getattr(pm.hook, hook_name).get_hookimpls():  # registration order
            registry.set_current_plugin(impl.plugin_name)
            snap = registry.snapshot()
            try:
                impl.function(registry=target)
            except Exception as exc:  # noqa: BLE001
                registry.restore(snap)  # all of that hook's kinds, or none
                _fail(failures, strict, impl.plugin_name, exc)
