"""Running a benchmark: every run of every scenario, serially, on a process pool or on Dask.

Runs are independent: :func:`run_benchmark` runs them serially, on a local process pool
(default) or on a Dask distributed cluster (``scheduler="tcp://..."`` or ``"local"`` for a
:class:`distributed.LocalCluster`), all through the same ``concurrent.futures`` code path,
and returns the rows in run order whatever the back-end.
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import dataclasses
import datetime
import json
import math
import multiprocessing
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..exceptions import ProblemDefinitionError
from .levels import Level, as_levels
from .results import ResultSet, environment, scenario_digest
from .sweeps import Run, Scenario, expand

__all__ = ["BACKENDS", "BackendError", "check_backend", "run_benchmark"]

#: execution back-ends of :func:`run_benchmark`
BACKENDS = ("serial", "process", "dask")
_ADDRESS_PREFIXES = ("tcp://", "tls://", "inproc://", "ws://", "wss://", "ucx://")


class BackendError(ProblemDefinitionError):
    """An execution back-end, worker count or Dask scheduler address is not valid."""


def check_backend(backend: str, workers: int | None, scheduler: str | None) -> str:
    """Validate the execution options before anything runs; returns the back-end
    (``"dask"`` when a scheduler is given).

    Raises
    ------
    BackendError
        naming the option, what was expected and what was received
    """
    if scheduler is not None:
        if not isinstance(scheduler, str) or not (
            scheduler == "local" or scheduler.startswith(_ADDRESS_PREFIXES)
        ):
            raise BackendError(
                f"scheduler must be 'local' or an address like 'tcp://host:8786' "
                f"(got {scheduler!r})"
            )
        backend = "dask"
    if backend not in BACKENDS:
        raise BackendError(
            f"backend must be one of {', '.join(map(repr, BACKENDS))} (got {backend!r})"
        )
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise BackendError(f"workers must be an integer >= 1 (got {workers!r})")
    return backend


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
    except Exception as exc:
        row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    row["worker"] = f"{platform.node()}:{os.getpid()}"
    row.update(environment())
    return row


class _SerialExecutor(cf.Executor):
    """``concurrent.futures`` interface, in this process, one call at a time (on submit)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        fut: cf.Future[Any] = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            fut.set_exception(exc)
        return fut


class _DaskExecutor:
    """A Dask ``Client`` (to ``address`` or a new ``LocalCluster``) as an executor."""

    def __init__(self, address: str, workers: int | None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ModuleNotFoundError as exc:
            raise BackendError(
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
            self.client = Client(address, timeout=30)
        self.executor = self.client.get_executor(pure=False)

    def __enter__(self) -> Any:
        return self.executor

    def __exit__(self, *exc: object) -> None:
        self.executor.shutdown(wait=True)
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def _executor(backend: str, workers: int | None, scheduler: str | None, n_runs: int) -> Any:
    if backend == "serial":
        return _SerialExecutor()
    if backend == "process":
        n = workers or min(os.cpu_count() or 1, max(1, n_runs))
        return cf.ProcessPoolExecutor(
            max_workers=n, mp_context=multiprocessing.get_context("spawn")
        )
    return _DaskExecutor(scheduler or "local", workers)


def _collect(
    scenarios: Sequence[Scenario | Run], reg: dict[str, Level]
) -> tuple[list[Run], list[dict[str, Any]]]:
    """The runs (sweeps expanded, ids unique, levels known) and the scenarios' summaries."""
    runs: list[Run] = []
    summaries: list[dict[str, Any]] = []
    for s in scenarios:
        if isinstance(s, Scenario):
            runs.extend(expand(s))
            if s.summary is not None:
                summaries.append({"scenario": s.name, **s.summary})
        else:
            runs.append(s)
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
    return runs, summaries


def _metric_meta(runs: Sequence[Run], reg: dict[str, Level], metrics: Any) -> list[Any] | None:
    if metrics is None:
        seen: list[Any] = []
        for name in dict.fromkeys(r.level for r in runs):
            for m in reg[name].metrics or ():
                if all(m.key != s.key for s in seen):
                    seen.append(m)
        metrics = seen or None
    if metrics is None:
        return None
    return [dataclasses.asdict(m) for m in metrics]


def run_benchmark(
    scenarios: Sequence[Scenario | Run],
    levels: Mapping[str, Any],
    *,
    backend: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | Callable[[int, int], None] = False,
    metrics: Sequence[Any] | None = None,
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
    metrics : the :class:`~robust_mpc.bench.report.Metric` columns recorded in
        ``meta["metrics"]`` for the report (default: the levels' ``metrics``)

    Returns
    -------
    ResultSet
        rows in run order, whatever the back-end: ``run``, ``run_id``, ``scenario``,
        ``level``, ``seed``, ``file``, ``params`` (JSON), ``param.<path>``, ``status``
        (``"ok"``/``"error"``), ``error``, the level's metrics, ``wall_s``, ``worker``,
        ``version.*``, ``git_revision``, ``machine``
    """
    backend = check_backend(backend, workers, scheduler)
    reg = as_levels(levels)
    runs, summaries = _collect(scenarios, reg)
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
        "metrics": _metric_meta(runs, reg, metrics),
        "summaries": summaries,
        **environment(),
    }
    return ResultSet(rows=tuple(r for r in rows if r is not None), meta=meta)
