"""Declarative walking benchmarks: scenario files, sweeps, runners, results, reports.

A *scenario* is a TOML file (or a dict of the same shape) that says what to walk and how:
the robot, the gait, the plant mismatch, the disturbances (pushes), the controller (EPSAC,
Robust EPSAC or preview control, with ``N2``, ``Nu``, the base input ``u_base``, the move
parameterisation, the constraints and the QP back-end) and the simulation level
(``"cart-table"`` or ``"physics"``). :func:`load_scenario` / :func:`parse_scenario`
validate it once, with messages that name the key, what was expected and what was
received; a ``[sweep]`` table turns one scenario into several runs (lists or ranges of
values, a Cartesian product or a zip).

This module is generic: it never imports the problems or the robots packages. The
application layer hands :func:`run_benchmark` a registry of *levels*: ``name -> callable``
(or :class:`Level`), where the callable takes the validated scenario of one run (a plain
nested dict, see :data:`SCHEMA`) and returns a flat dict of metrics. The standard metric
names the report knows are in :data:`REPORT_METRICS`; metrics whose names start with
``time_`` are wall-clock measurements (they are the only ones allowed to differ between
two runs of the same scenario and seed).

Runs are independent: :func:`run_benchmark` runs them serially, on a local process pool
(default) or on a Dask distributed cluster (``scheduler="tcp://..."`` or ``"local"`` for a
:class:`distributed.LocalCluster`), all through the same ``concurrent.futures`` code path,
and returns the rows in run order whatever the back-end.

Results (:func:`write_results`, :func:`read_results`): ``results.csv`` and
``results.json`` (rows plus the environment: versions, git revision, machine) in one
folder; :func:`render_report` writes ``report.md``, ``report.html`` and plots;
:func:`compare_results` tabulates the change between two result sets.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import csv
import datetime
import difflib
import functools
import hashlib
import html
import itertools
import json
import math
import multiprocessing
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .exceptions import ProblemDefinitionError

__all__ = [
    "BACKENDS",
    "REPORT_METRICS",
    "SCHEMA",
    "Level",
    "Run",
    "ResultSet",
    "Scenario",
    "ScenarioError",
    "compare_results",
    "deterministic_rows",
    "environment",
    "expand",
    "load_scenario",
    "parse_scenario",
    "read_results",
    "render_report",
    "scenario_digest",
    "run_benchmark",
    "write_results",
]

#: execution back-ends of :func:`run_benchmark`
BACKENDS = ("serial", "process", "dask")


class ScenarioError(ProblemDefinitionError):
    """A scenario file or dict is not valid (a :class:`ValueError`); the message names the key."""


# ---------------------------------------------------------------------------------------
# schema
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Key:
    """One key of a scenario section.

    Attributes
    ----------
    kind : ``"str"``, ``"int"``, ``"float"``, ``"bool"``, ``"str-list"`` or ``"vec2"``
    default : value when the key is absent (``None``: the level's own default)
    doc : one line, with the unit
    choices : allowed values (strings), or None
    low, high : bounds of numbers; ``low_open`` makes the lower bound strict
    required : the key must be given
    """

    kind: str
    default: Any
    doc: str
    choices: tuple[str, ...] | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    required: bool = False


_K = Key
#: section -> key -> :class:`Key`. ``None`` defaults mean "the level's default".
SCHEMA: dict[str, dict[str, Key]] = {
    "scenario": {
        "name": _K(
            "str", None, "unique name of the scenario (rows are keyed by it)", required=True
        ),
        "description": _K("str", "", "one line for the report"),
        "level": _K(
            "str",
            "cart-table",
            "simulation level: a registered level name ('cart-table', 'physics')",
        ),
        "seed": _K("int", 0, "seed of every random element of the run (noise)", low=0),
        "tags": _K("str-list", [], "labels, e.g. 'paper', 'best', 'baseline'"),
        "sweep_mode": _K("str", "product", "how [sweep] lists combine", choices=("product", "zip")),
    },
    "robot": {
        "name": _K("str", "coman", "robot of the registry"),
        "mass": _K(
            "float",
            None,
            "robot mass the pushes act on [kg] (None: the robot's)",
            low=0.0,
            low_open=True,
        ),
    },
    "gait": {
        "n_steps": _K("int", 10, "advancing steps of the plan", low=1, high=200),
        "step_length": _K("float", 0.25, "[m]", low=-0.5, high=0.6),
        "step_width": _K(
            "float",
            None,
            "distance between the feet [m] (None: the level's)",
            low=0.0,
            low_open=True,
            high=0.6,
        ),
        "step_cycle": _K("float", 0.6, "duration of one step [s]", low=0.1, high=5.0),
        "double_support_fraction": _K(
            "float", 0.25, "share of the cycle in double support", low=0.0, low_open=True, high=0.9
        ),
    },
    "plant": {
        "zc": _K(
            "float",
            None,
            "plant COM height [m] (None: the model's: no mismatch)",
            low=0.0,
            low_open=True,
            high=2.0,
        ),
        "mass_scale": _K(
            "float",
            1.0,
            "plant mass / robot mass (pushes act on it)",
            low=0.0,
            low_open=True,
            high=10.0,
        ),
    },
    "controller": {
        "type": _K("str", "epsac", "gait generator", choices=("epsac", "robust-epsac", "preview")),
        "N2": _K("int", 400, "prediction horizon [samples]", low=1, high=5000),
        "Nu": _K("int", 10, "number of moves", low=1, high=400),
        "Ts": _K("float", 0.005, "sampling period [s]", low=0.0, low_open=True, high=0.1),
        "model_zc": _K(
            "float",
            None,
            "COM height of the prediction model [m] (None: level's)",
            low=0.0,
            low_open=True,
            high=2.0,
        ),
        "base": _K(
            "str", None, "base input u_base (None: level's)", choices=("hold", "shifted", "preview")
        ),
        "parameterization": _K(
            "str",
            None,
            "moves U (None: the paper's pulses + held step)",
            choices=("epsac", "blocking", "laguerre"),
        ),
        "blocking_growth": _K("float", 1.7, "MoveBlocking.spread growth", low=1.0, high=5.0),
        "laguerre_pole": _K("float", 0.98, "Laguerre pole a", low=0.0, low_open=True, high=0.9999),
        "saturation": _K(
            "str", None, "per-sample saturation (None: level's)", choices=("none", "eq16")
        ),
        "zmp_bounds": _K(
            "str",
            None,
            "soft ZMP rows in the QP (None: level's)",
            choices=("none", "support", "reference"),
        ),
        "bound_rows": _K("int", None, "bound only the first predicted samples (None: all)", low=1),
        "terminal": _K("str", None, "terminal row (None: level's)", choices=("none", "dcm")),
        "alpha": _K("float", None, "reference filter (None: 0)", low=0.0, high=0.9999),
        "structure": _K(
            "str", None, "model structure (None: realigned)", choices=("realigned", "independent")
        ),
        "backend": _K(
            "str",
            None,
            "QP back-end (None: qpoases)",
            choices=("qpoases", "osqp", "daqp", "proxqp", "hpipm", "highs", "qrqp"),
        ),
    },
    "disturbance": {
        "measurement_noise": _K(
            "float",
            0.0,
            "std of white noise on the measured COM position [m] (seeded by scenario.seed)",
            low=0.0,
            high=0.1,
        ),
    },
    "push": {  # the tables of [[disturbance.pushes]]
        "time": _K("float", None, "arrival time [s]", low=0.0, required=True),
        "kind": _K(
            "str",
            "impulse",
            "'impulse' (impulse given) or 'projectile' (mass x speed)",
            choices=("impulse", "projectile"),
        ),
        "impulse": _K("float", None, "impulse [N s] (kind='impulse')", low=0.0),
        "speed": _K("float", 11.0, "projectile speed [m/s]", low=0.0),
        "mass": _K("float", 0.5, "projectile mass [kg]", low=0.0, low_open=True),
        "direction": _K("vec2", [1.0, 0.0], "horizontal direction (+x: from behind)"),
        "height": _K(
            "float",
            None,
            "height of the hit [m] (None: the middle of the torso)",
            low=0.0,
            low_open=True,
        ),
    },
    "simulation": {
        "duration": _K(
            "float", None, "simulated time [s] (None: the whole plan)", low=0.0, low_open=True
        ),
        "divergence": _K(
            "float",
            1.0,
            "cart-table: stop when the ZMP error exceeds it [m]",
            low=0.0,
            low_open=True,
        ),
        "step_adaptation": _K("bool", True, "physics: DCM step adaptation"),
    },
}
#: sections a scenario may contain
SECTIONS = (*[s for s in SCHEMA if s != "push"], "sweep")

#: the metrics the report and ``compare`` show: key -> (header, scale, format)
REPORT_METRICS: dict[str, tuple[str, float, str]] = {
    "tracking_rms_mm": ("ZMP/CoP RMS [mm]", 1.0, "{:.2f}"),
    "tracking_max_mm": ("max err [mm]", 1.0, "{:.1f}"),
    "support_violation_max_mm": ("outside polygon [mm]", 1.0, "{:.1f}"),
    "survived": ("survived", 1.0, "{}"),
    "push_impulse_Ns": ("push [N s]", 1.0, "{:.2f}"),
    "time_step_median_ms": ("step median [ms]", 1.0, "{:.3f}"),
    "time_step_p99_ms": ("step p99 [ms]", 1.0, "{:.3f}"),
}

#: row columns that are not results of the simulation (environment, wall time)
_NON_DETERMINISTIC_PREFIXES = ("time_", "version.", "env.")
_NON_DETERMINISTIC = {"wall_s", "git_revision", "machine", "worker", "python", "started"}


def _fail(source: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{source}: {msg}")


def _suggest(key: str, known: Iterable[str]) -> str:
    names = {k.lower(): k for k in known}
    close = difflib.get_close_matches(str(key).lower(), list(names), n=1, cutoff=0.5)
    return f"; did you mean {names[close[0]]!r}?" if close else ""


def _check_value(source: str, where: str, spec: Key, value: Any) -> Any:
    """Return the normalised value or raise a :class:`ScenarioError` naming ``where``."""
    kind = spec.kind
    if value is None:
        if spec.required:
            raise _fail(source, f"{where} is required")
        return None
    if kind == "str":
        if not isinstance(value, str):
            raise _fail(source, f"{where} must be a string (got {value!r})")
        if spec.choices is not None and value not in spec.choices:
            raise _fail(
                source,
                f"{where} must be one of {', '.join(map(repr, spec.choices))} "
                f"(got {value!r}){_suggest(value, spec.choices)}",
            )
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise _fail(source, f"{where} must be true or false (got {value!r})")
        return value
    if kind == "str-list":
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise _fail(source, f"{where} must be a list of strings (got {value!r})")
        return list(value)
    if kind == "vec2":
        ok = (
            isinstance(value, (list, tuple))
            and len(value) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        )
        if not ok or not all(math.isfinite(v) for v in value):
            raise _fail(source, f"{where} must be a list of two numbers (got {value!r})")
        if math.hypot(*value) == 0.0:
            raise _fail(source, f"{where} must not be the zero vector (got {value!r})")
        return [float(v) for v in value]
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise _fail(source, f"{where} must be an integer (got {value!r})")
    elif kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(source, f"{where} must be a number (got {value!r})")
        value = float(value)
        if not math.isfinite(value):
            raise _fail(source, f"{where} must be finite (got {value!r})")
    else:  # pragma: no cover - schema error
        raise AssertionError(kind)
    lo, hi = spec.low, spec.high
    bad_low = lo is not None and (value <= lo if spec.low_open else value < lo)
    bad_high = hi is not None and value > hi
    if bad_low or bad_high:
        lo_s = "" if lo is None else (f"> {lo:g}" if spec.low_open else f">= {lo:g}")
        hi_s = "" if hi is None else f"<= {hi:g}"
        rng = " and ".join(s for s in (lo_s, hi_s) if s)
        raise _fail(source, f"{where} must be {rng} (got {value!r})")
    return value


def _check_section(
    source: str, section: str, table: Any, where: str | None = None
) -> dict[str, Any]:
    where = where or section
    spec = SCHEMA[section]
    if not isinstance(table, Mapping):
        raise _fail(source, f"[{where}] must be a table (got {table!r})")
    out: dict[str, Any] = {}
    extra = set(table) - set(spec)
    if section == "disturbance":
        extra.discard("pushes")
    for key in sorted(extra):
        raise _fail(
            source,
            f"unknown key {key!r} in [{where}] (known: {', '.join(sorted(spec))})"
            f"{_suggest(key, spec)}",
        )
    for key, ks in spec.items():
        out[key] = _check_value(
            source, f"{where}.{key}", ks, copy.deepcopy(table.get(key, ks.default))
        )
    return out


def _check_pushes(source: str, pushes: Any) -> list[dict[str, Any]]:
    if not isinstance(pushes, list):
        raise _fail(
            source,
            f"disturbance.pushes must be an array of tables ([[disturbance.pushes]]) "
            f"(got {pushes!r})",
        )
    out = []
    for i, p in enumerate(pushes):
        q = _check_section(source, "push", p, where=f"disturbance.pushes.{i}")
        if q["kind"] == "impulse" and q["impulse"] is None:
            raise _fail(source, f"disturbance.pushes.{i}.impulse is required for kind='impulse'")
        if q["kind"] == "projectile" and q["impulse"] is not None:
            raise _fail(
                source,
                f"disturbance.pushes.{i}.impulse must not be given for "
                f"kind='projectile' (the impulse is mass x speed)",
            )
        out.append(q)
    times = [p["time"] for p in out]
    if times != sorted(times):
        raise _fail(source, f"disturbance.pushes must be in time order (got times {times})")
    return out


def _check_cross(source: str, d: dict[str, Any]) -> None:
    c = d["controller"]
    if c["Nu"] > c["N2"]:
        raise _fail(
            source, f"controller.Nu must satisfy 1 <= Nu <= N2 (got Nu={c['Nu']}, N2={c['N2']})"
        )
    if c["type"] == "robust-epsac" and c["parameterization"] not in (None, "epsac"):
        raise _fail(
            source,
            "controller.parameterization must be 'epsac' for type='robust-epsac' "
            f"(the eq. 12 map needs the paper's moves; got {c['parameterization']!r})",
        )
    if c["bound_rows"] is not None and c["bound_rows"] > c["N2"]:
        raise _fail(
            source,
            f"controller.bound_rows must be <= N2 (got bound_rows={c['bound_rows']}, N2={c['N2']})",
        )
    if c["type"] == "preview":
        for k in (
            "base",
            "parameterization",
            "saturation",
            "zmp_bounds",
            "terminal",
            "bound_rows",
            "alpha",
            "structure",
            "backend",
        ):
            if c[k] is not None:
                raise _fail(
                    source, f"controller.{k} does not apply to type='preview' (got {c[k]!r})"
                )


# ---------------------------------------------------------------------------------------
# scenarios and sweeps
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes
    ----------
    name : str, ``[scenario] name``
    config : dict, every section with every key (defaults filled in), without the sweep
    sweep : tuple of ``(dotted path, values)``, in file order
    sweep_mode : ``"product"`` or ``"zip"``
    source : where it came from (file path or ``"<dict>"``)
    """

    name: str
    config: dict[str, Any]
    sweep: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    sweep_mode: str = "product"
    source: str = "<dict>"

    @property
    def level(self) -> str:
        return str(self.config["scenario"]["level"])

    def runs(self) -> list[Run]:
        """The runs of the sweep (one run without a sweep); see :func:`expand`."""
        return expand(self)


@dataclass(frozen=True)
class Run:
    """One point of a scenario's sweep.

    Attributes
    ----------
    scenario : the scenario name
    run_id : ``name`` or ``name[path=value,...]``, unique in a benchmark
    params : dict, dotted path -> value of this sweep point
    config : the full validated scenario of this run
    source : the scenario's file
    """

    scenario: str
    run_id: str
    params: dict[str, Any]
    config: dict[str, Any]
    source: str = "<dict>"

    @property
    def level(self) -> str:
        return str(self.config["scenario"]["level"])

    @property
    def seed(self) -> int:
        return int(self.config["scenario"]["seed"])


def _validate_config(data: Mapping[str, Any], source: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise _fail(source, f"a scenario must be a table (got {type(data).__name__})")
    for sec in data:
        if sec not in SECTIONS:
            raise _fail(
                source,
                f"unknown section [{sec}] (known: {', '.join(SECTIONS)}){_suggest(sec, SECTIONS)}",
            )
    if "scenario" not in data:
        raise _fail(source, "the [scenario] section with at least 'name' is required")
    out: dict[str, Any] = {}
    for sec in SCHEMA:
        if sec == "push":
            continue
        out[sec] = _check_section(source, sec, data.get(sec, {}))
    out["disturbance"]["pushes"] = _check_pushes(
        source, (data.get("disturbance") or {}).get("pushes", [])
    )
    if not out["scenario"]["name"].strip():
        raise _fail(source, "scenario.name must not be empty")
    _check_cross(source, out)
    return out


def _range_values(source: str, path: str, spec: Mapping[str, Any]) -> list[Any]:
    keys = set(spec)
    allowed = {"start", "stop", "step", "num"}
    if keys - allowed:
        bad = sorted(keys - allowed)[0]
        raise _fail(
            source,
            f"unknown key {bad!r} in the range of sweep {path!r} "
            f"(a range is {{start, stop, step}} or {{start, stop, num}})",
        )
    if not {"start", "stop"} <= keys or len(keys & {"step", "num"}) != 1:
        raise _fail(
            source,
            f"the range of sweep {path!r} needs start, stop and exactly one of "
            f"step or num (got {dict(spec)!r})",
        )
    start, stop = spec["start"], spec["stop"]
    for k in keys:
        v = spec[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _fail(source, f"sweep {path!r}: {k} must be a number (got {v!r})")
    if "num" in spec:
        num = spec["num"]
        if not isinstance(num, int) or num < 1:
            raise _fail(source, f"sweep {path!r}: num must be an integer >= 1 (got {num!r})")
        if num == 1:
            return [start]
        vals = [start + (stop - start) * i / (num - 1) for i in range(num)]
    else:
        step = spec["step"]
        if step == 0 or (stop - start) * step < 0:
            raise _fail(
                source,
                f"sweep {path!r}: step must be non-zero and go from start to stop "
                f"(got start={start!r}, stop={stop!r}, step={step!r})",
            )
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > 10000:
            raise _fail(source, f"sweep {path!r} has {n} values (at most 10000)")
        vals = [start + i * step for i in range(n)]
    if all(isinstance(spec[k], int) for k in keys if k != "num"):
        return [int(round(v)) for v in vals]
    return [float(round(v, 12)) for v in vals]


def _flatten_sweep(source: str, table: Any, prefix: str = "") -> list[tuple[str, list[Any]]]:
    if not isinstance(table, Mapping):
        raise _fail(source, f"[sweep] must be a table of 'section.key' = [values] (got {table!r})")
    out: list[tuple[str, list[Any]]] = []
    for key, val in table.items():
        path = f"{prefix}{key}"
        if isinstance(val, list):
            if not val:
                raise _fail(source, f"sweep {path!r} has no values")
            out.append((path, list(val)))
        elif isinstance(val, Mapping) and "start" in val:
            out.append((path, _range_values(source, path, val)))
        elif isinstance(val, Mapping):
            out.extend(_flatten_sweep(source, val, prefix=f"{path}."))
        else:
            raise _fail(
                source,
                f"sweep {path!r} must be a list of values or a range "
                f"{{start, stop, step|num}} (got {val!r})",
            )
    return out


def _set_path(source: str, data: dict[str, Any], path: str, value: Any) -> None:
    parts = path.split(".")
    if parts[0] == "sweep" or parts[0] not in SECTIONS:
        raise _fail(
            source,
            f"sweep {path!r}: unknown section {parts[0]!r} (known: "
            f"{', '.join(s for s in SECTIONS if s != 'sweep')}){_suggest(parts[0], SECTIONS)}",
        )
    if parts[:2] == ["scenario", "name"]:
        raise _fail(source, "sweep 'scenario.name' is not allowed (the name keys the rows)")
    node: Any = data
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise _fail(
                    source,
                    f"sweep {path!r}: {'.'.join(parts[:i])} has no item {p!r} ({len(node)} given)",
                )
            node = node[int(p)]
        else:
            nxt = parts[i + 1]
            if nxt.isdigit() and not isinstance(node.get(p), list):
                raise _fail(
                    source,
                    f"sweep {path!r}: {'.'.join(parts[: i + 1])} has no item {nxt!r} (0 given)",
                )
            if p not in node or not isinstance(node[p], (dict, list)):
                node[p] = {}
            node = node[p]
    last = parts[-1]
    if isinstance(node, list):
        raise _fail(source, f"sweep {path!r} must name a key, not an item")
    if (
        len(parts) == 2
        and last not in SCHEMA.get(parts[0], {})
        and not (parts == ["disturbance", "pushes"])
    ):
        raise _fail(
            source,
            f"sweep {path!r}: unknown key {last!r} in [{parts[0]}] "
            f"(known: {', '.join(sorted(SCHEMA[parts[0]]))}){_suggest(last, SCHEMA[parts[0]])}",
        )
    node[last] = value


def parse_scenario(
    data: Mapping[str, Any], *, source: str = "<dict>", levels: Mapping[str, Any] | None = None
) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML).

    Parameters
    ----------
    data : mapping of sections (see :data:`SCHEMA`) plus an optional ``sweep`` table
    source : name used in error messages (the file)
    levels : registry of levels; when given, ``scenario.level`` must be one of them and the
        level's own check (:attr:`Level.check`) runs on every sweep point

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        naming the section and key, the expected value and the value received
    """
    raw = copy.deepcopy(dict(data)) if isinstance(data, Mapping) else data
    if not isinstance(raw, dict):
        raise _fail(source, f"a scenario must be a table (got {type(data).__name__})")
    sweep_table = raw.pop("sweep", {})
    base = _validate_config(raw, source)
    sweep = _flatten_sweep(source, sweep_table)
    mode = base["scenario"]["sweep_mode"]
    if mode == "zip" and len({len(v) for _, v in sweep}) > 1:
        lens = ", ".join(f"{p}: {len(v)}" for p, v in sweep)
        raise _fail(source, f"sweep_mode='zip' needs lists of equal length (got {lens})")
    sc = Scenario(
        name=base["scenario"]["name"],
        config=base,
        sweep=tuple((p, tuple(v)) for p, v in sweep),
        sweep_mode=mode,
        source=source,
    )
    # validate every sweep point now, and the level
    runs = _expand(sc, raw)
    if levels is not None:
        reg = _levels(levels)
        for r in runs:
            lv = r.config["scenario"]["level"]
            if lv not in reg:
                raise _fail(
                    source,
                    f"scenario.level must be one of {', '.join(map(repr, reg))} "
                    f"(got {lv!r}){_suggest(lv, reg)}",
                )
            if reg[lv].check is not None:
                try:
                    reg[lv].check(r.config)
                except ScenarioError:
                    raise
                except ProblemDefinitionError as exc:
                    where = f" (sweep point {r.run_id})" if r.params else ""
                    raise _fail(source, f"{exc}{where}") from None
    object.__setattr__(sc, "_raw", raw)
    return sc


def _format_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ",".join(_format_value(x) for x in v) + "]"
    return str(v)


def _expand(sc: Scenario, raw: dict[str, Any]) -> list[Run]:
    names = [p for p, _ in sc.sweep]
    values = [v for _, v in sc.sweep]
    if not names:
        points: list[tuple[Any, ...]] = [()]
    elif sc.sweep_mode == "zip":
        points = list(zip(*values, strict=True))
    else:
        points = list(itertools.product(*values))
    runs = []
    for pt in points:
        data = copy.deepcopy(raw)
        for path, v in zip(names, pt, strict=True):
            _set_path(sc.source, data, path, copy.deepcopy(v))
        params = dict(zip(names, pt, strict=True))
        label = ",".join(f"{k}={_format_value(v)}" for k, v in params.items())
        try:
            cfg = _validate_config(data, sc.source)
        except ScenarioError as exc:
            raise ScenarioError(f"{exc} (sweep point {label})") from None
        rid = f"{sc.name}[{label}]" if label else sc.name
        runs.append(Run(scenario=sc.name, run_id=rid, params=params, config=cfg, source=sc.source))
    return runs


def expand(scenario: Scenario) -> list[Run]:
    """The runs of a scenario: one per point of its sweep (Cartesian product or zip)."""
    raw = getattr(scenario, "_raw", None)
    if raw is None:
        raw = copy.deepcopy(scenario.config)
    return _expand(scenario, raw)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError as exc:  # pragma: no cover
            raise ScenarioError(
                f"{path}: reading TOML on Python 3.10 needs tomli (pip install tomli)"
            ) from exc
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None


def load_scenario(
    path: str | os.PathLike[str], *, levels: Mapping[str, Any] | None = None
) -> Scenario:
    """Read and validate one TOML scenario file (see :func:`parse_scenario`)."""
    p = Path(path)
    return parse_scenario(_read_toml(p), source=str(p), levels=levels)


# ---------------------------------------------------------------------------------------
# levels and runners
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Level:
    """A simulation level: how to run one validated scenario.

    Attributes
    ----------
    name : str, the value of ``scenario.level``
    run : callable ``run(config) -> dict`` of flat metrics (numbers, booleans, strings);
        must be picklable by reference (a module-level function) for the pool and Dask
    check : callable ``check(config)`` raising :class:`ProblemDefinitionError` for what the
        level cannot do (called at validation), or None
    description : one line
    """

    name: str
    run: Callable[[dict[str, Any]], dict[str, Any]]
    check: Callable[[dict[str, Any]], None] | None = None
    description: str = ""


def _levels(levels: Mapping[str, Any]) -> dict[str, Level]:
    out = {}
    for name, lv in levels.items():
        if isinstance(lv, Level):
            out[name] = lv
        elif callable(lv):
            out[name] = Level(name=name, run=lv)
        else:
            raise ProblemDefinitionError(
                f"level {name!r} must be a Level or a callable (got {lv!r})"
            )
    return out


@functools.lru_cache(maxsize=1)
def environment() -> dict[str, Any]:
    """Versions, git revision and machine of this process (cached)."""
    from importlib import metadata

    from ._version import __version__

    vers = {"version.robust_mpc": __version__, "version.python": platform.python_version()}
    for dist in ("numpy", "scipy", "casadi", "mujoco", "pin", "distributed"):
        try:
            vers[f"version.{dist}"] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    rev = "unknown"
    try:
        here = Path(__file__).resolve().parent.parent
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
    machine = f"{platform.system()} {platform.machine()}, {os.cpu_count()} cpus, {platform.processor() or '?'}"
    return {**vers, "git_revision": rev, "machine": machine}


def _scalar(v: Any) -> Any:
    """Numbers, booleans, strings and None as they are; numpy scalars unwrapped."""
    if hasattr(v, "item") and not isinstance(v, (str, bytes)) and getattr(v, "ndim", 1) == 0:
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else (math.inf if v > 0 else -math.inf)
    return v


def _execute(
    run: Run, fn: Callable[[dict[str, Any]], dict[str, Any]], index: int
) -> dict[str, Any]:
    """Run one scenario point in this process (on a worker): one row."""
    row: dict[str, Any] = {
        "run": index,
        "run_id": run.run_id,
        "scenario": run.scenario,
        "level": run.level,
        "seed": run.seed,
        "file": Path(run.source).name,
        "params": json.dumps(run.params, sort_keys=True),
        "config_digest": scenario_digest(run.config),
    }
    for k, v in run.params.items():
        row[f"param.{k}"] = v
    t0 = time.perf_counter()
    try:
        metrics = fn(copy.deepcopy(run.config))
        if not isinstance(metrics, Mapping):
            raise TypeError(f"level {run.level!r} returned {type(metrics).__name__}, not a dict")
        row["status"], row["error"] = "ok", ""
        for k, v in metrics.items():
            row[str(k)] = (
                _scalar(v)
                if not isinstance(v, (list, dict, tuple))
                else json.loads(json.dumps(v, default=float))
            )
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crash
        row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{platform.node()}:{os.getpid()}"
    row.update(environment())
    return row


class _SerialExecutor(cf.Executor):
    """``concurrent.futures`` interface, in this process, one call at a time (on submit)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001
            fut.set_exception(exc)
        return fut


class _DaskExecutor:
    """A Dask ``Client`` (to ``address`` or a new ``LocalCluster``) as a ``concurrent.futures`` executor."""

    def __init__(self, address: str, workers: int | None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ModuleNotFoundError as exc:
            raise ProblemDefinitionError(
                "scheduler=... needs dask.distributed: pip install 'robust-mpc[bench]'"
            ) from exc
        self._cluster = None
        if address == "local":
            self._cluster = LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
            )
            self.client = Client(self._cluster)
        else:
            if not address.startswith(
                ("tcp://", "tls://", "inproc://", "ws://", "wss://", "ucx://")
            ):
                raise ProblemDefinitionError(
                    f"scheduler must be 'local' or an address like 'tcp://host:8786' (got {address!r})"
                )
            self.client = Client(address, timeout=30)
        self.executor = self.client.get_executor(pure=False)

    def __enter__(self):
        return self.executor

    def __exit__(self, *exc):
        self.executor.shutdown(wait=True)
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        return False


def _executor(backend: str, workers: int | None, scheduler: str | None, n_runs: int):
    if backend == "serial":
        return _SerialExecutor()
    if backend == "process":
        n = workers or min(os.cpu_count() or 1, max(1, n_runs))
        return cf.ProcessPoolExecutor(
            max_workers=n, mp_context=multiprocessing.get_context("spawn")
        )
    if backend == "dask":
        return _DaskExecutor(scheduler or "local", workers)
    raise ProblemDefinitionError(
        f"backend must be one of {', '.join(map(repr, BACKENDS))} (got {backend!r})"
    )


@dataclass(frozen=True)
class ResultSet:
    """Rows of a benchmark (one per run, in run order) and the environment of the launcher.

    Attributes
    ----------
    rows : tuple of dicts (see :func:`run_benchmark`)
    meta : dict: ``started``, ``backend``, ``workers``, ``scheduler``, ``scenarios`` (files),
        versions, git revision, machine of the launching process, ``wall_s``
    """

    rows: tuple[dict[str, Any], ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def by_id(self) -> dict[str, dict[str, Any]]:
        return {r["run_id"]: r for r in self.rows}


def run_benchmark(
    scenarios: Sequence[Scenario | Run],
    levels: Mapping[str, Any],
    *,
    backend: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | Callable[[int, int], None] = False,
) -> ResultSet:
    """Run every point of every scenario and collect one row per run.

    Parameters
    ----------
    scenarios : validated scenarios (their sweeps are expanded) or single runs
    levels : registry ``name -> Level | callable(config) -> metrics``
    backend : ``"serial"``, ``"process"`` (local process pool, default) or ``"dask"``
    workers : processes of the pool / workers of a local Dask cluster (default: CPU count)
    scheduler : Dask scheduler address (``"tcp://host:8786"``) or ``"local"`` (a new
        ``LocalCluster`` of ``workers`` single-threaded processes); implies ``backend="dask"``
    progress : a tqdm bar on stderr (True), or a callback ``(done, total)``

    Returns
    -------
    ResultSet
        rows in run order, whatever the back-end: ``run``, ``run_id``, ``scenario``,
        ``level``, ``seed``, ``file``, ``params`` (JSON), ``param.<path>``, ``status``
        (``"ok"``/``"error"``), ``error``, the level's metrics, ``wall_s``, ``worker``,
        ``version.*``, ``git_revision``, ``machine``
    """
    if scheduler is not None:
        backend = "dask"
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ProblemDefinitionError(f"workers must be an integer >= 1 (got {workers!r})")
    reg = _levels(levels)
    runs: list[Run] = []
    for s in scenarios:
        runs.extend(expand(s) if isinstance(s, Scenario) else [s])
    seen: dict[str, str] = {}
    for r in runs:
        if r.run_id in seen:
            raise ProblemDefinitionError(
                f"run {r.run_id!r} appears twice ({seen[r.run_id]} and {r.source}): "
                "scenario names must be unique"
            )
        seen[r.run_id] = r.source
        if r.level not in reg:
            raise ProblemDefinitionError(
                f"{r.source}: scenario.level must be one of "
                f"{', '.join(map(repr, reg))} (got {r.level!r})"
            )
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(runs), desc="bench", unit="run", file=sys.stderr)
    rows: list[dict[str, Any] | None] = [None] * len(runs)
    with _executor(backend, workers, scheduler, len(runs)) as ex:
        futures = {ex.submit(_execute, r, reg[r.level].run, i): i for i, r in enumerate(runs)}
        done = 0
        for fut in cf.as_completed(futures):
            rows[futures[fut]] = fut.result()
            done += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(runs[futures[fut]].run_id[:40])
            elif callable(progress):
                progress(done, len(runs))
    if bar is not None:
        bar.close()
    meta = {
        "started": started,
        "backend": backend,
        "workers": workers,
        "scheduler": scheduler,
        "runs": len(runs),
        "scenarios": sorted({r.source for r in runs}),
        "wall_s": time.perf_counter() - t0,
        **environment(),
    }
    return ResultSet(rows=tuple(r for r in rows if r is not None), meta=meta)


def deterministic_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows without wall-clock times, worker and environment columns: what must be
    identical between a serial, a process-pool and a Dask run of the same scenarios."""
    return [
        {
            k: v
            for k, v in r.items()
            if k not in _NON_DETERMINISTIC and not k.startswith(_NON_DETERMINISTIC_PREFIXES)
        }
        for r in rows
    ]


# ---------------------------------------------------------------------------------------
# results I/O
# ---------------------------------------------------------------------------------------


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    env = [c for c in cols if c in _NON_DETERMINISTIC or c.startswith(("version.",))]
    return [c for c in cols if c not in env] + env


def write_results(out: str | os.PathLike[str], results: ResultSet) -> tuple[Path, Path]:
    """Write ``results.csv`` and ``results.json`` into the folder ``out`` (created)."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    cols = _columns(results.rows)
    jpath, cpath = d / "results.json", d / "results.csv"
    jpath.write_text(
        json.dumps(
            {"meta": results.meta, "columns": cols, "rows": list(results.rows)},
            indent=1,
            default=str,
            allow_nan=True,
        )
        + "\n"
    )
    with open(cpath, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in results.rows:
            w.writerow(
                [
                    ""
                    if r.get(c) is None
                    else (json.dumps(r[c]) if isinstance(r.get(c), (list, dict)) else r[c])
                    for c in cols
                ]
            )
    return cpath, jpath


def read_results(path: str | os.PathLike[str]) -> ResultSet:
    """Read a result set: a folder holding ``results.json``, or the JSON file itself."""
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    if not p.exists():
        raise ProblemDefinitionError(
            f"{path}: no results.json (run 'robust-mpc bench run ... --out DIR' first)"
        )
    try:
        data = json.loads(p.read_text())
        return ResultSet(rows=tuple(data["rows"]), meta=dict(data.get("meta", {})))
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ProblemDefinitionError(
            f"{p}: not a results file of robust-mpc bench ({exc})"
        ) from None


# ---------------------------------------------------------------------------------------
# report and compare
# ---------------------------------------------------------------------------------------


def _fmt(key: str, v: Any) -> str:
    if v is None or v == "":
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    spec = REPORT_METRICS.get(key)
    if isinstance(v, (int, float)) and spec is not None:
        try:
            return spec[2].format(v * spec[1])
        except (ValueError, TypeError):
            return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def _number(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and math.isfinite(v):
        return float(v)
    return None


def compare_results(
    a: ResultSet, b: ResultSet, *, metrics: Sequence[str] | None = None
) -> dict[str, Any]:
    """The change from result set ``a`` (the baseline) to ``b``, run by run.

    Returns
    -------
    dict with ``header`` and ``rows`` (run_id, metric, A, B, change, relative change), the
    run ids ``only_a`` and ``only_b``, and ``markdown`` (the table as text)
    """
    keys = list(metrics) if metrics is not None else list(REPORT_METRICS)
    ia, ib = a.by_id(), b.by_id()
    rows = []
    for rid in [r for r in ia if r in ib]:
        ra, rb = ia[rid], ib[rid]
        if ra.get("status") != rb.get("status"):
            rows.append([rid, "status", ra.get("status"), rb.get("status"), "changed", ""])
        for k in keys:
            va, vb = ra.get(k), rb.get(k)
            if va is None and vb is None:
                continue
            na, nb = _number(va), _number(vb)
            if na is not None and nb is not None:
                d = nb - na
                rel = f"{100.0 * d / abs(na):+.1f} %" if na != 0 else ("0 %" if d == 0 else "")
                rows.append([rid, k, _fmt(k, va), _fmt(k, vb), f"{d:+.4g}", rel])
            elif va != vb:
                rows.append([rid, k, _fmt(k, va), _fmt(k, vb), "changed", ""])
    header = ["run", "metric", "A", "B", "B - A", "change"]
    only_a = [r for r in ia if r not in ib]
    only_b = [r for r in ib if r not in ia]
    md = _md_table(header, [[str(c) for c in r] for r in rows]) if rows else "(no common runs)"
    if only_a:
        md += "\n\nonly in A: " + ", ".join(only_a)
    if only_b:
        md += "\n\nonly in B: " + ", ".join(only_b)
    return {"header": header, "rows": rows, "only_a": only_a, "only_b": only_b, "markdown": md}


def _plots(rows: Sequence[Mapping[str, Any]], figdir: Path) -> list[tuple[str, str]]:
    """Bar charts of the report (needs matplotlib); returns (title, relative path)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        return []
    figdir.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r.get("status") == "ok"]
    out = []
    ids = [r["run_id"] for r in ok]

    def bars(
        key: str, title: str, fname: str, *, log: bool = False, err_key: str | None = None
    ) -> None:
        vals = [_number(r.get(key)) for r in ok]
        if not any(v is not None for v in vals):
            return
        y = list(range(len(ids)))
        fig, ax = plt.subplots(figsize=(8, 0.9 + 0.28 * len(ids)))
        ax.barh(y, [v or 0.0 for v in vals], color="tab:blue")
        if err_key is not None:
            hi = [_number(r.get(err_key)) for r in ok]
            ax.plot([h if h is not None else math.nan for h in hi], y, "k|", ms=10, label=err_key)
            ax.legend(loc="lower right", fontsize=7)
        ax.set_yticks(y, ids, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel(REPORT_METRICS.get(key, (key,))[0])
        if log:
            ax.set_xscale("log")
        ax.set_title(title, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
        fig.tight_layout()
        fig.savefig(figdir / fname, dpi=90)
        plt.close(fig)
        out.append((title, f"{figdir.name}/{fname}"))

    bars("tracking_rms_mm", "tracking error (ZMP or CoP RMS)", "tracking.png")
    bars("support_violation_max_mm", "largest distance outside the support polygon", "support.png")
    bars(
        "time_step_median_ms",
        "time per control step (median; | = p99)",
        "time_per_step.png",
        log=True,
        err_key="time_step_p99_ms",
    )
    pushed = [r for r in ok if _number(r.get("push_impulse_Ns"))]
    if pushed:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for name in sorted({r["scenario"] for r in pushed}):
            pts = sorted(
                (float(r["push_impulse_Ns"]), float(bool(r.get("survived"))))
                for r in pushed
                if r["scenario"] == name
            )
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=name)
        ax.set_yticks([0, 1], ["fell / diverged", "survived"])
        ax.set_xlabel("push impulse [N s]")
        ax.set_title("survived push", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(figdir / "survived_push.png", dpi=90)
        plt.close(fig)
        out.append(("survived push", f"{figdir.name}/survived_push.png"))
    return out


def render_report(
    results_dir: str | os.PathLike[str],
    *,
    baseline: str | os.PathLike[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    plots: bool = True,
) -> dict[str, Path]:
    """Write ``report.md`` and ``report.html`` (tables, plots, the comparison with a baseline).

    Parameters
    ----------
    results_dir : folder of :func:`write_results`
    baseline : another results folder; the report then ends with :func:`compare_results`
    out : folder of the report (default: ``results_dir``)
    plots : draw the figures (matplotlib)

    Returns
    -------
    dict ``{"markdown": path, "html": path}`` and the figure paths
    """
    res = read_results(results_dir)
    d = Path(out) if out is not None else Path(results_dir)
    d.mkdir(parents=True, exist_ok=True)
    rows = list(res.rows)
    keys = [k for k in REPORT_METRICS if any(r.get(k) is not None for r in rows)]
    header = ["run", "level", "status"] + [REPORT_METRICS[k][0] for k in keys]
    table = [
        [r["run_id"], r.get("level", ""), r.get("status", "")] + [_fmt(k, r.get(k)) for k in keys]
        for r in rows
    ]
    errors = [[r["run_id"], r.get("error", "")] for r in rows if r.get("status") != "ok"]
    m = res.meta
    env = [
        [k, str(m.get(k, ""))]
        for k in (
            "started",
            "backend",
            "workers",
            "scheduler",
            "runs",
            "wall_s",
            "git_revision",
            "machine",
        )
        if k in m
    ]
    env += [[k, str(v)] for k, v in m.items() if k.startswith("version.")]
    figs = _plots(rows, d / "figures") if plots else []
    cmp = compare_results(read_results(baseline), res) if baseline is not None else None

    md = [
        f"# Benchmark report: {Path(results_dir).resolve().name}",
        "",
        f"{len(rows)} runs, {sum(r.get('status') == 'ok' for r in rows)} ok. Step times are "
        "wall-clock on the machine below (runs in parallel share its cores).",
        "",
        "## Results",
        "",
        _md_table(header, table),
        "",
    ]
    if errors:
        md += ["## Failed runs", "", _md_table(["run", "error"], errors), ""]
    for title, rel in figs:
        md += [f"![{title}]({rel})", ""]
    if cmp is not None:
        md += [
            f"## Against the baseline {Path(baseline).resolve().name}",
            "",  # type: ignore[arg-type]
            "A = baseline, B = this run.",
            "",
            cmp["markdown"],
            "",
        ]
    md += ["## Environment", "", _md_table(["", ""], env), ""]
    mdp = d / "report.md"
    mdp.write_text("\n".join(md))

    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>robust-mpc benchmark</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;font-size:12px}"
        "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "td:first-child{text-align:left}</style></head><body>",
        f"<h1>Benchmark report: {html.escape(Path(results_dir).resolve().name)}</h1>",
        "<h2>Results</h2>",
        _html_table(header, table),
    ]
    if errors:
        parts += ["<h2>Failed runs</h2>", _html_table(["run", "error"], errors)]
    for title, rel in figs:
        parts.append(
            f"<h3>{html.escape(title)}</h3><img src='{html.escape(rel)}' alt='{html.escape(title)}'>"
        )
    if cmp is not None:
        parts += [
            "<h2>Against the baseline</h2><p>A = baseline, B = this run.</p>",
            _html_table(cmp["header"], [[str(c) for c in r] for r in cmp["rows"]]),
        ]
    parts += ["<h2>Environment</h2>", _html_table(["", ""], env), "</body></html>"]
    hp = d / "report.html"
    hp.write_text("\n".join(parts))
    out_paths = {"markdown": mdp, "html": hp}
    out_paths.update({Path(rel).stem: d / rel for _, rel in figs})
    return out_paths


def scenario_digest(config: Mapping[str, Any]) -> str:
    """A short hash of a validated run configuration (to spot changed scenarios in compare)."""
    return hashlib.sha1(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:10]
