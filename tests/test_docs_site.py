"""The documentation site builds with warnings as errors, and the examples of its new pages run."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
# the pages of the site (README, tutorial.md and epsac.md run in test_docs_examples.py)
PAGES = [
    "index.md",
    "installation.md",
    "pipeline.md",
    "paper_figures.md",
    "peers.md",
    "scenarios.md",
    "walk_spec.md",
    "api.md",
]
BLOCKS = [
    pytest.param(code, id=f"{name}-{i}")
    for name in PAGES
    for i, code in enumerate(re.findall(r"```python\n(.*?)```", (DOCS / name).read_text(), re.S))
]


def test_sphinx_build_with_warnings_as_errors(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            "-d",
            str(tmp_path / "doctrees"),
            str(DOCS),
            str(tmp_path / "html"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-5000:]
    html = tmp_path / "html"
    for page in PAGES:
        assert (html / page.replace(".md", ".html")).exists(), page
    api = (html / "api.html").read_text()
    for name in (
        "robust_mpc.bench.run_benchmark",
        "robust_mpc.controllers.Epsac",
        "robust_mpc.walking.generator.CartTableGenerator",
        "robust_mpc.problems.scenario_levels.levels",
    ):
        assert f'id="{name}"' in api, name
    # every existing page is on the site
    for md in DOCS.glob("*.md"):
        assert (html / md.with_suffix(".html").name).exists(), md.name


@pytest.mark.parametrize("code", BLOCKS)
def test_site_example_runs(code):
    exec(compile(code, "<docs>", "exec"), {"__name__": "__docs__"})


def test_there_are_examples_on_the_new_pages():
    assert len(BLOCKS) >= 5


def test_the_scenario_reference_lists_every_key():
    from robust_mpc.bench import SCENARIO_KEYS, SUMMARY_KEYS
    from robust_mpc.problems.scenario_levels import SCHEMA

    text = (DOCS / "scenarios.md").read_text()
    tables = {"scenario": SCENARIO_KEYS, "summary": SUMMARY_KEYS, **SCHEMA.sections}
    tables.update({f"[{path}]": keys for path, keys in SCHEMA.arrays.items()})
    for section, keys in tables.items():
        for key in keys:
            assert f"| `[{section}]` | `{key}` |" in text, (section, key)


def test_every_paper_figure_is_on_the_figures_page():
    text = (DOCS / "paper_figures.md").read_text()
    for n in range(2, 14):
        assert f"| Fig. {n} |" in text, n
        assert re.search(rf"!\[Fig\. {n}\]\(figures/[a-z]+/fig{n}\.png\)", text), n
    for rel in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (DOCS / rel).exists(), rel
