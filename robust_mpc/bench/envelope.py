"""Disturbance envelopes: impulse-ladder searches over directions, phases and controllers.

A *ladder* is one (direction, phase, controller) cell of an envelope: a list of rungs of
increasing impulse [N s], each a run that either survives the disturbance or fails. The
envelope
of a cell is the largest impulse survived with every smaller rung survived. The search of a
ladder (:class:`LadderSearch`) is one of

``"ascend"``
    the rungs from the smallest up, stopping at the first fall;
``"bisect"``
    bisection over the rung indices (about ``log2(rungs + 1)`` runs a ladder);
``"full"``
    every rung; a rung survived above a fall marks the ladder *non-monotone*.

``"ascend"`` and ``"bisect"`` assume that survival is monotone in the impulse (an impulse
that fails a run fails it at every larger impulse); :func:`search_ladders` runs a chosen
number of ladders in ``"full"`` mode to check that assumption, and the report lists the
ladders where it fails. The ladders run concurrently on any ``concurrent.futures``
executor (the engine's process pool or Dask): the next rung of a ladder is submitted when
the previous one of that ladder returns.

:func:`envelope_result` turns the searched ladders into the JSON table (per run and per
ladder, and per controller the envelope by direction at the worst phase and by phase at
the worst direction); :func:`ablation_markdown` writes its tables as Markdown;
:func:`write_envelope` writes ``STEM.json``, ``STEM.md`` and ``STEM.png``
(:func:`robust_mpc.viz.envelope_plots.polar_envelope`).
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import ProblemDefinitionError

__all__ = [
    "SEARCHES",
    "Ladder",
    "LadderSearch",
    "ablation_markdown",
    "check_ladder",
    "envelope_result",
    "execute_point",
    "ladders_of",
    "merge_results",
    "monotone_checks",
    "search_ladders",
    "write_envelope",
]

#: the ladder searches (see the module)
SEARCHES = ("ascend", "bisect", "full")


def _check_search(mode: str) -> None:
    if mode not in SEARCHES:
        raise ProblemDefinitionError(
            f"search must be one of {', '.join(map(repr, SEARCHES))} (got {mode!r})"
        )


@dataclass(frozen=True)
class Ladder:
    """One cell of an envelope and its rungs.

    Attributes
    ----------
    labels : what the cell is: ``direction`` [deg], ``phase``, ``controller`` (a label)
        and the controller's dotted spec values (JSON values)
    impulses : impulse of each rung [N s], strictly increasing
    points : what the evaluation function gets for each rung (one per impulse; picklable
        for a process pool)
    """

    labels: Mapping[str, Any]
    impulses: tuple[float, ...]
    points: tuple[Any, ...] = field(repr=False)

    def __post_init__(self) -> None:
        check_ladder(self.impulses)
        if len(self.points) != len(self.impulses):
            raise ProblemDefinitionError(
                f"a ladder needs one point per rung (got {len(self.points)} points for "
                f"{len(self.impulses)} impulses)"
            )


def check_ladder(impulses: Sequence[float]) -> None:
    """Raise :class:`ProblemDefinitionError` unless ``impulses`` [N s] are finite,
    non-negative and strictly increasing (at least one)."""
    vals = list(impulses)
    ok = bool(vals) and all(
        isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in vals
    )
    if not ok or any(b <= a for a, b in zip(vals, vals[1:], strict=False)):
        raise ProblemDefinitionError(
            "the impulse ladder must be one or more finite impulses >= 0 in strictly "
            f"increasing order [N s] (got {vals!r})"
        )


class LadderSearch:
    """The search of one ladder of ``n`` rungs (pure: it sees only survived / fell).

    Use :meth:`next` for the rung to run (None when the search is done) and :meth:`record`
    for its outcome; :attr:`threshold` is then the index of the largest rung survived with
    every smaller one survived (-1: none), :attr:`monotone` whether the results seen are
    monotone (None for searches that cannot tell).

    Parameters
    ----------
    n : number of rungs (>= 1)
    mode : ``"ascend"``, ``"bisect"`` or ``"full"``
    """

    def __init__(self, n: int, mode: str = "ascend") -> None:
        _check_search(mode)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ProblemDefinitionError(f"a ladder needs at least one rung (got n={n!r})")
        self.n = n
        self.mode = mode
        self.outcomes: dict[int, bool] = {}
        self._lo, self._hi = -1, n  # bisection: highest survived, lowest fallen

    def next(self) -> int | None:
        """The index of the next rung to run, or None when the search is done."""
        if self.mode == "bisect":
            return (self._lo + self._hi) // 2 if self._hi - self._lo > 1 else None
        for i in range(self.n):
            if i not in self.outcomes:
                return i
            if self.mode == "ascend" and not self.outcomes[i]:
                return None
        return None

    def record(self, i: int, survived: bool) -> None:
        """The outcome of rung ``i``."""
        if not 0 <= i < self.n or i in self.outcomes:
            raise ProblemDefinitionError(
                f"rung {i} is not an unrun rung of a ladder of {self.n} (run: "
                f"{sorted(self.outcomes)})"
            )
        self.outcomes[i] = bool(survived)
        if survived:
            self._lo = max(self._lo, i)
        else:
            self._hi = min(self._hi, i)

    @property
    def done(self) -> bool:
        return self.next() is None

    @property
    def threshold(self) -> int:
        """Index of the largest rung survived with all smaller rungs survived (-1: none;
        for ``"bisect"``, under the monotonicity assumption)."""
        if self.mode == "bisect":
            return self._lo
        k = -1
        while k + 1 < self.n and self.outcomes.get(k + 1) is True:
            k += 1
        return k

    @property
    def monotone(self) -> bool | None:
        """False when a rung survived above a fallen one; None if the search cannot tell
        (``"ascend"`` stops at the first fall, ``"bisect"`` skips rungs)."""
        if self.mode != "full":
            return None
        fell = [i for i, ok in self.outcomes.items() if not ok]
        if not fell:
            return True
        return not any(ok and i > min(fell) for i, ok in self.outcomes.items())


def monotone_checks(n_ladders: int, count: int) -> list[int]:
    """``count`` ladder indices spread evenly over ``n_ladders`` (the first and the last
    included), for the ``"full"`` check of the monotonicity assumption."""
    if count <= 0 or n_ladders <= 0:
        return []
    if count >= n_ladders:
        return list(range(n_ladders))
    if count == 1:
        return [0]
    return sorted({round(i * (n_ladders - 1) / (count - 1)) for i in range(count)})


def _survived(row: Mapping[str, Any]) -> bool:
    return row.get("status", "ok") == "ok" and bool(row.get("survived"))


def search_ladders(
    ladders: Sequence[Ladder],
    evaluate: Callable[[Any], Mapping[str, Any]],
    *,
    executor: cf.Executor,
    search: str = "ascend",
    check: Sequence[int] = (),
    progress: Callable[[int], None] | None = None,
) -> list[tuple[LadderSearch, dict[int, dict[str, Any]]]]:
    """Search every ladder concurrently on ``executor``.

    Parameters
    ----------
    ladders : the cells
    evaluate : ``evaluate(point) -> row``, a mapping with ``survived`` (bool) and, from the
        engine, ``status`` (``"ok"`` or ``"error"``: an error counts as a fall); must be
        picklable for a process pool
    executor : a ``concurrent.futures`` executor (it runs ``evaluate``)
    search : the search of every ladder (:data:`SEARCHES`)
    check : indices of ladders searched in ``"full"`` mode instead (the monotonicity check)
    progress : called with the number of runs done after each run

    Returns
    -------
    list of ``(search, {rung index: row})``, one per ladder, in order
    """
    _check_search(search)
    checked = set(check)
    state: list[tuple[LadderSearch, dict[int, dict[str, Any]]]] = [
        (LadderSearch(len(ld.impulses), "full" if i in checked else search), {})
        for i, ld in enumerate(ladders)
    ]
    pending: dict[cf.Future[Any], tuple[int, int]] = {}

    def submit(li: int) -> None:
        nxt = state[li][0].next()
        if nxt is not None:
            pending[executor.submit(evaluate, ladders[li].points[nxt])] = (li, nxt)

    for li in range(len(ladders)):
        submit(li)
    done_runs = 0
    while pending:
        finished, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
        for fut in finished:
            li, ri = pending.pop(fut)
            row = dict(fut.result())
            srch, rows = state[li]
            rows[ri] = row
            srch.record(ri, _survived(row))
            done_runs += 1
            if progress is not None:
                progress(done_runs)
            submit(li)
    return state


def ladders_of(
    runs: Sequence[Any],
    *,
    ladder: str,
    impulse: Callable[[Any], float],
    direction: Callable[[Any], float],
    phase: Callable[[Any], str],
    label: Callable[[Mapping[str, Any]], str] | None = None,
    axes: Sequence[str] = (),
) -> list[Ladder]:
    """The ladders of a scenario's runs (:class:`~robust_mpc.bench.sweeps.Run`).

    The runs that differ only in the swept key ``ladder`` (e.g. a speed) form one
    ladder, ordered by ``impulse(run)`` [N s]; the ladder's labels are ``direction(run)``
    [deg], ``phase(run)``, the swept values other than the ladder's and the ``axes``
    (direction and phase keys): the controller's, by dotted name, and
    ``controller = label(values)`` (default ``"key=value, ..."``). A ladder's points are
    ``(run, index)`` for :func:`execute_point`.

    Raises
    ------
    ProblemDefinitionError
        ``ladder`` is not swept, or the impulses of a ladder do not increase
    """
    if not runs or ladder not in runs[0].params:
        swept = sorted(runs[0].params) if runs else []
        raise ProblemDefinitionError(
            f"the ladder key must be a swept key of the scenario (got {ladder!r}; swept: "
            f"{', '.join(swept) or 'none'})"
        )
    groups: dict[str, list[tuple[int, Any]]] = {}
    for i, r in enumerate(runs):
        rest = {k: v for k, v in r.params.items() if k != ladder}
        groups.setdefault(json.dumps(rest, sort_keys=True, default=str), []).append((i, r))
    out = []
    for members in groups.values():
        members.sort(key=lambda m: impulse(m[1]))
        first = members[0][1]
        values = {k: v for k, v in first.params.items() if k != ladder and k not in axes}
        name = (
            label(values) if label is not None else ", ".join(f"{k}={v}" for k, v in values.items())
        )
        labels = {
            "direction_deg": float(direction(first)),
            "phase": str(phase(first)),
            "controller": name or "controller",
            **values,
        }
        out.append(
            Ladder(
                labels=labels,
                impulses=tuple(float(impulse(r)) for _, r in members),
                points=tuple((r, i) for i, r in members),
            )
        )
    return out


def execute_point(point: tuple[Any, int], fn: Callable[[dict[str, Any]], dict[str, Any]]) -> dict:
    """One rung: ``point = (run, index)`` run by the engine (one row, as
    :func:`~robust_mpc.bench.run_benchmark` makes it); ``functools.partial(execute_point,
    fn=level.run)`` is the ``evaluate`` of :func:`search_ladders`."""
    from .runner import _execute

    run, index = point
    return _execute(run, fn, index)


def _impulse(ld: Ladder, k: int) -> float | None:
    return float(ld.impulses[k]) if k >= 0 else None


def _run_record(
    ld: Ladder, ri: int, row: Mapping[str, Any], columns: Sequence[str]
) -> dict[str, Any]:
    keep = ("run_id", "status", "error", "wall_s", *columns)
    rec: dict[str, Any] = {**ld.labels, "impulse_Ns": float(ld.impulses[ri])}
    rec["survived"] = _survived(row)
    rec.update({k: row.get(k) for k in keep})
    return rec


def _ladder_record(ld: Ladder, srch: LadderSearch, rows: Mapping[int, Any]) -> dict[str, Any]:
    fell = sorted(i for i, ok in srch.outcomes.items() if not ok)
    return {
        **ld.labels,
        "rungs_Ns": [float(v) for v in ld.impulses],
        "search": srch.mode,
        "outcomes": {f"{ld.impulses[i]:g}": srch.outcomes[i] for i in sorted(srch.outcomes)},
        "largest_survived_Ns": _impulse(ld, srch.threshold),
        "first_fall_Ns": _impulse(ld, fell[0]) if fell else None,
        "monotone": srch.monotone,
        "errors": sum(rows[i].get("status", "ok") != "ok" for i in rows),
        "runs": len(rows),
    }


def _worst(values: Sequence[float | None]) -> float:
    """The smallest envelope value (None, no rung survived, counts as 0)."""
    return min((0.0 if v is None else float(v)) for v in values)


def _envelopes(ladders: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per controller: by direction at the worst phase, by phase at the worst direction,
    and the worst cell."""
    out: dict[str, Any] = {}
    for lab in dict.fromkeys(ld["controller"] for ld in ladders):
        mine = [ld for ld in ladders if ld["controller"] == lab]
        dirs = sorted({float(ld["direction_deg"]) for ld in mine})
        phases = list(dict.fromkeys(str(ld["phase"]) for ld in mine))
        by_dir = {
            f"{d:g}": _worst(
                [ld["largest_survived_Ns"] for ld in mine if float(ld["direction_deg"]) == d]
            )
            for d in dirs
        }
        by_phase = {
            p: _worst([ld["largest_survived_Ns"] for ld in mine if ld["phase"] == p])
            for p in phases
        }
        out[lab] = {
            "values": {k: v for k, v in mine[0].items() if "." in k},
            "by_direction_worst_phase_Ns": by_dir,
            "by_phase_worst_direction_Ns": by_phase,
            "worst_Ns": _worst([ld["largest_survived_Ns"] for ld in mine]),
        }
    return out


