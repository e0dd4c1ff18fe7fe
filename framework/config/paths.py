"""Where a path written in a pipeline may point (issue 8, config security).

A path in a config (``world:``, a sensor's ``calibration:``, ...) is resolved against the
config file's folder, symbolic links followed, and must then lie inside one of the allowed
roots: the config's own folder or the project (the working directory the run was started
from, by default). Anything else (``../../etc/passwd``, an absolute path elsewhere, a link
that leads out) is refused with :class:`PathNotAllowed`, naming the config key, unless the
caller opted out (``gridfuse run --allow-outside-paths``; ``PathPolicy(confine=False)``).
No path in a config ever names a Python module or object: components are chosen by their
``kind`` from the plugin registry only.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["PathNotAllowed", "PathPolicy", "add_path_option"]


class PathNotAllowed(ValueError):
    """A config path resolves outside every allowed root."""


@dataclass(frozen=True)
class PathPolicy:
    """Resolves config paths against ``config_dir`` and confines them to ``roots`` (resolved
    absolute folders; the config's folder is always one of them)."""

    config_dir: Path
    roots: tuple[Path, ...] = field(default=())
    confine: bool = True

    @classmethod
    def for_config(
        cls,
        config_path: Path,
        project_root: Path | None = None,
        *,
        confine: bool = True,
        extra_roots: Sequence[Path] = (),
    ) -> PathPolicy:
        """The policy of the config at ``config_path``: its folder, the project root (default
        the current working directory) and ``extra_roots`` are allowed."""
        config_dir = Path(config_path).resolve().parent
        project = Path.cwd() if project_root is None else Path(project_root)
        roots = (config_dir, project.resolve(), *(Path(r).resolve() for r in extra_roots))
        return cls(config_dir, tuple(dict.fromkeys(roots)), confine)

    def resolve(self, value: str | Path, key: str) -> Path:
        """``value`` (as written in the config at ``key``, e.g. ``world``) as an absolute
        path; raises :class:`PathNotAllowed` if it leads outside the allowed roots."""
        path = (self.config_dir / Path(value)).resolve()
        if self.confine and not any(path.is_relative_to(r) for r in (self.config_dir, *self.roots)):
            allowed = ", ".join(str(r) for r in dict.fromkeys((self.config_dir, *self.roots)))
            raise PathNotAllowed(
                f"{key}: {str(value)!r} resolves to {path}, outside the config's folder and the "
                f"project ({allowed}); pass --allow-outside-paths to permit it"
            )
        return path


def add_path_option(parser: argparse.ArgumentParser) -> None:
    """``--allow-outside-paths`` (``args.allow_outside_paths``) on a command that runs
    pipelines: lets their paths leave the config's folder and the working directory."""
    parser.add_argument(
        "--allow-outside-paths",
        action="store_true",
        help="let paths in the config point outside its folder and the working directory",
    )
