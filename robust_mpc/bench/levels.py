"""Levels: what runs one validated scenario, with the schema and metrics of its client."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..exceptions import ProblemDefinitionError

if TYPE_CHECKING:
    from .report import Metric
    from .schema import Schema

__all__ = ["Level", "as_levels"]


@dataclass(frozen=True)
class Level:
    """A level: how to run one validated scenario.

    Attributes
    ----------
    name : str, the value of ``scenario.level``
    run : callable ``run(config) -> dict`` of flat metrics (numbers, booleans, strings);
        must be picklable by reference (a module-level function) for the pool and Dask
    check : callable ``check(config)`` raising :class:`ProblemDefinitionError` for what the
        level cannot do (called at validation, on every sweep point), or None
    description : one line
    schema : the :class:`~robust_mpc.bench.schema.Schema` of this level's scenarios (None:
        the ``schema=`` given to :func:`~robust_mpc.bench.sweeps.parse_scenario`)
    metrics : the :class:`~robust_mpc.bench.report.Metric` columns the report and
        ``compare`` show (None: every numeric column)
    """

    name: str
    run: Callable[[dict[str, Any]], dict[str, Any]]
    check: Callable[[dict[str, Any]], None] | None = None
    description: str = ""
    schema: Schema | None = None
    metrics: Sequence[Metric] | None = None


def as_levels(levels: Mapping[str, Any]) -> dict[str, Level]:
    """A registry ``name -> Level`` from ``name -> Level | callable``."""
    if not isinstance(levels, Mapping):
        raise ProblemDefinitionError(
            f"levels must be a mapping name -> Level or callable (got {levels!r})"
        )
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
