"""Packaging: the installed layout, the console command, the pyproject package list."""

from __future__ import annotations

import subprocess
import sys

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]
from pathlib import Path

import robust_mpc

ROOT = Path(__file__).resolve().parent.parent


def test_problems_and_robots_import_inside_the_library_namespace():
    import robust_mpc.problems
    import robust_mpc.robots

    assert Path(robust_mpc.problems.__file__).resolve().parent == ROOT / "problems"
    assert Path(robust_mpc.robots.__file__).resolve().parent == ROOT / "robots"


def test_every_package_directory_is_listed_in_pyproject():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    roots = {
        "robust_mpc": ROOT / "robust_mpc",
        "robust_mpc.problems": ROOT / "problems",
        "robust_mpc.robots": ROOT / "robots",
    }
    found = set()
    for prefix, folder in roots.items():
        for init in folder.rglob("__init__.py"):
            rel = init.parent.relative_to(folder).parts
            found.add(".".join((prefix, *rel)) if rel else prefix)
    assert found - listed == set(), (
        f"packages missing from pyproject.toml: {sorted(found - listed)}"
    )


def test_library_never_imports_problems_robots_or_scripts():
    offenders = []
    for path in (ROOT / "robust_mpc").rglob("*.py"):
        if path.parent.name == "commands" or path.name == "cli.py":
            continue  # the application layer may reach problems/ and robots/
        text = path.read_text()
        for bad in (
            "robust_mpc.problems",
            "robust_mpc.robots",
            "import problems",
            "import robots",
            "from problems",
            "from robots",
            "import scripts",
            "from scripts",
        ):
            if bad in text:
                offenders.append(f"{path.relative_to(ROOT)}: {bad}")
    assert offenders == []


def test_console_command_help_and_version():
    out = subprocess.run(
        [sys.executable, "-m", "robust_mpc.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == f"robust-mpc {robust_mpc.__version__}"
    out = subprocess.run(
        [sys.executable, "-m", "robust_mpc.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "usage: robust-mpc" in out.stdout
