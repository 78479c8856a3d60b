"""Result sets: rows of a benchmark, the environment, ``results.csv`` / ``results.json``.

Columns starting with ``time_``, ``version.`` or ``env.``, and ``wall_s``, ``worker``,
``git_revision``, ``machine``, ``python``, ``started`` are wall-clock or environment
measurements: the only ones allowed to differ between two runs of the same scenarios and
seeds (:func:`deterministic_rows` drops them).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import ProblemDefinitionError

__all__ = [
    "ENV_PACKAGES",
    "ResultSet",
    "ResultsError",
    "deterministic_rows",
    "environment",
    "read_results",
    "scenario_digest",
    "write_results",
]

#: distributions whose versions :func:`environment` records (when installed)
ENV_PACKAGES = ("numpy", "scipy", "casadi", "mujoco", "pin", "distributed")

#: row columns that are not results of the run (environment, wall time)
NON_DETERMINISTIC_PREFIXES = ("time_", "version.", "env.")
NON_DETERMINISTIC = frozenset({"wall_s", "git_revision", "machine", "worker", "python", "started"})


class ResultsError(ProblemDefinitionError):
    """A results folder or file does not exist or is not a result set of the engine."""


@dataclass(frozen=True)
class ResultSet:
    """Rows of a benchmark (one per run, in run order) and the environment of the launcher.

    Attributes
    ----------
    rows : tuple of dicts (see :func:`robust_mpc.bench.runner.run_benchmark`)
    meta : dict: ``started``, ``backend``, ``workers``, ``scheduler``, ``scenarios`` (files),
        ``metrics`` (the report's columns), ``summaries`` (the scenarios' ``[summary]``
        tables), versions, git revision, machine of the launching process, ``wall_s``
    """

    rows: tuple[dict[str, Any], ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def by_id(self) -> dict[str, dict[str, Any]]:
        """The rows keyed by ``run_id``."""
        return {r["run_id"]: r for r in self.rows}


@functools.lru_cache(maxsize=1)
def environment() -> dict[str, Any]:
    """Versions, git revision and machine of this process (cached)."""
    from importlib import metadata

    from .._version import __version__

    vers = {"version.robust_mpc": __version__, "version.python": platform.python_version()}
    for dist in ENV_PACKAGES:
        try:
            vers[f"version.{dist}"] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    rev = "unknown"
    try:
        here = Path(__file__).resolve().parents[2]
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        if out.returncode == 0:
            rev = out.stdout.strip()
            dirty = subprocess.run(
                ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                timeout=5,
            )
            if dirty.returncode == 0 and dirty.stdout.strip():
                rev += "+dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    cpu = platform.processor() or "?"
    machine = f"{platform.system()} {platform.machine()}, {os.cpu_count()} cpus, {cpu}"
    return {**vers, "git_revision": rev, "machine": machine}


def is_deterministic(column: str) -> bool:
    """Whether a row column is a result of the run (not wall time or environment)."""
    return column not in NON_DETERMINISTIC and not column.startswith(NON_DETERMINISTIC_PREFIXES)


def deterministic_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows without wall-clock times, worker and environment columns: what must be
    identical between a serial, a process-pool and a Dask run of the same scenarios."""
    return [{k: v for k, v in r.items() if is_deterministic(k)} for r in rows]


def scenario_digest(config: Mapping[str, Any]) -> str:
    """A short hash of a validated run configuration (to spot changed scenarios)."""
    return hashlib.sha1(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:10]


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    env = [c for c in cols if c in NON_DETERMINISTIC or c.startswith("version.")]
    return [c for c in cols if c not in env] + env


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def write_results(out: str | os.PathLike[str], results: ResultSet) -> tuple[Path, Path]:
    """Write ``results.csv`` and ``results.json`` into the folder ``out`` (created).

    Returns
    -------
    (csv path, json path)
    """
    d = Path(out)
    if d.exists() and not d.is_dir():
        raise ResultsError(f"{d}: the results folder is a file")
    d.mkdir(parents=True, exist_ok=True)
    cols = _columns(results.rows)
    jpath, cpath = d / "results.json", d / "results.csv"
    doc = {"meta": results.meta, "columns": cols, "rows": list(results.rows)}
    jpath.write_text(json.dumps(doc, indent=1, default=str, allow_nan=True) + "\n")
    with open(cpath, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in results.rows:
            w.writerow([_cell(r.get(c)) for c in cols])
    return cpath, jpath


def results_file(path: str | os.PathLike[str]) -> Path:
    """The ``results.json`` of a folder (or the file itself); :class:`ResultsError` if
    there is none."""
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    if not p.is_file():
        raise ResultsError(
            f"{path}: no results.json (run 'robust-mpc bench run ... --out DIR' first)"
        )
    return p


def read_results(path: str | os.PathLike[str]) -> ResultSet:
    """Read a result set: a folder holding ``results.json``, or the JSON file itself."""
    p = results_file(path)
    try:
        data = json.loads(p.read_text())
        return ResultSet(rows=tuple(data["rows"]), meta=dict(data.get("meta", {})))
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{p}: not a results file of robust-mpc bench ({exc})") from None
