"""Shared fixtures and markers.

Markers (declared in pyproject.toml): ``slow`` (longer studies, CI still runs them),
``browser`` (Debian's chromium), ``physics`` (MuJoCo).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import matplotlib
import pytest

matplotlib.use("Agg")

ARTIFACTS = Path(
    os.environ.get("ROBUST_MPC_TEST_ARTIFACTS", Path(__file__).parent.parent / "test-artifacts")
)


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """Folder where tests save images and files worth looking at (``test-artifacts/``)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def load_script() -> Callable[[str], ModuleType]:
    """``load_script("random_push_study")``: the file ``scripts/<name>.py`` imported as a
    module (the scripts are not a package)."""

    def load(name: str) -> ModuleType:
        path = Path(__file__).parent.parent / "scripts" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None, path
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    return load


@pytest.fixture(scope="session")
def chromium_path() -> str:
    """Path of Debian's chromium; skips (outside CI) if the browser is not installed."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("chromium is not installed but CI must run the browser tests")
    pytest.skip("chromium is not installed (apt-get install chromium)")
