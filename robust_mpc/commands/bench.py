"""``robust-mpc bench``: scripted walking benchmarks (run / report / compare).

``bench run SCENARIOS... --out DIR`` validates the scenario files (TOML, see
``docs/scenarios.md``), expands their sweeps, runs every point on a local process pool (or
serially, or on a Dask cluster with ``--scheduler``) and writes ``DIR/results.csv`` and
``DIR/results.json``. ``bench report DIR`` renders ``report.md`` / ``report.html`` with
plots; ``bench compare A B`` prints the change between two result sets. ``bench envelope
[SCENARIO]`` runs the push envelope (``docs/push_envelope.md``): an impulse-ladder search
per (direction, phase, controller) of a scenario's sweep, on the same pool.

This module is the application layer: it hands the walking schema, report columns and the
cart-table and physics levels of :mod:`robust_mpc.problems.scenario_levels` to the generic
engine :mod:`robust_mpc.bench`. Bad arguments (unknown scenarios, override syntax or keys,
back-end options, missing results folders) raise a
:class:`~robust_mpc.exceptions.ProblemDefinitionError` subclass before anything runs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

HELP = "scripted walking benchmarks: run scenario files, report, compare result sets"


def shipped_dir() -> Path:
    """Folder of the shipped scenarios (``problems/scenarios``, installed as package data)."""
    from .. import problems

    return Path(problems.__file__).resolve().parent / "scenarios"


def shipped() -> dict[str, Path]:
    """Shipped scenario files by stem."""
    return {p.stem: p for p in sorted(shipped_dir().glob("*.toml"))}


def shipped_names() -> dict[str, Path]:
    """Shipped scenario files by their ``[scenario] name`` (files that do not parse skipped)."""
    from ..bench import ScenarioError, read_toml

    out: dict[str, Path] = {}
    for path in shipped().values():
        try:
            name = read_toml(path).get("scenario", {}).get("name")
        except ScenarioError:
            continue
        if isinstance(name, str):
            out.setdefault(name, path)
    return out


def _is_envelope(path: Path) -> bool:
    """A push-envelope scenario (tagged ``envelope``): ``bench envelope`` runs it, ``all``
    leaves it out (its full grid is some thousand walks)."""
    from ..bench import ScenarioError, read_toml

    try:
        tags = read_toml(path).get("scenario", {}).get("tags", [])
    except ScenarioError:
        return False
    return isinstance(tags, list) and "envelope" in tags


def resolve(items: list[str]) -> list[Path]:
    """Scenario arguments -> files: a file, a folder (its ``*.toml``), a shipped file stem or
    scenario name (e.g. ``physics_push_sweep`` or ``physics/push-sweep``), or ``all`` (the
    shipped scenarios but the push envelopes, see :func:`_is_envelope`).

    Raises
    ------
    ScenarioNotFoundError
        for an argument that is none of these (with the closest shipped name)
    """
    from ..bench import ScenarioNotFoundError

    files: list[Path] = []
    known = shipped()
    names = shipped_names() if not all(Path(i).exists() or i in known for i in items) else {}
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
            if not found:
                raise ScenarioNotFoundError(f"{item}: no *.toml scenario in this folder")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        elif item == "all":
            files.extend(p for p in known.values() if not _is_envelope(p))
        elif item in known:
            files.append(known[item])
        elif item in names:
            files.append(names[item])
        elif item.endswith(".toml"):
            raise ScenarioNotFoundError(f"{item}: no such scenario file")
        else:
            import difflib

            close = difflib.get_close_matches(item, [*known, *names], n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioNotFoundError(
                f"{item!r} is neither a file, a folder nor a shipped scenario (see "
                f"'robust-mpc bench list'){hint}"
            )
    return files


def load(files: list[Path], overrides: Sequence[tuple[str, Any]] = ()) -> tuple[list[Any], Any]:
    """Read, override (``--set``) and validate scenario files with the walking levels."""
    from ..bench import load_scenario
    from ..problems.scenario_levels import SCHEMA, levels

    reg = levels()
    scs = [load_scenario(f, levels=reg, schema=SCHEMA, overrides=overrides) for f in files]
    return scs, reg


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench_command", metavar="{run,report,compare,list,envelope}")
    p = sub.add_parser(
        "run",
        help="run scenarios (and their sweeps); write results.csv/json",
        description="Run scenario files and write DIR/results.csv and DIR/results.json.",
    )
    p.add_argument(
        "scenarios",
        nargs="+",
        metavar="SCENARIO",
        help="TOML files, folders of them, shipped names (see 'bench list') or 'all'",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="results folder")
    p.add_argument(
        "--jobs",
        "-j",
        "--workers",
        dest="workers",
        type=int,
        default=None,
        help="processes of the pool / workers of a local Dask cluster (default: CPUs)",
    )
    p.add_argument("--serial", action="store_true", help="run in this process, one after the other")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="Dask scheduler address tcp://host:port, or 'local' for a LocalCluster",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a key of every scenario, e.g. --set gait.n_steps=2 (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--report", action="store_true", help="also render the report")
    p.add_argument("--dry-run", action="store_true", help="validate and list the runs only")
    p = sub.add_parser(
        "report",
        help="render report.md / report.html with plots",
        description="Render DIR/report.md and DIR/report.html from DIR/results.json.",
    )
    p.add_argument("results", metavar="DIR")
    p.add_argument("--baseline", default=None, metavar="DIR", help="results to compare against")
    p.add_argument("--out", default=None, metavar="DIR", help="report folder (default: DIR)")
    p.add_argument("--no-plots", action="store_true")
    p = sub.add_parser(
        "compare",
        help="the change from result set A to B",
        description="Print the change of the report metrics from A (baseline) to B.",
    )
    p.add_argument("a", metavar="A")
    p.add_argument("b", metavar="B")
    p.add_argument(
        "--metrics", nargs="+", default=None, help="metrics to compare (default: the report's)"
    )
    p.add_argument("--out", default=None, metavar="FILE", help="also write the Markdown table here")
    sub.add_parser(
        "list", help="list the shipped scenarios", description="List the shipped scenarios."
    )
    _add_envelope_arguments(sub)
    parser.set_defaults(_bench_parser=parser)


def _check_out(path: str | None) -> None:
    if path is not None and Path(path).exists() and not Path(path).is_dir():
        from ..bench import ResultsError

        raise ResultsError(f"--out {path}: a file, not a folder")


def _run(args: argparse.Namespace) -> int:
    from ..bench import (
        BackendError,
        check_backend,
        parse_overrides,
        render_report,
        run_benchmark,
        write_results,
    )
    from ..problems.scenario_levels import REPORT_METRICS

    if args.workers is not None and args.workers < 1:
        raise BackendError(f"--jobs must be an integer >= 1 (got {args.workers})")
    backend = "serial" if args.serial else "process"
    backend = check_backend(backend, args.workers, args.scheduler)
    _check_out(args.out)
    overrides = parse_overrides(args.overrides)
    scs, reg = load(resolve(args.scenarios), overrides)
    runs = [r for s in scs for r in s.runs()]
    if args.dry_run:
        for r in runs:
            print(f"{r.run_id}  ({r.level}, {r.source})")
        print(f"{len(runs)} runs")
        return 0
    res = run_benchmark(
        scs,
        reg,
        backend=backend,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
    )
    csv_path, json_path = write_results(args.out, res)
    bad = [r for r in res.rows if r["status"] != "ok"]
    print(
        f"{len(res.rows)} runs ({backend}) in {res.meta['wall_s']:.1f} s -> {csv_path}, {json_path}"
    )
    for r in bad:
        print(f"  failed: {r['run_id']}: {r['error']}", file=sys.stderr)
    if args.report:
        paths = render_report(args.out, metrics=REPORT_METRICS)
        print(f"report: {paths['markdown']}, {paths['html']}")
    return 1 if bad else 0


def _report(args: argparse.Namespace) -> int:
    from ..bench import render_report
    from ..bench.results import results_file
    from ..problems.scenario_levels import REPORT_METRICS

    results_file(args.results)
    if args.baseline is not None:
        results_file(args.baseline)
    _check_out(args.out)
    paths = render_report(
        args.results,
        baseline=args.baseline,
        out=args.out,
        plots=not args.no_plots,
        metrics=REPORT_METRICS,
    )
    print(f"report: {paths['markdown']}, {paths['html']}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from ..bench import ResultsError, compare_results, read_results
    from ..bench.schema import suggest
    from ..problems.scenario_levels import REPORT_METRICS

    a, b = read_results(args.a), read_results(args.b)
    metrics = args.metrics
    if metrics is None:
        metrics = [m.key for m in REPORT_METRICS]
    else:
        known = sorted({k for r in (*a.rows, *b.rows) for k in r})
        for m in metrics:
            if m not in known:
                raise ResultsError(
                    f"--metrics {m!r} is not a column of {args.a} or {args.b}{suggest(m, known)}"
                )
    cmp = compare_results(a, b, metrics=metrics)
    print(cmp["markdown"])
    if args.out:
        Path(args.out).write_text(cmp["markdown"] + "\n")
    return 0


def _list() -> int:
    from ..bench import load_scenario
    from ..problems.scenario_levels import SCHEMA, levels

    reg = levels()
    for stem, path in shipped().items():
        sc = load_scenario(path, levels=reg, schema=SCHEMA)
        n = len(sc.runs())
        print(
            f"{stem:32s} {sc.level:10s} {n:3d} run{'s' if n != 1 else ' '}  "
            f"{sc.config['scenario']['description']}"
        )
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the ``bench`` sub-command; bad arguments raise a
    :class:`~robust_mpc.exceptions.ProblemDefinitionError` subclass before anything runs."""
    cmd = getattr(args, "bench_command", None)
    if cmd == "run":
        return _run(args)
    if cmd == "report":
        return _report(args)
    if cmd == "compare":
        return _compare(args)
    if cmd == "list":
        return _list()
    if cmd == "envelope":
        return _envelope(args)
    args._bench_parser.print_help()
    return 0


