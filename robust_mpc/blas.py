"""One BLAS thread for the small dense linear algebra of a controller step.

A controller step factors matrices of a few hundred entries per side (the ``pinv`` of
``G``, the SVD of the conditioning, NEPSAC's ``G`` per iteration). A multi-threaded BLAS
(OpenBLAS starts one thread per core) gains nothing at that size, and when other
processes keep the cores busy its threads wait for each other: a 0.5 ms SVD then takes
tens of milliseconds (see docs/nepsac.md, "Threads"). :func:`single_blas_thread` limits
every BLAS library loaded in the process to ``step_blas_threads()`` threads (default 1)
for the duration of a step and restores the previous setting afterwards, through
``threadpoolctl`` (the controller of each library is looked up once; a step pays two
calls per library, a few microseconds). Regions nest: a step inside a region (the walking
generator runs its two axes and the preview roll-out in one) pays nothing.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from .exceptions import ProblemDefinitionError

__all__ = ["single_blas_thread", "single_threaded", "set_step_blas_threads", "step_blas_threads"]

F = TypeVar("F", bound=Callable[..., Any])

_state: dict[str, Any] = {"threads": 1, "libs": None, "depth": 0}


def set_step_blas_threads(n: int | None) -> None:
    """BLAS threads during a controller step: ``n >= 1``, or ``None`` to leave the BLAS
    libraries as they are (no limiting at all)."""
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ProblemDefinitionError(f"step BLAS threads must be an int >= 1 or None (got {n!r})")
    _state["threads"] = n


def step_blas_threads() -> int | None:
    """The current setting of :func:`set_step_blas_threads` (default 1)."""
    return _state["threads"]


def _blas_libraries() -> list[Any]:
    libs = _state["libs"]
    if libs is None:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # pragma: no cover - a declared dependency
            libs = []
        else:
            libs = [lc for lc in ThreadpoolController().lib_controllers if lc.user_api == "blas"]
        _state["libs"] = libs
    return libs


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block with at most ``step_blas_threads()`` BLAS threads (inside another such
    block: as it is)."""
    n = _state["threads"]
    if n is None or _state["depth"]:
        yield
        return
    changed = _limit(n)
    _state["depth"] = 1
    try:
        yield
    finally:
        _state["depth"] = 0
        _restore(changed)


def _limit(n: int) -> list[tuple[Any, int]]:
    """Limit every BLAS library to ``n`` threads; returns what to restore."""
    changed = []
    for lc in _blas_libraries():
        before = lc.num_threads
        if before > n:
            lc.set_num_threads(n)
            changed.append((lc, before))
    return changed


def _restore(changed: list[tuple[Any, int]]) -> None:
    for lc, before in changed:
        lc.set_num_threads(before)


def single_threaded(fn: F) -> F:
    """Decorator: ``fn`` runs inside :func:`single_blas_thread`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        # single_blas_thread() inlined: a generator context manager costs a few us per call
        n = _state["threads"]
        if n is None or _state["depth"]:
            return fn(*args, **kwargs)
        changed = _limit(n)
        _state["depth"] = 1
        try:
            return fn(*args, **kwargs)
        finally:
            _state["depth"] = 0
            _restore(changed)

    return wrapper  # type: ignore[return-value]
