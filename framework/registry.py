"""Registries through which plugins contribute component types, keyed by a stable ``kind``.

Each component class carries ``kind: ClassVar[str]`` and ``Config: ClassVar[type[BaseModel]]``
whose ``kind`` field is ``Literal[kind]``. Configs name components only by ``kind``: a
config can never import a module or construct an arbitrary class.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, Generic, TypeVar, Union

from pydantic import BaseModel, Field

T = TypeVar("T")


class DuplicateKindError(ValueError):
    """Two components of one category claim the same ``kind``."""


class KindRegistry(Generic[T]):
    """The components of one category (sensors, vehicles, fusion strategies, decision rules)."""

    def __init__(self, category: str) -> None:
        self.category = category
        self._items: dict[str, type[T]] = {}
        self._owners: dict[str, str] = {}
        self.current_plugin = "<unknown>"

    def add(self, component: type[T]) -> None:
        """Register ``component`` under its ``kind``; a second of that kind is an error."""
        kind = getattr(component, "kind", None)
        config = getattr(component, "Config", None)
        if not isinstance(kind, str) or not kind:
            raise TypeError(f"{component!r} has no string 'kind' class attribute")
        if not (isinstance(config, type) and issubclass(config, BaseModel)):
            raise TypeError(f"{self.category} kind {kind!r}: 'Config' must be a pydantic model")
        if "kind" not in config.model_fields:
            raise TypeError(f"{self.category} kind {kind!r}: Config needs a 'kind' field")
        if kind in self._items:
            raise DuplicateKindError(
                f"{self.category} kind {kind!r} is provided by both plugin "
                f"{self._owners[kind]!r} and plugin {self.current_plugin!r}"
            )
        self._items[kind] = component
        self._owners[kind] = self.current_plugin

    def get(self, kind: str) -> type[T]:
        try:
            return self._items[kind]
        except KeyError:
            raise KeyError(
                f"unknown {self.category} kind {kind!r}; valid kinds: {', '.join(self.kinds())}"
            ) from None

    def kinds(self) -> list[str]:
        return sorted(self._items)

    def owner(self, kind: str) -> str:
        return self._owners[kind]

    def config_union(self) -> Any:
        """A pydantic type: the discriminated union (on ``kind``) of every registered Config."""
        configs = tuple(self._items[k].Config for k in self.kinds())  # type: ignore[attr-defined]
        if not configs:
            raise LookupError(f"no {self.category} kinds are registered")
        if len(configs) == 1:
            return configs[0]
        return Annotated[Union[configs], Field(discriminator="kind")]  # noqa: UP007

    def __contains__(self, kind: object) -> bool:
        return kind in self._items

    def __len__(self) -> int:
        return len(self._items)


@dataclass(frozen=True)
class Command:
    """A ``gridfuse`` subcommand contributed by a plugin: ``configure(parser)`` adds its
    arguments, ``run(args)`` does the work and returns the exit code."""

    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


class CommandRegistry:
    """Plugin-provided subcommands (``gridfuse emulate ...``, ``gridfuse calibrate``)."""

    RESERVED = frozenset({"run", "validate", "plugins", "compare"})

    def __init__(self) -> None:
        self._items: dict[str, Command] = {}
        self._owners: dict[str, str] = {}
        self.current_plugin = "<unknown>"

    def add(self, command: Command) -> None:
        if command.name in self.RESERVED or command.name in self._items:
            owner = self._owners.get(command.name, "gridfuse")
            raise DuplicateKindError(
                f"command {command.name!r} is provided by both {owner!r} "
                f"and plugin {self.current_plugin!r}"
            )
        self._items[command.name] = command
        self._owners[command.name] = self.current_plugin

    def commands(self) -> list[Command]:
        return [self._items[k] for k in sorted(self._items)]

    def owner(self, name: str) -> str:
        return self._owners[name]

    def __len__(self) -> int:
        return len(self._items)


class Registry:
    """Every category of pluggable component, filled by the ``gridfuse_register_*`` hooks."""

    def __init__(self) -> None:
        self.commands = CommandRegistry()
        self.sensors: KindRegistry[Any] = KindRegistry("sensor")
        self.vehicles: KindRegistry[Any] = KindRegistry("vehicle")
        self.fusion: KindRegistry[Any] = KindRegistry("fusion")
        self.decisions: KindRegistry[Any] = KindRegistry("decision")

    def categories(self) -> dict[str, Any]:
        """Every registry by category name (the keys of ``HOOKS_BY_CATEGORY``)."""
        return {
            "commands": self.commands,
            "sensors": self.sensors,
            "vehicles": self.vehicles,
            "fusion": self.fusion,
            "decisions": self.decisions,
        }

    def set_current_plugin(self, name: str) -> None:
        for reg in self.categories().values():
            reg.current_plugin = name

    def snapshot(self) -> list[tuple[dict[str, Any], dict[str, str]]]:
        """The registered items of every category, to undo a hook that failed halfway."""
        return [(dict(r._items), dict(r._owners)) for r in self.categories().values()]

    def restore(self, snap: list[tuple[dict[str, Any], dict[str, str]]]) -> None:
        for reg, (items, owners) in zip(self.categories().values(), snap, strict=True):
            reg._items, reg._owners = items, owners

    def provided_by(self) -> dict[str, dict[str, list[str]]]:
        """``{plugin: {category: [kinds]}}`` for ``gridfuse plugins``."""
        out: dict[str, dict[str, list[str]]] = {}
        for cat, reg in self.categories().items():
            names = [c.name for c in reg.commands()] if cat == "commands" else reg.kinds()
            for name in names:
                out.setdefault(reg.owner(name), {}).setdefault(cat, []).append(name)
        return out
