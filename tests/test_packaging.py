"""Packaging: the installed layout, the console command, the pyproject package list."""

from __future__ import annotations

import ast
import os
import re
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


def _imported_modules(path: Path, package: str) -> set[str]:
    """Absolute names of the modules a file imports (relative imports resolved)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            names.add(mod)
            names.update(f"{mod}.{alias.name}" for alias in node.names)
    return names


def test_imported_modules_resolve_relative_imports():
    # the check below must see `from ..problems import x` as well as the absolute form
    f = ROOT / "robust_mpc" / "commands" / "walk.py"
    assert "robust_mpc.problems.coman_walk" in _imported_modules(f, "robust_mpc.commands")


def test_library_never_imports_problems_robots_or_scripts():
    offenders = []
    for path in (ROOT / "robust_mpc").rglob("*.py"):
        if path.parent.name == "commands" or path.name == "cli.py":
            continue  # the application layer may reach problems/ and robots/
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        package = ".".join(parts if rel.name == "__init__" else parts[:-1])
        for mod in _imported_modules(path, package):
            top = mod.split(".")
            if top[0] in ("problems", "robots", "scripts") or top[:2] in (
                ["robust_mpc", "problems"],
                ["robust_mpc", "robots"],
            ):
                offenders.append(f"{rel}: {mod}")
    assert offenders == []


def test_the_test_extra_holds_the_gates_and_the_walking_extra_only_the_walk():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]

    def names(extra: str) -> set[str]:
        return {re.split(r"[\[<>=!~; ]", req, maxsplit=1)[0].lower() for req in extras[extra]}

    assert {"pytest", "ruff", "mypy"} <= names("test")
    assert names("walking").isdisjoint({"dask", "sphinx", "myst-parser", "pytest"})


def test_the_walk_runs_without_the_bench_docs_and_test_extras(tmp_path):
    # the quick start installs robust-mpc[walking] only: `robust-mpc walk` must not import
    # Dask, Sphinx, MyST or the test tools (made unimportable in this process)
    blocked = ["dask", "distributed", "sphinx", "myst_parser", "pytest", "hypothesis"]
    # a finder that refuses them (not sys.modules[name] = None: scipy tests "sphinx" in
    # sys.modules to detect a documentation build)
    code = (
        "import sys\n"
        "class Refuse:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        f"        if name.split('.')[0] in {blocked!r}:\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
        "sys.meta_path.insert(0, Refuse())\n"
        "from robust_mpc.cli import main\n"
        "sys.exit(main(['walk', '--out', sys.argv[1], '--plant.duration', '0.3', '--no-html']))\n"
    )
    out = tmp_path / "walk"
    proc = subprocess.run(
        [sys.executable, "-c", code, str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "metrics.json").is_file()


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
