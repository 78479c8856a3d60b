"""Every ```python block of the README and of docs/tutorial.md runs."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
ROOT = Path(__file__).resolve().parent.parent
FILES = [ROOT / "README.md", ROOT / "docs" / "tutorial.md", ROOT / "docs" / "epsac.md"]
BLOCKS = [
    pytest.param(code, id=f"{path.name}-{i}")
    for path in FILES
    for i, code in enumerate(re.findall(r"```python\n(.*?)```", path.read_text(), re.S))
]


@pytest.mark.parametrize("code", BLOCKS)
def test_documentation_example_runs(code):
    exec(compile(code, "<docs>", "exec"), {"__name__": "__docs__"})


def test_there_are_examples():
    assert len(BLOCKS) >= 8