# ------------------------------------------------------------------------------ envelope


#: the row columns of a physics run the envelope's JSON keeps per run
_ENVELOPE_COLUMNS = ("fall_time_s", "push_time_s", "simulated_s")
#: the envelope's files: push_envelope.json/.md/.png, the ablation by generator
_ENVELOPE_FILES: dict[str, Any] = {
    "stem": "push_envelope",
    "title": "Push envelope",
    "row_key": "generator.kind",
}


def _add_envelope_arguments(sub: Any) -> None:
    from ..bench.envelope import SEARCHES

    p = sub.add_parser(
        "envelope",
        help="the push envelope: an impulse-ladder search per direction, phase and controller",
        description="Search the impulse ladder of every (direction, phase, controller) of a "
        "scenario's sweep (the swept key of [summary] threshold_of is the ladder) and write "
        "push_envelope.json, push_envelope.md and push_envelope.png. Without options: the "
        "full shipped sweep (push_envelope).",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="push_envelope",
        metavar="SCENARIO",
        help="a TOML file or shipped name (default: push_envelope; push_envelope_quick is "
        "the quick variant)",
    )
    p.add_argument(
        "--out", default="push_envelope", metavar="DIR", help="output folder (default: %(default)s)"
    )
    p.add_argument(
        "--search",
        choices=SEARCHES,
        default="ascend",
        help="ascend: from the smallest rung up to the first fall; bisect: bisection over the "
        "rungs; full: every rung (both others assume that survival is monotone in the "
        "impulse) (default: %(default)s)",
    )
    p.add_argument(
        "--check-monotone",
        type=int,
        default=4,
        metavar="N",
        help="ladders (spread over the sweep) run on every rung to check the monotonicity "
        "assumption (default: %(default)s)",
    )
    p.add_argument(
        "--steps-after",
        type=float,
        default=0.0,
        metavar="N",
        help="each walk ends N step cycles after the push (0, the default: the whole walk; a "
        "short window misses late falls, see docs/push_envelope.md)",
    )
    p.add_argument(
        "--sweep",
        dest="sweeps",
        action="append",
        default=[],
        metavar="KEY=[V,...]",
        help="replace the values of a swept key, e.g. --sweep push.phase='[\"mid-single\"]' "
        "(repeatable)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a key of the scenario (repeatable)",
    )
    p.add_argument("--jobs", "-j", dest="workers", type=int, default=None, help="processes")
    p.add_argument("--serial", action="store_true", help="run in this process")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="a Dask scheduler")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plot", action="store_true", help="no push_envelope.png")
    p.add_argument("--dry-run", action="store_true", help="validate and list the ladders only")
    p.add_argument(
        "--merge",
        nargs="+",
        default=None,
        metavar="DIR",
        help="run nothing: merge the push_envelope.json of these folders (disjoint sweeps) "
        "into --out",
    )


