"""Scenarios and their sweeps: parsing, expansion into runs, overrides, TOML files.

A ``[sweep]`` table turns one scenario into several runs: each key is a dotted path
``section.key`` (``section.array.index.key`` reaches into an array of tables) with a list
of values or a range ``{start, stop, step}`` (stop included) or ``{start, stop, num}``;
nested tables (``[sweep.section]``) work too. Several keys combine as a Cartesian product
(``scenario.sweep_mode = "product"``) or element by element (``"zip"``). Each run is
named ``name[key=value,...]``.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import ProblemDefinitionError
from .levels import Level, as_levels
from .schema import (
    SUMMARY_KEYS,
    OverrideError,
    ScenarioError,
    ScenarioNotFoundError,
    Schema,
    as_schema,
    check_table,
    fail,
    suggest,
    validate_config,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "Run",
    "Scenario",
    "apply_overrides",
    "expand",
    "load_scenario",
    "parse_overrides",
    "parse_scenario",
    "read_toml",
]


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
    summary : the validated ``[summary]`` table (``threshold_of``, ``ok``, ``by``), or None
    schema : the schema it was validated with
    raw : the input without the sweep (the sweep points are applied to it)
    """

    name: str
    config: dict[str, Any]
    sweep: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    sweep_mode: str = "product"
    source: str = "<dict>"
    summary: dict[str, Any] | None = None
    schema: Schema = field(default_factory=Schema, repr=False, compare=False)
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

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


# ------------------------------------------------------------------------------ sweep values