def envelope_result(
    ladders: Sequence[Ladder],
    searched: Sequence[tuple[LadderSearch, Mapping[int, Mapping[str, Any]]]],
    *,
    meta: Mapping[str, Any] | None = None,
    columns: Sequence[str] = (),
) -> dict[str, Any]:
    """The JSON table of a searched envelope (``columns``: the row columns kept per run
    besides ``run_id``, ``status``, ``error`` and ``wall_s``, e.g. a failure time).

    Returns
    -------
    dict with ``meta`` (as given, plus ``runs``, ``ladders``, ``non_monotone``),
    ``runs`` (per run: the ladder's labels, ``impulse_Ns``, ``survived``,
    ``fall_time_s``, ...), ``ladders`` (per ladder: ``largest_survived_Ns``, the largest
    impulse survived with all smaller ones survived, None if the first rung fell;
    ``first_fall_Ns``; ``monotone``) and ``envelope`` (per controller label: the
    envelope by direction at the worst phase, by phase at the worst direction, and the
    worst cell [N s], a ladder whose first rung fell counting as 0)
    """
    if len(ladders) != len(searched):
        raise ProblemDefinitionError(
            f"one search per ladder (got {len(searched)} for {len(ladders)} ladders)"
        )
    runs = [
        _run_record(ld, ri, rows[ri], columns)
        for ld, (_, rows) in zip(ladders, searched, strict=True)
        for ri in sorted(rows)
    ]
    table = [
        _ladder_record(ld, srch, rows) for ld, (srch, rows) in zip(ladders, searched, strict=True)
    ]
    info = dict(meta or {})
    info.update(
        runs=len(runs),
        ladders=len(table),
        non_monotone=sum(ld["monotone"] is False for ld in table),
        monotone_checked=sum(ld["monotone"] is not None for ld in table),
    )
    return {"meta": info, "runs": runs, "ladders": table, "envelope": _envelopes(table)}


