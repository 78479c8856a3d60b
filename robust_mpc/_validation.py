"""Small validation helpers shared by the library (private).

Every helper raises :class:`~robust_mpc.exceptions.ProblemDefinitionError` with a message
naming the parameter, the expectation and what was received.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .exceptions import ProblemDefinitionError


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_matrix(
    name: str, value: Any, shape: tuple[int | None, int | None] | None = None
) -> np.ndarray:
    """A finite 2-D float array (a scalar becomes 1x1, a vector a column is NOT guessed)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(
            f"{name} must be a numeric matrix (got {_short(value)})"
        ) from exc
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise ProblemDefinitionError(
            f"{name} must be a 2-D matrix (got an array of shape {arr.shape})"
        )
    if shape is not None:
        rows, cols = shape
        if (rows is not None and arr.shape[0] != rows) or (
            cols is not None and arr.shape[1] != cols
        ):
            want = f"({'any' if rows is None else rows}, {'any' if cols is None else cols})"
            raise ProblemDefinitionError(f"{name} must have shape {want} (got {arr.shape})")
    if not np.all(np.isfinite(arr)):
        raise ProblemDefinitionError(
            f"{name} must contain only finite numbers (got {_short(value)})"
        )
    return arr


def as_vector(
    name: str, value: Any, size: int | None = None, *, allow_inf: bool = False
) -> np.ndarray:
    """A 1-D float array; a scalar is broadcast to ``size`` when given."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(f"{name} must be numeric (got {_short(value)})") from exc
    if arr.ndim == 0 and size is not None:
        arr = np.full(size, float(arr))
    arr = np.atleast_1d(arr)
    if arr.ndim != 1:
        raise ProblemDefinitionError(f"{name} must be a vector (got an array of shape {arr.shape})")
    if size is not None and arr.size != size:
        raise ProblemDefinitionError(f"{name} must have {size} entries (got {arr.size})")
    if np.any(np.isnan(arr)) or (not allow_inf and not np.all(np.isfinite(arr))):
        what = "must not contain NaN" if allow_inf else "must contain only finite numbers"
        raise ProblemDefinitionError(f"{name} {what} (got {_short(value)})")
    return arr


def positive_float(name: str, value: Any, *, unit: str = "") -> float:
    try:
        val = float(value)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(
            f"{name} must be a positive number (got {_short(value)})"
        ) from exc
    if not math.isfinite(val) or val <= 0.0:
        raise ProblemDefinitionError(
            f"{name} must be a positive finite number{unit} (got {_short(value)})"
        )
    return val


def nonneg_float(name: str, value: Any) -> float:
    try:
        val = float(value)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(f"{name} must be a number >= 0 (got {_short(value)})") from exc
    if not math.isfinite(val) or val < 0.0:
        raise ProblemDefinitionError(f"{name} must be a finite number >= 0 (got {_short(value)})")
    return val


def integer(
    name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None
) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ProblemDefinitionError(f"{name} must be an integer (got {_short(value)})")
    val = int(value)
    if minimum is not None and val < minimum:
        raise ProblemDefinitionError(f"{name} must be >= {minimum} (got {val})")
    if maximum is not None and val > maximum:
        raise ProblemDefinitionError(f"{name} must be <= {maximum} (got {val})")
    return val


def choice(name: str, value: Any, options: Sequence[str]) -> str:
    if value not in options:
        raise ProblemDefinitionError(
            f"{name} must be one of {', '.join(repr(o) for o in options)} (got {_short(value)})"
        )
    return str(value)


def bounds_pair(
    lo_name: str, lo: Any, hi_name: str, hi: Any, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """Lower/upper bound vectors (None means unbounded); checks lower <= upper."""
    lo_arr = np.full(size, -np.inf) if lo is None else as_vector(lo_name, lo, size, allow_inf=True)
    hi_arr = np.full(size, np.inf) if hi is None else as_vector(hi_name, hi, size, allow_inf=True)
    bad = np.nonzero(lo_arr > hi_arr)[0]
    if bad.size:
        i = int(bad[0])
        raise ProblemDefinitionError(
            f"{lo_name} must be <= {hi_name} "
            f"(got {lo_name}[{i}]={lo_arr[i]:g} > {hi_name}[{i}]={hi_arr[i]:g})"
        )
    return lo_arr, hi_arr
