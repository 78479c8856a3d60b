"""The report of a result set (Markdown, HTML, plots) and the comparison of two sets.

The columns the report and :func:`compare_results` show are :class:`Metric` specs: given
by the caller, recorded by :func:`~robust_mpc.bench.runner.run_benchmark` from the levels
(``meta["metrics"]``), or else every numeric column of the rows. A scenario's
``[summary]`` table adds a threshold table: per group of the other swept keys, the largest
value of ``threshold_of`` whose run and every run with a smaller value passed (``ok``).
"""

from __future__ import annotations

import html
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .results import ResultSet, is_deterministic, read_results

__all__ = ["Metric", "compare_results", "render_report", "report_metrics", "threshold_table"]

#: row columns the engine writes about the run itself (never metrics)
ROW_COLUMNS = frozenset(
    {"run", "run_id", "scenario", "level", "seed", "file", "params", "config_digest"}
    | {"status", "error"}
)


@dataclass(frozen=True)
class Metric:
    """A column of the report.

    Attributes
    ----------
    key : the row column
    header : the table header (with the unit)
    fmt : format of a value (after ``scale``), e.g. ``"{:.2f}"``
    scale : factor applied to the value before formatting
    plot : title of a bar chart of the column over the runs (None: no chart)
    figure : file name of the chart (default: ``<key>.png``)
    log : logarithmic axis of the chart
    whisker : another column drawn as ``|`` marks on the bars (e.g. a 99th percentile)
    """

    key: str
    header: str
    fmt: str = "{:.4g}"
    scale: float = 1.0
    plot: str | None = None
    figure: str | None = None
    log: bool = False
    whisker: str | None = None


def _number(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)) and math.isfinite(v):
        return float(v)
    return None


def report_metrics(
    results: ResultSet, metrics: Sequence[Metric | Mapping[str, Any]] | None = None
) -> list[Metric]:
    """The report's columns: ``metrics``, else ``results.meta["metrics"]``, else every
    numeric (or boolean) column that is not bookkeeping, a sweep parameter or environment."""
    given = metrics if metrics is not None else results.meta.get("metrics")
    if given:
        return [m if isinstance(m, Metric) else Metric(**m) for m in given]
    keys: list[str] = []
    for r in results.rows:
        for k, v in r.items():
            generic = k not in ROW_COLUMNS and not k.startswith("param.")
            timed = is_deterministic(k) or k.startswith("time_")
            if generic and timed and k != "wall_s" and _number(v) is not None and k not in keys:
                keys.append(k)
    return [Metric(k, k) for k in keys]


def _fmt(spec: Metric | None, v: Any) -> str:
    if v is None or v == "":
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)) and spec is not None:
        try:
            return spec.fmt.format(v * spec.scale)
        except (ValueError, TypeError):
            return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def _html_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


# ------------------------------------------------------------------------------ compare


def compare_results(
    a: ResultSet, b: ResultSet, *, metrics: Sequence[str] | None = None
) -> dict[str, Any]:
    """The change from result set ``a`` (the baseline) to ``b``, run by run.

    Parameters
    ----------
    a, b : result sets
    metrics : columns to compare (default: the report's columns of ``b``, see
        :func:`report_metrics`)

    Returns
    -------
    dict with ``header`` and ``rows`` (run_id, metric, A, B, change, relative change), the
    run ids ``only_a`` and ``only_b``, and ``markdown`` (the table as text)
    """
    specs = {m.key: m for m in report_metrics(b)}
    keys = list(metrics) if metrics is not None else list(specs)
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
            spec = specs.get(k)
            if na is not None and nb is not None:
                d = nb - na
                rel = f"{100.0 * d / abs(na):+.1f} %" if na != 0 else ("0 %" if d == 0 else "")
                rows.append([rid, k, _fmt(spec, va), _fmt(spec, vb), f"{d:+.4g}", rel])
            elif va != vb:
                rows.append([rid, k, _fmt(spec, va), _fmt(spec, vb), "changed", ""])
    header = ["run", "metric", "A", "B", "B - A", "change"]
    only_a = [r for r in ia if r not in ib]
    only_b = [r for r in ib if r not in ia]
    md = _md_table(header, rows) if rows else "(no common runs)"
    if only_a:
        md += "\n\nonly in A: " + ", ".join(only_a)
    if only_b:
        md += "\n\nonly in B: " + ", ".join(only_b)
    return {"header": header, "rows": rows, "only_a": only_a, "only_b": only_b, "markdown": md}


# ------------------------------------------------------------------------------ summaries