def merge_results(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One envelope table of several (e.g. one per generator, run one after the other):
    the runs and ladders concatenated, the envelope recomputed; ``meta`` sums the runs,
    ladders, wall and simulated times and lists the parts' ``meta`` under ``parts``.

    Raises
    ------
    ProblemDefinitionError
        no table, or two tables holding the same (direction, phase, controller) ladder
    """
    if not results:
        raise ProblemDefinitionError("merge_results needs at least one envelope table (got 0)")
    runs = [r for res in results for r in res["runs"]]
    ladders = [ld for res in results for ld in res["ladders"]]
    seen: set[tuple[Any, ...]] = set()
    for ld in ladders:
        key = (ld["direction_deg"], ld["phase"], ld["controller"])
        if key in seen:
            raise ProblemDefinitionError(
                f"the tables to merge hold the ladder {key} twice: merge disjoint sweeps"
            )
        seen.add(key)
    metas = [dict(res.get("meta", {})) for res in results]
    meta = {**metas[0], "parts": metas}
    for name in ("wall_s", "simulated_s"):
        meta[name] = sum(float(m.get(name) or 0.0) for m in metas)
    meta.update(
        runs=len(runs),
        ladders=len(ladders),
        non_monotone=sum(ld["monotone"] is False for ld in ladders),
        monotone_checked=sum(ld["monotone"] is not None for ld in ladders),
    )
    return {"meta": meta, "runs": runs, "ladders": ladders, "envelope": _envelopes(ladders)}


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:g}"


def _md(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def _ablation(env: Mapping[str, Any], row_key: str | None) -> list[str]:
    """Rows: the values of ``row_key``; columns: the other controller values."""
    labels = list(env)
    if not labels:
        return ["(no controller)"]
    keys = list(env[labels[0]]["values"])
    if row_key is None or row_key not in keys:
        return _md(
            ["controller", "worst [N s]"], [[lab, _fmt(env[lab]["worst_Ns"])] for lab in labels]
        )
    rest = [k for k in keys if k != row_key]

    def col(values: Mapping[str, Any]) -> str:
        return ", ".join(f"{k}={json.dumps(values[k])}" for k in rest) or "worst [N s]"

    rows_v = list(dict.fromkeys(json.dumps(env[lab]["values"][row_key]) for lab in labels))
    cols = list(dict.fromkeys(col(env[lab]["values"]) for lab in labels))
    cell: dict[tuple[str, str], float] = {}
    for lab in labels:
        v = env[lab]["values"]
        cell[(json.dumps(v[row_key]), col(v))] = env[lab]["worst_Ns"]
    body = [[r.strip('"'), *(_fmt(cell.get((r, c))) for c in cols)] for r in rows_v]
    return _md([row_key, *cols], body)


def ablation_markdown(
    result: Mapping[str, Any], *, row_key: str | None = None, title: str = "Envelope"
) -> str:
    """The envelope's tables as Markdown: the ablation (worst cell per controller, rows
    ``row_key``, e.g. ``"generator.kind"``, columns the other controller values), the
    envelope per phase (worst direction), per direction (worst phase), and the ladders
    found non-monotone or with failed runs."""
    env = result["envelope"]
    meta = result.get("meta", {})
    out = [
        f"# {title}",
        "",
        f"{meta.get('ladders', 0)} ladders, {meta.get('runs', 0)} runs; search "
        f"{meta.get('search', '?')!r}; the largest impulse survived [N s] with every smaller "
        "rung survived ('-': none; a ladder whose first rung fell counts as 0 in the worst "
        "cases).",
        "",
        "## Ablation: the worst direction and phase",
        "",
        *_ablation(env, row_key),
        "",
        "## Per phase (the worst direction)",
        "",
    ]
    phases = list(dict.fromkeys(p for e in env.values() for p in e["by_phase_worst_direction_Ns"]))
    out += _md(
        ["controller", *phases, "worst"],
        [
            [
                lab,
                *(_fmt(e["by_phase_worst_direction_Ns"].get(p)) for p in phases),
                _fmt(e["worst_Ns"]),
            ]
            for lab, e in env.items()
        ],
    )
    dirs = list(dict.fromkeys(d for e in env.values() for d in e["by_direction_worst_phase_Ns"]))
    out += ["", "## Per direction [deg] (the worst phase)", ""]
    out += _md(
        ["controller", *dirs],
        [
            [lab, *(_fmt(e["by_direction_worst_phase_Ns"].get(d)) for d in dirs)]
            for lab, e in env.items()
        ],
    )
    bad = [ld for ld in result["ladders"] if ld["monotone"] is False or ld["errors"]]
    out += ["", "## Monotonicity", ""]
    out.append(
        f"{meta.get('monotone_checked', 0)} ladders run on every rung to check the "
        f"monotonicity assumption; {meta.get('non_monotone', 0)} not monotone."
    )
    for ld in bad:
        what = "not monotone" if ld["monotone"] is False else f"{ld['errors']} failed runs"
        out.append(
            f"- {ld['controller']}, {ld['direction_deg']:g} deg, {ld['phase']}: {what} "
            f"(survived per rung: {json.dumps(ld['outcomes'])})"
        )
    return "\n".join(out) + "\n"


def write_envelope(
    out: str | os.PathLike[str],
    result: Mapping[str, Any],
    *,
    row_key: str | None = None,
    plot: bool = True,
    stem: str = "envelope",
    title: str = "Envelope",
) -> dict[str, Path]:
    """Write ``STEM.json``, ``STEM.md`` (:func:`ablation_markdown` with ``title``) and,
    with ``plot``, ``STEM.png`` into the folder ``out``; returns their paths."""
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ProblemDefinitionError(f"out must be a folder (got the file {str(folder)!r})")
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"json": folder / f"{stem}.json", "markdown": folder / f"{stem}.md"}
    paths["json"].write_text(json.dumps(result, indent=1, default=float) + "\n")
    paths["markdown"].write_text(ablation_markdown(result, row_key=row_key, title=title))
    if plot:
        from ..viz.envelope_plots import polar_envelope

        paths["png"] = polar_envelope(result, folder / f"{stem}.png")
    return paths
