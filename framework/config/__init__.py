"""Configuration: safe YAML reading and pydantic validation with FILE:LINE:COL errors.

``load(Model, path)`` reads a YAML file safely (see ``yaml_source`` for what is rejected and
the YAML 1.1 gotchas kept) and validates it; every problem is a ``ConfigIssue`` printed as
``FILE:LINE:COL: dotted.path: message`` inside one ``ConfigError``.
"""

from .errors import ConfigError, ConfigIssue, format_issues
from .loader import load, validate
from .yaml_source import DEFAULT_MAX_NODES, Located, YamlDocument, read_yaml

__all__ = [
    "DEFAULT_MAX_NODES",
    "ConfigError",
    "ConfigIssue",
    "Located",
    "YamlDocument",
    "format_issues",
    "load",
    "read_yaml",
    "validate",
]
