"""Shared fixtures and markers.

Markers (declared in pyproject.toml): ``slow`` (longer studies, CI still runs them),
``browser`` (Debian's chromium), ``physics`` (MuJoCo).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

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
def chromium_path() -> str:
    """Path of Debian's chromium; skips (outside CI) if the browser is not installed."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("chromium is not installed but CI must run the browser tests")
    pytest.skip("chromium is not installed (apt-get install chromium)")