def _range_values(source: str, path: str, spec: Mapping[str, Any]) -> list[Any]:
    keys = set(spec)
    allowed = {"start", "stop", "step", "num"}
    if keys - allowed:
        bad = sorted(keys - allowed)[0]
        raise fail(
            source,
            f"unknown key {bad!r} in the range of sweep {path!r} "
            f"(a range is {{start, stop, step}} or {{start, stop, num}})",
        )
    if not {"start", "stop"} <= keys or len(keys & {"step", "num"}) != 1:
        raise fail(
            source,
            f"the range of sweep {path!r} needs start, stop and exactly one of "
            f"step or num (got {dict(spec)!r})",
        )
    start, stop = spec["start"], spec["stop"]
    for k in keys:
        v = spec[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise fail(source, f"sweep {path!r}: {k} must be a number (got {v!r})")
    if "num" in spec:
        num = spec["num"]
        if not isinstance(num, int) or num < 1:
            raise fail(source, f"sweep {path!r}: num must be an integer >= 1 (got {num!r})")
        if num == 1:
            return [start]
        vals = [start + (stop - start) * i / (num - 1) for i in range(num)]
    else:
        step = spec["step"]
        if step == 0 or (stop - start) * step < 0:
            raise fail(
                source,
                f"sweep {path!r}: step must be non-zero and go from start to stop "
                f"(got start={start!r}, stop={stop!r}, step={step!r})",
            )
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > 10000:
            raise fail(source, f"sweep {path!r} has {n} values (at most 10000)")
        vals = [start + i * step for i in range(n)]
    if all(isinstance(spec[k], int) for k in keys if k != "num"):
        return [int(round(v)) for v in vals]
    return [float(round(v, 12)) for v in vals]


def _flatten_sweep(source: str, table: Any, prefix: str = "") -> list[tuple[str, list[Any]]]:
    if not isinstance(table, Mapping):
        raise fail(source, f"[sweep] must be a table of 'section.key' = [values] (got {table!r})")
    out: list[tuple[str, list[Any]]] = []
    for key, val in table.items():
        path = f"{prefix}{key}"
        if isinstance(val, list):
            if not val:
                raise fail(source, f"sweep {path!r} has no values")
            out.append((path, list(val)))
        elif isinstance(val, Mapping) and "start" in val:
            out.append((path, _range_values(source, path, val)))
        elif isinstance(val, Mapping):
            out.extend(_flatten_sweep(source, val, prefix=f"{path}."))
        else:
            raise fail(
                source,
                f"sweep {path!r} must be a list of values or a range "
                f"{{start, stop, step|num}} (got {val!r})",
            )
    return out


def _holder(source: str, what: str, data: dict[str, Any], parts: list[str]) -> Any:
    """The table or array holding ``parts[-1]`` (tables created on the way)."""
    node: Any = data
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise fail(
                    source,
                    f"{what}: {'.'.join(parts[:i])} has no item {p!r} ({len(node)} given)",
                )
            node = node[int(p)]
        else:
            nxt = parts[i + 1]
            if nxt.isdigit() and not isinstance(node.get(p), list):
                raise fail(
                    source, f"{what}: {'.'.join(parts[: i + 1])} has no item {nxt!r} (0 given)"
                )
            if p not in node or not isinstance(node[p], (dict, list)):
                node[p] = {}
            node = node[p]
    if isinstance(node, list):
        raise fail(source, f"{what} must name a key, not an item")
    return node


def _set_path(
    source: str, schema: Schema, data: dict[str, Any], path: str, value: Any, *, what: str
) -> None:
    parts = path.split(".")
    sections = [s for s in schema.section_names if s not in ("sweep", "summary")]
    if parts[0] not in sections or len(parts) < 2:
        raise fail(
            source,
            f"{what}: unknown section {parts[0]!r} (known: {', '.join(sections)})"
            f"{suggest(parts[0], sections)}",
        )
    if parts[:2] == ["scenario", "name"]:
        raise fail(source, f"{what}: 'scenario.name' is not allowed (the name keys the rows)")
    node = _holder(source, what, data, parts)
    sec, last = parts[0], parts[-1]
    keys = schema.keys(sec)
    if len(parts) == 2 and last not in keys and last not in schema.array_keys(sec):
        raise fail(
            source,
            f"{what}: unknown key {last!r} in [{sec}] (known: {', '.join(sorted(keys))})"
            f"{suggest(last, keys)}",
        )
    node[last] = value


def _format_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ",".join(_format_value(x) for x in v) + "]"
    return str(v)


def _expand(sc: Scenario) -> list[Run]:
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
        data = copy.deepcopy(sc.raw)
        for path, v in zip(names, pt, strict=True):
            _set_path(sc.source, sc.schema, data, path, copy.deepcopy(v), what=f"sweep {path!r}")
        params = dict(zip(names, pt, strict=True))
        label = ",".join(f"{k}={_format_value(v)}" for k, v in params.items())
        try:
            cfg = validate_config(data, sc.source, sc.schema)
        except ScenarioError as exc:
            raise ScenarioError(f"{exc} (sweep point {label})") from None
        rid = f"{sc.name}[{label}]" if label else sc.name
        runs.append(Run(scenario=sc.name, run_id=rid, params=params, config=cfg, source=sc.source))
    return runs


def expand(scenario: Scenario) -> list[Run]:
    """The runs of a scenario: one per point of its sweep (Cartesian product or zip)."""
    if not scenario.raw:
        scenario = Scenario(
            name=scenario.name,
            config=scenario.config,
            sweep=scenario.sweep,
            sweep_mode=scenario.sweep_mode,
            source=scenario.source,
            summary=scenario.summary,
            schema=scenario.schema,
            raw=copy.deepcopy(scenario.config),
        )
    return _expand(scenario)


# ------------------------------------------------------------------------------ parsing


def _choose_schema(raw: Mapping[str, Any], reg: dict[str, Level] | None) -> Schema:
    """The schema of the scenario's level, or the one schema all levels share."""
    if not reg:
        return Schema()
    head = raw.get("scenario")
    name = head.get("level") if isinstance(head, Mapping) else None
    if isinstance(name, str) and name in reg and reg[name].schema is not None:
        return as_schema(reg[name].schema)
    shared = []
    for lv in reg.values():
        if lv.schema is not None and lv.schema not in shared:
            shared.append(lv.schema)
    return as_schema(shared[0]) if len(shared) == 1 else Schema()


def _check_summary(source: str, table: Any, sweep: Sequence[str]) -> dict[str, Any]:
    out = check_table(source, "summary", SUMMARY_KEYS, table)
    for key in ("threshold_of", "ok"):
        if out[key] is None:
            raise fail(source, f"summary.{key} is required in a [summary] table")
    if out["by"] is None:
        out["by"] = [p for p in sweep if p != out["threshold_of"]]
    for key in out["by"]:
        if key not in sweep:
            raise fail(
                source,
                f"summary.by must list swept keys (got {key!r}; swept: "
                f"{', '.join(map(repr, sweep)) or 'none'}){suggest(key, sweep)}",
            )
    return out


def _check_levels(sc: Scenario, runs: list[Run], reg: dict[str, Level]) -> None:
    for r in runs:
        lv = r.level
        if lv not in reg:
            raise fail(
                sc.source,
                f"scenario.level must be one of {', '.join(map(repr, reg))} "
                f"(got {lv!r}){suggest(lv, reg)}",
            )
        check = reg[lv].check
        if check is None:
            continue
        try:
            check(r.config)
        except ScenarioError:
            raise
        except ProblemDefinitionError as exc:
            where = f" (sweep point {r.run_id})" if r.params else ""
            raise fail(sc.source, f"{exc}{where}") from None


def parse_scenario(
    data: Mapping[str, Any],
    *,
    source: str = "<dict>",
    levels: Mapping[str, Any] | None = None,
    schema: Schema | Mapping[str, Any] | None = None,
) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML).

    Parameters
    ----------
    data : mapping of sections plus the optional ``summary`` and ``sweep`` tables
    source : name used in error messages (the file)
    levels : registry ``name -> Level | callable``; when given, ``scenario.level`` must be
        one of them and the level's own check (:attr:`Level.check`) runs on every sweep
        point
    schema : the client's sections (:class:`~robust_mpc.bench.schema.Schema` or a mapping
        ``section -> key -> Key``); None: the schema of the scenario's level (or the one
        schema every level shares), else only the engine's sections

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        naming the section and key, the expected value and the value received
    """
    if not isinstance(data, Mapping):
        raise fail(source, f"a scenario must be a table (got {type(data).__name__})")
    raw = copy.deepcopy(dict(data))
    reg = as_levels(levels) if levels is not None else None
    sch = as_schema(schema) if schema is not None else _choose_schema(raw, reg)
    sweep_table = raw.pop("sweep", {})
    summary_table = raw.pop("summary", None)
    base = validate_config(raw, source, sch)
    sweep = _flatten_sweep(source, sweep_table)
    mode = base["scenario"]["sweep_mode"]
    if mode == "zip" and len({len(v) for _, v in sweep}) > 1:
        lens = ", ".join(f"{p}: {len(v)}" for p, v in sweep)
        raise fail(source, f"sweep_mode='zip' needs lists of equal length (got {lens})")
    summary = None
    if summary_table is not None:
        summary = _check_summary(source, summary_table, [p for p, _ in sweep])
    sc = Scenario(
        name=base["scenario"]["name"],
        config=base,
        sweep=tuple((p, tuple(v)) for p, v in sweep),
        sweep_mode=mode,
        source=source,
        summary=summary,
        schema=sch,
        raw=raw,
    )
    runs = _expand(sc)  # every sweep point is validated now
    if reg is not None:
        _check_levels(sc, runs, reg)
    return sc


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a TOML file; a missing file or bad TOML is a :class:`ScenarioError`."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioNotFoundError(f"{p}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioNotFoundError(f"{p}: a folder, not a scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None


def load_scenario(
    path: str | os.PathLike[str],
    *,
    levels: Mapping[str, Any] | None = None,
    schema: Schema | Mapping[str, Any] | None = None,
    overrides: Sequence[tuple[str, Any]] = (),
) -> Scenario:
    """Read and validate one TOML scenario file (see :func:`parse_scenario`), after
    applying ``overrides`` (see :func:`apply_overrides`)."""
    p = Path(path)
    data = read_toml(p)
    if overrides:
        data = apply_overrides(data, overrides, source=str(p))
    return parse_scenario(data, source=str(p), levels=levels, schema=schema)


# ------------------------------------------------------------------------------ overrides


def _toml_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_overrides(items: Sequence[str]) -> list[tuple[str, Any]]:
    """``section.key=value`` strings -> ``(path, value)``; the value in TOML syntax (bare
    words are strings).

    Raises
    ------
    OverrideError
        for an item without ``=``, or a key that is not a dotted path of names
    """
    out = []
    for it in items:
        key, eq, val = str(it).partition("=")
        key = key.strip()
        parts = key.split(".")
        if not eq or len(parts) < 2 or not all(p.strip() == p and p for p in parts):
            raise OverrideError(f"an override must be section.key=value (got {it!r})")
        if not val.strip():
            raise OverrideError(f"the override {key} has no value (got {it!r})")
        out.append((key, _toml_value(val.strip())))
    return out


def _drop_sweep(sweep: Any, parts: list[str]) -> None:
    if not isinstance(sweep, dict):
        return
    sweep.pop(".".join(parts), None)
    for i in range(1, len(parts)):
        head, rest = ".".join(parts[:i]), parts[i:]
        if isinstance(sweep.get(head), dict) and "start" not in sweep[head]:
            _drop_sweep(sweep[head], rest)
            if not sweep[head]:
                del sweep[head]


def apply_overrides(
    data: Mapping[str, Any], overrides: Sequence[tuple[str, Any]], *, source: str = "<dict>"
) -> dict[str, Any]:
    """A copy of the scenario ``data`` with each ``(path, value)`` set; an override
    replaces a sweep over the same key (and leaves ``summary.by``). Unknown keys are left
    for :func:`parse_scenario` to name; a path through something that is not a table is an
    :class:`OverrideError`."""
    out = copy.deepcopy(dict(data))
    for key, val in overrides:
        parts = key.split(".")
        node: Any = out
        for i, p in enumerate(parts[:-1]):
            here = ".".join(parts[: i + 1])
            if isinstance(node, list):
                if not p.isdigit() or int(p) >= len(node):
                    raise OverrideError(
                        f"{source}: override {key}: {'.'.join(parts[:i])} has no item {p!r} "
                        f"({len(node)} given)"
                    )
                node = node[int(p)]
            elif parts[i + 1].isdigit() and not isinstance(node.get(p), list):
                raise OverrideError(
                    f"{source}: override {key}: {here} has no item {parts[i + 1]!r} (0 given)"
                )
            else:
                node = node.setdefault(p, {})
            if not isinstance(node, (dict, list)):
                raise OverrideError(f"{source}: override {key}: {here} is not a table")
        if isinstance(node, list):
            raise OverrideError(f"{source}: override {key} must name a key, not an item")
        node[parts[-1]] = copy.deepcopy(val)
        _drop_sweep(out.get("sweep"), parts)
        summary = out.get("summary")
        if isinstance(summary, dict) and isinstance(summary.get("by"), list):
            summary["by"] = [k for k in summary["by"] if k != key]
    return out
