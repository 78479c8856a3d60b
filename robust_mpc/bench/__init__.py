"""Declarative benchmarks: scenario files, sweeps, runners, results, reports.

A *scenario* is a TOML file (or a dict of the same shape): the engine's ``[scenario]``
section (name, description, level, seed, tags, sweep mode), the client's sections, an
optional ``[summary]`` and an optional ``[sweep]``. The engine knows no section of its
own beyond these: a client describes its sections with a :class:`Schema` of
:class:`Key` entries (carried by its :class:`Level` objects or passed as ``schema=``),
and :func:`parse_scenario` / :func:`load_scenario` validate a scenario once, with
messages that name the key, what was expected and what was received (and "did you mean"
for a misspelled name).

A *level* runs one validated scenario (a plain nested dict) and returns a flat dict of
metrics; :func:`run_benchmark` runs every point of every sweep serially, on a process
pool or on a Dask cluster and returns a :class:`ResultSet`, one row per run.
:func:`write_results` / :func:`read_results` store it as ``results.csv`` and
``results.json``; :func:`render_report` writes ``report.md``, ``report.html`` and plots
of the level's :class:`Metric` columns; :func:`compare_results` tabulates the change
between two result sets.

The modules: :mod:`~robust_mpc.bench.schema` (keys and validation),
:mod:`~robust_mpc.bench.sweeps` (scenarios, sweeps, overrides),
:mod:`~robust_mpc.bench.levels`, :mod:`~robust_mpc.bench.runner`,
:mod:`~robust_mpc.bench.results` and :mod:`~robust_mpc.bench.report`.
"""

from __future__ import annotations

from .levels import Level, as_levels
from .report import Metric, compare_results, render_report, report_metrics, threshold_table
from .results import (
    ResultsError,
    ResultSet,
    deterministic_rows,
    environment,
    read_results,
    scenario_digest,
    write_results,
)
from .runner import BACKENDS, BackendError, check_backend, run_benchmark
from .schema import (
    SCENARIO_KEYS,
    SUMMARY_KEYS,
    Key,
    OverrideError,
    ScenarioError,
    ScenarioNotFoundError,
    Schema,
    as_schema,
    validate_config,
)
from .sweeps import (
    Run,
    Scenario,
    apply_overrides,
    expand,
    load_scenario,
    parse_overrides,
    parse_scenario,
    read_toml,
)

__all__ = [
    "BACKENDS",
    "SCENARIO_KEYS",
    "SUMMARY_KEYS",
    "BackendError",
    "Key",
    "Level",
    "Metric",
    "OverrideError",
    "ResultSet",
    "ResultsError",
    "Run",
    "Scenario",
    "ScenarioError",
    "ScenarioNotFoundError",
    "Schema",
    "apply_overrides",
    "as_levels",
    "as_schema",
    "check_backend",
    "compare_results",
    "deterministic_rows",
    "environment",
    "expand",
    "load_scenario",
    "parse_overrides",
    "parse_scenario",
    "read_results",
    "read_toml",
    "render_report",
    "report_metrics",
    "run_benchmark",
    "scenario_digest",
    "threshold_table",
    "validate_config",
    "write_results",
]
