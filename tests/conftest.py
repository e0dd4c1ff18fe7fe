"""Shared fixtures: the plugins (strict) and a helper to run a pipeline file in-process."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))
# every pipeline a test runs checks produced = delivered + dropped and raises if it fails
# (framework/accounting.py; Runner._check_accounting)
os.environ["GRIDFUSE_STRICT_ACCOUNTING"] = "1"

from hypothesis import settings  # noqa: E402

from framework.plugin_manager import Plugins, load_plugins  # noqa: E402

# deterministic property tests: the same examples on every run and machine
settings.register_profile("gridfuse", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("gridfuse")

ROOT = Path(__file__).resolve().parents[1]
PIPELINES = ROOT / "pipelines"


@pytest.fixture(scope="session")
def plugins() -> Plugins:
    return load_plugins(strict=True)
