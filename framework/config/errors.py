"""Located configuration errors: every problem reads ``FILE:LINE:COL: dotted.path: message``.

Line and column are 1-based (as editors and compilers print them). The path is the dotted
location of the offending value inside the document, list indices as numbers
(``sensors.0.model.sigma_m``); it is empty for problems that concern the file as a whole
(syntax errors, an empty file, an oversize file).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

__all__ = ["ConfigError", "ConfigIssue", "format_issues"]


class ConfigIssue(NamedTuple):
    """One problem in a configuration file, located to a line and column (both 1-based)."""

    file: str
    line: int
    column: int
    path: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}"
        if self.path:
            return f"{where}: {self.path}: {self.message}"
        return f"{where}: {self.message}"


def format_issues(issues: Iterable[ConfigIssue]) -> str:
    """All issues, one per line, in the order given."""
    return "\n".join(str(issue) for issue in issues)


def sort_issues(issues: Iterable[ConfigIssue]) -> list[ConfigIssue]:
    """Issues ordered by file position (stable for ties), exact repeats dropped."""
    unique = list(dict.fromkeys(issues))
    return sorted(unique, key=lambda issue: (issue.file, issue.line, issue.column))


class ConfigError(Exception):
    """A configuration file that cannot be read or does not validate.

    ``issues`` holds every problem found, sorted by position; ``str()`` prints them one
    per line, ready for a terminal or an editor's quickfix list.
    """

    def __init__(self, issues: Iterable[ConfigIssue]) -> None:
        self.issues: list[ConfigIssue] = sort_issues(issues)
        super().__init__(format_issues(self.issues))

    def __reduce__(self) -> tuple[type[ConfigError], tuple[list[ConfigIssue]]]:
        # Exception pickling re-calls __init__ with self.args (the message); pass issues.
        return (type(self), (self.issues,))