def _replace_sweeps(sc: Any, items: Sequence[tuple[str, Any]]) -> Any:
    """The scenario with the values of some swept keys replaced (each point validated)."""
    import dataclasses

    from ..bench import OverrideError
    from ..bench.schema import suggest

    sweep = dict(sc.sweep)
    for key, values in items:
        if key not in sweep:
            raise OverrideError(
                f"--sweep {key}: not a swept key of {sc.name} (swept: {', '.join(sweep)})"
                f"{suggest(key, sweep)}"
            )
        if not isinstance(values, list) or not values:
            raise OverrideError(
                f"--sweep {key} must be a non-empty list of values (got {values!r})"
            )
        sweep[key] = tuple(values)
    return dataclasses.replace(sc, sweep=tuple(sweep.items()))


def _envelope(args: argparse.Namespace) -> int:
    import functools
    import time

    from ..bench import BackendError, ScenarioError, check_backend, environment, parse_overrides
    from ..bench.envelope import (
        envelope_result,
        execute_point,
        monotone_checks,
        search_ladders,
        write_envelope,
    )
    from ..bench.runner import _executor
    from ..problems.scenario_levels import envelope_ladders, run_physics

    if args.workers is not None and args.workers < 1:
        raise BackendError(f"--jobs must be an integer >= 1 (got {args.workers})")
    if args.check_monotone < 0:
        raise BackendError(f"--check-monotone must be >= 0 (got {args.check_monotone})")
    if not args.steps_after >= 0:
        raise BackendError(f"--steps-after must be >= 0 step cycles (got {args.steps_after})")
    backend = check_backend("serial" if args.serial else "process", args.workers, args.scheduler)
    _check_out(args.out)
    if args.merge:
        return _merge_envelopes(args.merge, args.out, plot=not args.no_plot)
    scs, _ = load(resolve([args.scenario]), parse_overrides(args.overrides))
    sc = _replace_sweeps(scs[0], parse_overrides(args.sweeps))
    ladder_key = (sc.summary or {}).get("threshold_of")
    if sc.level != "physics" or ladder_key is None:
        raise ScenarioError(
            f"{sc.source}: the push envelope needs a physics scenario whose [summary] "
            f"threshold_of names the swept ladder key (got level={sc.level!r}, "
            f"threshold_of={ladder_key!r})"
        )
    ladders = envelope_ladders(sc.runs(), ladder=ladder_key)
    check = monotone_checks(len(ladders), args.check_monotone)
    if args.dry_run:
        for i, ld in enumerate(ladders):
            full = " (every rung)" if i in check else ""
            print(
                f"{ld.labels['controller']}, {ld.labels['direction_deg']:g} deg, "
                f"{ld.labels['phase']}: {', '.join(f'{v:g}' for v in ld.impulses)} N s{full}"
            )
        print(f"{len(ladders)} ladders, at most {sum(len(ld.impulses) for ld in ladders)} runs")
        return 0
    steps_after = args.steps_after if args.steps_after > 0 else None
    fn = functools.partial(run_physics, steps_after=steps_after)
    evaluate = functools.partial(execute_point, fn=fn)
    bar = None
    if not args.no_progress:
        from tqdm.auto import tqdm

        bar = tqdm(desc="envelope", unit="run", file=sys.stderr)
    t0 = time.perf_counter()
    with _executor(backend, args.workers, args.scheduler, len(ladders)) as ex:
        searched = search_ladders(
            ladders,
            evaluate,
            executor=ex,
            search=args.search,
            check=check,
            progress=None if bar is None else (lambda n: bar.update(1)),
        )
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    runs = [row for _, rows in searched for row in rows.values()]
    meta = {
        "scenario": sc.name,
        "source": sc.source,
        "ladder_key": ladder_key,
        "search": args.search,
        "steps_after": steps_after,
        "backend": backend,
        "workers": args.workers,
        "wall_s": wall,
        "run_wall_s_mean": sum(r["wall_s"] for r in runs) / max(1, len(runs)),
        "simulated_s": sum(r.get("simulated_s") or 0.0 for r in runs),
        **environment(),
    }
    result = envelope_result(ladders, searched, meta=meta, columns=_ENVELOPE_COLUMNS)
    paths = write_envelope(args.out, result, plot=not args.no_plot, **_ENVELOPE_FILES)
    bad = [r for r in result["runs"] if r["status"] != "ok"]
    print(
        f"{len(runs)} runs of {len(ladders)} ladders ({backend}) in {wall:.1f} s -> "
        + ", ".join(str(p) for p in paths.values())
    )
    for r in bad:
        print(f"  failed: {r['run_id']}: {r['error']}", file=sys.stderr)
    return 1 if bad else 0


def _merge_envelopes(folders: Sequence[str], out: str, *, plot: bool) -> int:
    import json

    from ..bench import ResultsError
    from ..bench.envelope import merge_results, write_envelope

    tables = []
    for folder in folders:
        path = Path(folder) / "push_envelope.json"
        if not path.is_file():
            raise ResultsError(f"--merge {folder}: no push_envelope.json in this folder")
        tables.append(json.loads(path.read_text()))
    paths = write_envelope(out, merge_results(tables), plot=plot, **_ENVELOPE_FILES)
    print("merged -> " + ", ".join(str(p) for p in paths.values()))
    return 0