def _column(rows: Sequence[Mapping[str, Any]], name: str) -> str:
    """A swept key's ``param.`` column if the rows have one, else the column itself."""
    return f"param.{name}" if any(f"param.{name}" in r for r in rows) else name


def _threshold_groups(
    rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]
) -> dict[tuple[Any, ...], list[tuple[float, bool]]]:
    mine = [r for r in rows if r.get("scenario") == summary.get("scenario")]
    value_col = _column(mine, summary["threshold_of"])
    by_cols = [_column(mine, k) for k in summary.get("by") or ()]
    groups: dict[tuple[Any, ...], list[tuple[float, bool]]] = {}
    for r in mine:
        v = _number(r.get(value_col))
        if v is None:
            continue
        key = tuple(str(r.get(c)) for c in by_cols)
        ok = r.get("status") == "ok" and bool(r.get(summary["ok"]))
        groups.setdefault(key, []).append((v, ok))
    return groups


def threshold_table(
    rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]
) -> tuple[list[str], list[list[str]]]:
    """Per group of ``summary["by"]``, the largest value of ``summary["threshold_of"]``
    whose run and every run with a smaller value passed (``summary["ok"]`` true and status
    ``ok``); ``"-"`` if the smallest failed. Returns (header, rows)."""
    thr, ok = summary["threshold_of"], summary["ok"]
    header = [*(summary.get("by") or ()), f"largest {thr} with every smaller one {ok}"]
    header += [f"{ok}", f"not {ok}"]
    out = []
    for key, pts in _threshold_groups(rows, summary).items():
        pts = sorted(pts)
        best: float | None = None
        for v, passed in pts:
            if not passed:
                break
            best = v
        passed_s = ", ".join(f"{v:g}" for v, p in pts if p) or "-"
        failed_s = ", ".join(f"{v:g}" for v, p in pts if not p) or "-"
        out.append([*key, "-" if best is None else f"{best:g}", passed_s, failed_s])
    return header, out


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_").lower() or "summary"


# ------------------------------------------------------------------------------ plots


