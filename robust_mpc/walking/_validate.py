"""Parameter checks shared by the walking modules (private).

Every check raises :class:`~robust_mpc.exceptions.ProblemDefinitionError` with a message
that names the parameter, the expected value and what was received.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__: list[str] = []


def finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProblemDefinitionError(f"{name} must be a real number (got {value!r})") from None
    if not math.isfinite(v):
        raise ProblemDefinitionError(f"{name} must be finite (got {v})")
    return v


def positive(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise ProblemDefinitionError(f"{name} must be > 0{unit} (got {v})")
    return v


def non_negative(name: str, value: Any, unit: str = "") -> float:
    """A finite number >= 0."""
    v = finite(name, value)
    if v < 0.0:
        raise ProblemDefinitionError(f"{name} must be >= 0{unit} (got {v})")
    return v


def open_unit(name: str, value: Any) -> float:
    """A finite number in the open interval (0, 1)."""
    v = finite(name, value)
    if not 0.0 < v < 1.0:
        raise ProblemDefinitionError(f"{name} must lie in the open interval (0, 1) (got {v})")
    return v


def integer_at_least(name: str, value: Any, low: int) -> int:
    """An integer (bools refused) >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ProblemDefinitionError(f"{name} must be an integer >= {low} (got {value!r})")
    if value < low:
        raise ProblemDefinitionError(f"{name} must be an integer >= {low} (got {value})")
    return int(value)


def finite_array(
    name: str, value: Any, *, shape: tuple[int | None, ...] | None = None
) -> np.ndarray:
    """A float array with only finite entries and (optionally) a given shape.

    ``None`` in ``shape`` accepts any length on that axis.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemDefinitionError(
            f"{name} must be an array of real numbers (got {value!r})"
        ) from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            s is None or s == n for s, n in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise ProblemDefinitionError(f"{name} must have shape {want} (got {arr.shape})")
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise ProblemDefinitionError(f"{name} must be finite (got {bad} in {name})")
    return arr


def read_only(arr: np.ndarray) -> np.ndarray:
    """A read-only copy of ``arr`` (results never share writable memory with the caller)."""
    out = np.array(arr, dtype=float, copy=True)
    out.setflags(write=False)
    return out
