"""Shared fixtures: the plugins (strict) and a helper to run a pipeline file in-process."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))

from framework.plugin_manager import Plugins, load_plugins  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PIPELINES = ROOT / "pipelines"


@pytest.fixture(scope="session")
def plugins() -> Plugins:
    return load_plugins(strict=True)