def _bars(plt: Any, ok: Sequence[Mapping[str, Any]], m: Metric, path: Path) -> bool:
    vals = [_number(r.get(m.key)) for r in ok]
    if not any(v is not None for v in vals):
        return False
    ids = [r["run_id"] for r in ok]
    y = list(range(len(ids)))
    fig, ax = plt.subplots(figsize=(8, 0.9 + 0.28 * len(ids)))
    ax.barh(y, [v or 0.0 for v in vals], color="tab:blue")
    if m.whisker is not None:
        hi = [_number(r.get(m.whisker)) for r in ok]
        ax.plot([h if h is not None else math.nan for h in hi], y, "k|", ms=10, label=m.whisker)
        ax.legend(loc="lower right", fontsize=7)
    ax.set_yticks(y, ids, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(m.header)
    if m.log:
        ax.set_xscale("log")
    ax.set_title(m.plot or m.header, fontsize=9)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _threshold_plot(
    plt: Any, rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any], path: Path
) -> bool:
    groups = _threshold_groups(rows, summary)
    if not groups:
        return False
    fig, ax = plt.subplots(figsize=(7, 3.5))
    by = list(summary.get("by") or ())
    for key, pts in groups.items():
        pts = sorted(pts)
        label = ", ".join(f"{k}={v}" for k, v in zip(by, key, strict=True)) or summary["scenario"]
        ax.plot([p[0] for p in pts], [float(p[1]) for p in pts], "o-", label=label)
    ax.set_yticks([0, 1], [f"not {summary['ok']}", summary["ok"]])
    ax.set_xlabel(summary["threshold_of"])
    ax.set_title(f"{summary['scenario']}: {summary['ok']}", fontsize=9)
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def _plots(
    rows: Sequence[Mapping[str, Any]],
    metrics: Sequence[Metric],
    summaries: Sequence[Mapping[str, Any]],
    figdir: Path,
) -> list[tuple[str, str]]:
    """The report's figures (needs matplotlib); returns (title, relative path)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        return []
    figdir.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r.get("status") == "ok"]
    out = []
    for m in metrics:
        if m.plot is None:
            continue
        fname = m.figure or f"{_slug(m.key)}.png"
        if _bars(plt, ok, m, figdir / fname):
            out.append((m.plot, f"{figdir.name}/{fname}"))
    for s in summaries:
        fname = f"summary_{_slug(s['scenario'])}.png"
        if _threshold_plot(plt, rows, s, figdir / fname):
            out.append((f"{s['scenario']}: {s['ok']}", f"{figdir.name}/{fname}"))
    return out


# ------------------------------------------------------------------------------ report

#: the launcher's environment in the report, in this order
ENV_KEYS: tuple[str, ...] = (
    "started",
    "backend",
    "workers",
    "scheduler",
    "runs",
    "wall_s",
    "git_revision",
    "machine",
)


def _sections(
    res: ResultSet, metrics: Sequence[Metric]
) -> tuple[list[str], list[list[str]], list[list[str]], list[list[str]]]:
    rows = list(res.rows)
    shown = [m for m in metrics if any(r.get(m.key) is not None for r in rows)]
    header = ["run", "level", "status"] + [m.header for m in shown]
    table = [
        [r["run_id"], r.get("level", ""), r.get("status", "")]
        + [_fmt(m, r.get(m.key)) for m in shown]
        for r in rows
    ]
    errors = [[r["run_id"], r.get("error", "")] for r in rows if r.get("status") != "ok"]
    m = res.meta
    env = [[k, str(m.get(k, ""))] for k in ENV_KEYS if k in m]
    env += [[k, str(v)] for k, v in m.items() if k.startswith("version.")]
    return header, table, errors, env


def render_report(
    results_dir: str | os.PathLike[str],
    *,
    baseline: str | os.PathLike[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    plots: bool = True,
    metrics: Sequence[Metric] | None = None,
) -> dict[str, Path]:
    """Write ``report.md`` and ``report.html`` (tables, summaries, plots, the comparison
    with a baseline).

    Parameters
    ----------
    results_dir : folder of :func:`~robust_mpc.bench.results.write_results`
    baseline : another results folder; the report then ends with :func:`compare_results`
    out : folder of the report (default: ``results_dir``)
    plots : draw the figures (matplotlib)
    metrics : the columns (default: see :func:`report_metrics`)

    Returns
    -------
    dict ``{"markdown": path, "html": path}`` and the figure paths by file stem
    """
    res = read_results(results_dir)
    base = read_results(baseline) if baseline is not None else None
    d = Path(out) if out is not None else Path(results_dir)
    d.mkdir(parents=True, exist_ok=True)
    specs = report_metrics(res, metrics)
    rows = list(res.rows)
    header, table, errors, env = _sections(res, specs)
    summaries = [s for s in res.meta.get("summaries") or () if isinstance(s, Mapping)]
    thresholds = [(s, *threshold_table(rows, s)) for s in summaries]
    figs = _plots(rows, specs, summaries, d / "figures") if plots else []
    cmp = None
    if base is not None:
        cmp = compare_results(base, res, metrics=[m.key for m in specs])
    name = Path(results_dir).resolve().name
    n_ok = sum(r.get("status") == "ok" for r in rows)
    md = [f"# Benchmark report: {name}", ""]
    md += [f"{len(rows)} runs, {n_ok} ok. Times are wall-clock on the machine below (runs in "]
    md[-1] += "parallel share its cores)."
    md += ["", "## Results", "", _md_table(header, table), ""]
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>robust-mpc benchmark</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;"
        "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "td:first-child{text-align:left}</style></head><body>",
        f"<h1>Benchmark report: {html.escape(name)}</h1>",
        "<h2>Results</h2>",
        _html_table(header, table),
    ]
    for s, th, tr in thresholds:
        title = f"Summary: {s['scenario']}"
        md += [f"## {title}", "", _md_table(th, tr), ""]
        parts += [f"<h2>{html.escape(title)}</h2>", _html_table(th, tr)]
    if errors:
        md += ["## Failed runs", "", _md_table(["run", "error"], errors), ""]
        parts += ["<h2>Failed runs</h2>", _html_table(["run", "error"], errors)]
    for title, rel in figs:
        md += [f"![{title}]({rel})", ""]
        t, r = html.escape(title), html.escape(rel)
        parts.append(f"<h3>{t}</h3><img src='{r}' alt='{t}'>")
    if cmp is not None and baseline is not None:
        md += [f"## Against the baseline {Path(baseline).resolve().name}", ""]
        md += ["A = baseline, B = this run.", "", cmp["markdown"], ""]
        parts += ["<h2>Against the baseline</h2><p>A = baseline, B = this run.</p>"]
        parts.append(_html_table(cmp["header"], cmp["rows"]))
    md += ["## Environment", "", _md_table(["", ""], env), ""]
    parts += ["<h2>Environment</h2>", _html_table(["", ""], env), "</body></html>"]
    mdp, hp = d / "report.md", d / "report.html"
    mdp.write_text("\n".join(md))
    hp.write_text("\n".join(parts))
    paths = {"markdown": mdp, "html": hp}
    paths.update({Path(rel).stem: d / rel for _, rel in figs})
    return paths
