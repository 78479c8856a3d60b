"""The key schema of scenario files and its validation.

The engine owns two sections of every scenario: ``[scenario]`` (:data:`SCENARIO_KEYS`:
name, description, level, seed, tags, sweep mode) and ``[summary]``
(:data:`SUMMARY_KEYS`), plus the ``[sweep]`` table (:mod:`robust_mpc.bench.sweeps`).
Every other section, its keys and the cross-key checks come from the client as a
:class:`Schema`. Validation fills in the defaults and raises :class:`ScenarioError` with a
message naming the key, what was expected and what was received, with a "did you mean"
suggestion for misspelled keys, sections and choices.
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..exceptions import ProblemDefinitionError

__all__ = [
    "ENGINE_SECTIONS",
    "KINDS",
    "SCENARIO_KEYS",
    "SUMMARY_KEYS",
    "Key",
    "Schema",
    "OverrideError",
    "ScenarioError",
    "ScenarioNotFoundError",
    "as_schema",
    "validate_config",
]


class ScenarioError(ProblemDefinitionError):
    """A scenario file or dict is not valid (a :class:`ValueError`); the message names the key."""


class ScenarioNotFoundError(ScenarioError):
    """A scenario argument is neither a file, a folder of ``*.toml`` nor a known name."""


class OverrideError(ScenarioError):
    """An override is not ``section.key=value`` or names no table of the scenario."""


#: value kinds of a :class:`Key`
KINDS = ("str", "int", "float", "bool", "str-list", "vec2", "rows3", "rows4")


@dataclass(frozen=True)
class Key:
    """One key of a scenario section.

    Attributes
    ----------
    kind : ``"str"``, ``"int"``, ``"float"``, ``"bool"``, ``"str-list"``, ``"vec2"`` or
        ``"rows3"`` / ``"rows4"`` (a list of rows of 3 / 4 numbers)
        (a list of two finite numbers, not both zero)
    default : value when the key is absent (``None``: the level's own default)
    doc : one line, with the unit
    choices : allowed values (strings), or None
    low, high : bounds of numbers; ``low_open`` / ``high_open`` make them strict
    required : the key must be given
    """

    kind: str
    default: Any
    doc: str
    choices: tuple[str, ...] | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    required: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ProblemDefinitionError(
                f"Key.kind must be one of {', '.join(map(repr, KINDS))} (got {self.kind!r})"
            )


#: the keys of ``[scenario]``, owned by the engine
SCENARIO_KEYS: dict[str, Key] = {
    "name": Key("str", None, "unique name of the scenario (rows are keyed by it)", required=True),
    "description": Key("str", "", "one line for the report"),
    "level": Key("str", None, "a registered level name (None: the schema's default level)"),
    "seed": Key("int", 0, "seed of every random element of the run", low=0),
    "tags": Key("str-list", [], "labels for selecting and grouping scenarios"),
    "sweep_mode": Key("str", "product", "how [sweep] lists combine", choices=("product", "zip")),
}

#: the keys of ``[summary]``: a threshold table in the report (see ``docs/scenarios.md``)
SUMMARY_KEYS: dict[str, Key] = {
    "threshold_of": Key(
        "str", None, "a swept key or a row column: the value whose threshold is reported"
    ),
    "ok": Key("str", None, "a boolean row column: the run passed"),
    "by": Key("str-list", None, "swept keys to group by (None: every other swept key)"),
}

#: the sections every scenario may have, whatever the client
ENGINE_SECTIONS = ("scenario", "summary", "sweep")


@dataclass(frozen=True)
class Schema:
    """The sections of a client's scenarios.

    Attributes
    ----------
    sections : section -> key -> :class:`Key` (the engine adds ``[scenario]``,
        ``[summary]`` and ``[sweep]``)
    arrays : ``"section.key"`` -> item key -> :class:`Key`: arrays of tables
        (``[[section.key]]``), validated item by item
    check : callable ``check(config)`` run on every validated configuration (and every
        sweep point): cross-key checks that raise :class:`ProblemDefinitionError`; it
        may normalise the configuration in place (e.g. fill one key from another)
    default_level : value of ``scenario.level`` when a scenario does not give one
    """

    sections: Mapping[str, Mapping[str, Key]] = field(default_factory=dict)
    arrays: Mapping[str, Mapping[str, Key]] = field(default_factory=dict)
    check: Callable[[dict[str, Any]], None] | None = None
    default_level: str | None = None

    def __post_init__(self) -> None:
        for sec in self.sections:
            if sec in ENGINE_SECTIONS:
                raise ProblemDefinitionError(
                    f"Schema.sections must not contain the engine's section [{sec}]"
                )
        for path in self.arrays:
            sec, _, key = path.partition(".")
            if sec not in self.sections or not key or "." in key:
                raise ProblemDefinitionError(
                    f"Schema.arrays keys must be 'section.key' of a schema section (got {path!r})"
                )

    @property
    def section_names(self) -> tuple[str, ...]:
        """Every section a scenario may contain, the engine's included."""
        return ("scenario", *self.sections, "summary", "sweep")

    def keys(self, section: str) -> Mapping[str, Key]:
        """The keys of one section (the engine's sections included)."""
        if section == "scenario":
            return SCENARIO_KEYS
        if section == "summary":
            return SUMMARY_KEYS
        return self.sections[section]

    def array_keys(self, section: str) -> tuple[str, ...]:
        """The keys of ``section`` that are arrays of tables."""
        return tuple(p.split(".", 1)[1] for p in self.arrays if p.split(".", 1)[0] == section)


def as_schema(schema: Schema | Mapping[str, Mapping[str, Key]] | None) -> Schema:
    """A :class:`Schema` from a schema, a plain ``section -> key -> Key`` mapping or None."""
    if schema is None:
        return Schema()
    if isinstance(schema, Schema):
        return schema
    if isinstance(schema, Mapping):
        return Schema(sections={s: dict(k) for s, k in schema.items()})
    raise ProblemDefinitionError(
        f"schema must be a Schema or a mapping section -> key -> Key (got {schema!r})"
    )


def fail(source: str, msg: str) -> ScenarioError:
    """A :class:`ScenarioError` whose message starts with the source (the file)."""
    return ScenarioError(f"{source}: {msg}")


def suggest(key: str, known: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest known name, or ``""``."""
    names = {k.lower(): k for k in known}
    close = difflib.get_close_matches(str(key).lower(), list(names), n=1, cutoff=0.5)
    return f"; did you mean {names[close[0]]!r}?" if close else ""


def _check_vec2(source: str, where: str, value: Any) -> list[float]:
    ok = (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )
    if not ok or not all(math.isfinite(v) for v in value):
        raise fail(source, f"{where} must be a list of two numbers (got {value!r})")
    if math.hypot(*value) == 0.0:
        raise fail(source, f"{where} must not be the zero vector (got {value!r})")
    return [float(v) for v in value]


def _check_rows(source: str, where: str, value: Any, n: int) -> list[list[float]]:
    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    ok = isinstance(value, (list, tuple)) and all(
        isinstance(r, (list, tuple)) and len(r) == n and all(number(v) for v in r) for r in value
    )
    if not ok:
        raise fail(source, f"{where} must be a list of rows of {n} numbers (got {value!r})")
    return [[float(v) for v in r] for r in value]


def _check_number(source: str, where: str, spec: Key, value: Any) -> int | float:
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise fail(source, f"{where} must be an integer (got {value!r})")
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail(source, f"{where} must be a number (got {value!r})")
        value = float(value)
        if not math.isfinite(value):
            raise fail(source, f"{where} must be finite (got {value!r})")
    lo, hi = spec.low, spec.high
    bad_low = lo is not None and (value <= lo if spec.low_open else value < lo)
    bad_high = hi is not None and (value >= hi if spec.high_open else value > hi)
    if bad_low or bad_high:
        lo_s = "" if lo is None else (f"> {lo:g}" if spec.low_open else f">= {lo:g}")
        hi_s = "" if hi is None else (f"< {hi:g}" if spec.high_open else f"<= {hi:g}")
        rng = " and ".join(s for s in (lo_s, hi_s) if s)
        raise fail(source, f"{where} must be {rng} (got {value!r})")
    return value


def check_value(source: str, where: str, spec: Key, value: Any) -> Any:
    """Return the normalised value or raise a :class:`ScenarioError` naming ``where``."""
    if value is None:
        if spec.required:
            raise fail(source, f"{where} is required")
        return None
    if spec.kind == "str":
        if not isinstance(value, str):
            raise fail(source, f"{where} must be a string (got {value!r})")
        if spec.choices is not None and value not in spec.choices:
            raise fail(
                source,
                f"{where} must be one of {', '.join(map(repr, spec.choices))} "
                f"(got {value!r}){suggest(value, spec.choices)}",
            )
        return value
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise fail(source, f"{where} must be true or false (got {value!r})")
        return value
    if spec.kind == "str-list":
        if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
            raise fail(source, f"{where} must be a list of strings (got {value!r})")
        return list(value)
    if spec.kind == "vec2":
        return _check_vec2(source, where, value)
    if spec.kind.startswith("rows"):
        return _check_rows(source, where, value, int(spec.kind[4:]))
    return _check_number(source, where, spec, value)


def check_table(
    source: str,
    where: str,
    keys: Mapping[str, Key],
    table: Any,
    *,
    skip: Iterable[str] = (),
) -> dict[str, Any]:
    """Validate one table against its keys (unknown keys are errors); defaults filled in."""
    if not isinstance(table, Mapping):
        raise fail(source, f"[{where}] must be a table (got {table!r})")
    known = [*keys, *skip]
    for key in sorted(set(table) - set(known)):
        raise fail(
            source,
            f"unknown key {key!r} in [{where}] (known: {', '.join(sorted(known))})"
            f"{suggest(key, known)}",
        )
    return {
        key: check_value(source, f"{where}.{key}", ks, copy.deepcopy(table.get(key, ks.default)))
        for key, ks in keys.items()
    }


def _check_array(source: str, path: str, keys: Mapping[str, Key], items: Any) -> list[Any]:
    if not isinstance(items, list):
        raise fail(source, f"{path} must be an array of tables ([[{path}]]) (got {items!r})")
    return [check_table(source, f"{path}.{i}", keys, it) for i, it in enumerate(items)]


def validate_config(data: Any, source: str, schema: Schema) -> dict[str, Any]:
    """Validate a scenario without its sweep: every section with every key.

    Parameters
    ----------
    data : mapping of sections (the parsed TOML without ``[sweep]``)
    source : name used in error messages (the file)
    schema : the client's sections

    Returns
    -------
    dict section -> key -> value, defaults filled in (``[summary]`` is not part of it: see
    :func:`robust_mpc.bench.sweeps.parse_scenario`)

    Raises
    ------
    ScenarioError
        naming the section and key, the expected value and the value received
    """
    if not isinstance(data, Mapping):
        raise fail(source, f"a scenario must be a table (got {type(data).__name__})")
    names = schema.section_names
    for sec in data:
        if sec not in names:
            raise fail(
                source,
                f"unknown section [{sec}] (known: {', '.join(names)}){suggest(sec, names)}",
            )
    if "scenario" not in data:
        raise fail(source, "the [scenario] section with at least 'name' is required")
    out: dict[str, Any] = {
        "scenario": check_table(source, "scenario", SCENARIO_KEYS, data["scenario"])
    }
    if not out["scenario"]["name"].strip():
        raise fail(source, "scenario.name must not be empty")
    if out["scenario"]["level"] is None:
        out["scenario"]["level"] = schema.default_level
    if out["scenario"]["level"] is None:
        raise fail(source, "scenario.level is required (the schema has no default level)")
    for sec, keys in schema.sections.items():
        arrays = schema.array_keys(sec)
        table = data.get(sec, {})
        out[sec] = check_table(source, sec, keys, table, skip=arrays)
        for key in arrays:
            path = f"{sec}.{key}"
            out[sec][key] = _check_array(source, path, schema.arrays[path], table.get(key, []))
    if schema.check is not None:
        try:
            schema.check(out)
        except ScenarioError:
            raise
        except ProblemDefinitionError as exc:
            raise fail(source, str(exc)) from None
    return out
