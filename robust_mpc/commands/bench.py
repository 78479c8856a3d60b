"""``robust-mpc bench``: scripted walking benchmarks (run / report / compare).

``bench run SCENARIOS... --out DIR`` validates the scenario files (TOML, see
``docs/scenarios.md``), expands their sweeps, runs every point on a local process pool (or
serially, or on a Dask cluster with ``--scheduler``) and writes ``DIR/results.csv`` and
``DIR/results.json``. ``bench report DIR`` renders ``report.md`` / ``report.html`` with
plots; ``bench compare A B`` prints the change between two result sets.

This module is the application layer: it registers the cart-table and physics levels of
:mod:`robust_mpc.problems.scenario_levels` with the generic :mod:`robust_mpc.scenarios`.
"""

from __future__ import annotations

import argparse
import sys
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


def resolve(items: list[str]) -> list[Path]:
    """Scenario arguments -> files: a file, a folder (its ``*.toml``), a shipped name, or ``all``."""
    from ..exceptions import ProblemDefinitionError

    files: list[Path] = []
    known = shipped()
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
            if not found:
                raise ProblemDefinitionError(f"{item}: no *.toml scenario in this folder")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        elif item == "all":
            files.extend(known.values())
        elif item in known:
            files.append(known[item])
        elif item.endswith(".toml"):
            raise ProblemDefinitionError(f"{item}: no such scenario file")
        else:
            import difflib

            close = difflib.get_close_matches(item, list(known), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ProblemDefinitionError(
                f"{item!r} is neither a file, a folder nor a shipped scenario (see "
                f"'robust-mpc bench list'){hint}"
            )
    return files


def _parse_value(text: str) -> Any:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_overrides(items: list[str]) -> list[tuple[str, Any]]:
    """``section.key=value`` (value in TOML syntax; bare words are strings)."""
    from ..exceptions import ProblemDefinitionError

    out = []
    for it in items:
        if "=" not in it:
            raise ProblemDefinitionError(f"--set needs section.key=value (got {it!r})")
        k, v = it.split("=", 1)
        if "." not in k.strip():
            raise ProblemDefinitionError(f"--set needs section.key=value (got {it!r})")
        out.append((k.strip(), _parse_value(v.strip())))
    return out


def load(files: list[Path], overrides: list[tuple[str, Any]] = ()):  # type: ignore[assignment]
    """Read, override (``--set``) and validate scenario files with the registered levels."""
    from ..problems.scenario_levels import levels
    from ..scenarios import _read_toml, parse_scenario

    reg = levels()
    scs = []
    for f in files:
        data = _read_toml(f)
        for key, val in overrides:
            node = data
            parts = key.split(".")
            for p in parts[:-1]:
                node = node.setdefault(p, {})
                if not isinstance(node, dict):
                    from ..exceptions import ProblemDefinitionError

                    raise ProblemDefinitionError(f"--set {key}: {p!r} is not a table in {f}")
            node[parts[-1]] = val
            # an override replaces a sweep over the same key
            sw = data.get("sweep", {})
            if isinstance(sw, dict):
                sw.pop(key, None)
        scs.append(parse_scenario(data, source=str(f), levels=reg))
    return scs, reg


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench_command", metavar="{run,report,compare,list}")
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
        "--workers",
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
    parser.set_defaults(_bench_parser=parser)


def _run(args: argparse.Namespace) -> int:
    from ..scenarios import render_report, run_benchmark, write_results

    scs, reg = load(resolve(args.scenarios), parse_overrides(args.overrides))
    runs = [r for s in scs for r in s.runs()]
    if args.dry_run:
        for r in runs:
            print(f"{r.run_id}  ({r.level}, {r.source})")
        print(f"{len(runs)} runs")
        return 0
    backend = "serial" if args.serial else ("dask" if args.scheduler else "process")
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
        paths = render_report(args.out)
        print(f"report: {paths['markdown']}, {paths['html']}")
    return 1 if bad else 0


def run(args: argparse.Namespace) -> int:
    from ..exceptions import ProblemDefinitionError
    from ..scenarios import compare_results, read_results, render_report

    cmd = getattr(args, "bench_command", None)
    try:
        if cmd == "run":
            return _run(args)
        if cmd == "report":
            paths = render_report(
                args.results, baseline=args.baseline, out=args.out, plots=not args.no_plots
            )
            print(f"report: {paths['markdown']}, {paths['html']}")
            return 0
        if cmd == "compare":
            cmp = compare_results(read_results(args.a), read_results(args.b), metrics=args.metrics)
            print(cmp["markdown"])
            if args.out:
                Path(args.out).write_text(cmp["markdown"] + "\n")
            return 0
        if cmd == "list":
            from ..scenarios import load_scenario

            for stem, path in shipped().items():
                sc = load_scenario(path)
                n = len(sc.runs())
                print(
                    f"{stem:32s} {sc.level:10s} {n:3d} run{'s' if n != 1 else ' '}  "
                    f"{sc.config['scenario']['description']}"
                )
            return 0
    except ProblemDefinitionError as exc:
        print(f"robust-mpc bench: error: {exc}", file=sys.stderr)
        return 2
    args._bench_parser.print_help()
    return 0
