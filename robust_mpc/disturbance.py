"""EPSAC disturbance models ``n(t) = C(q^-1) / D(q^-1) e(t)`` and their predictors.

``y(t) = x(t) + n(t)`` (paper eq. 1): the disturbance ``n`` is what the model output ``x``
does not explain. ``C`` and ``D`` are monic polynomials in the backward shift ``q^-1``
(coefficients ``[1, c1, c2, ...]``), ``e`` is white noise. The optimal k-step predictor
``n(t+k|t)`` follows from running the filter forward with the future ``e`` set to zero,
starting from the past ``n`` (known: ``n(t) = y(t) - x(t)``) and the past ``e`` (recovered
by inverting the filter). The predictor is linear in that history, so it is precomputed
once as a matrix for the whole horizon.

The default ``C = 1, D = 1 - q^-1`` (integrated white noise) predicts ``n(t+k|t) = n(t)``:
constant output disturbances are removed without offset.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _validation as v
from .exceptions import ProblemDefinitionError

__all__ = ["DisturbanceModel", "DisturbancePredictor"]

_UNIT_CIRCLE_TOL = 1e-9  # a root of D at |z| = 1 (an integrator) is allowed, outside is not


def _monic(name: str, coeffs: Any) -> tuple[float, ...]:
    arr = v.as_vector(name, coeffs)
    if arr.size == 0 or arr[0] != 1.0:
        raise ProblemDefinitionError(
            f"{name} must be a monic polynomial in q^-1, i.e. start with 1 (got {arr.tolist()})"
        )
    return tuple(float(c) for c in arr)


@dataclass(frozen=True)
class DisturbanceModel:
    """``n(t) = C(q^-1)/D(q^-1) e(t)`` with monic ``C = [1, c1, ...]``, ``D = [1, d1, ...]``."""

    C: tuple[float, ...] = (1.0,)
    D: tuple[float, ...] = (1.0, -1.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "C", _monic("C", self.C))
        object.__setattr__(self, "D", _monic("D", self.D))
        roots = np.roots(self.C) if len(self.C) > 1 else np.array([])
        if roots.size and np.any(np.abs(roots) >= 1.0):
            raise ProblemDefinitionError(
                f"C must have its roots inside the unit circle so that the filter can be inverted "
                f"(got C={list(self.C)} with root moduli {np.round(np.abs(roots), 4).tolist()})"
            )
        poles = np.roots(self.D) if len(self.D) > 1 else np.array([])
        if poles.size and np.any(np.abs(poles) > 1.0 + _UNIT_CIRCLE_TOL):
            raise ProblemDefinitionError(
                "D must have its roots inside or on the unit circle: an unstable noise model "
                "predicts a disturbance that grows without bound "
                f"(got D={list(self.D)} with root moduli {np.round(np.abs(poles), 4).tolist()})"
            )

    @classmethod
    def integrated_white_noise(cls) -> DisturbanceModel:
        """The default ``1/(1 - q^-1)``: offset-free for constant disturbances."""
        return cls((1.0,), (1.0, -1.0))

    @classmethod
    def white_noise(cls) -> DisturbanceModel:
        """``n = e``: nothing is predictable, ``n(t+k|t) = 0`` (no offset removal)."""
        return cls((1.0,), (1.0,))

    def predictor(self, horizon: int) -> DisturbancePredictor:
        """A predictor of ``n(t+1|t) .. n(t+horizon|t)`` (one output channel)."""
        return DisturbancePredictor(self, v.integer("horizon", horizon, minimum=1))


@dataclass
class DisturbancePredictor:
    """Stateful one-channel predictor; call :meth:`update` with ``n(t)`` then :meth:`predict`."""

    model: DisturbanceModel
    horizon: int
    _n_hist: np.ndarray = field(init=False, repr=False)
    _e_hist: np.ndarray = field(init=False, repr=False)
    _P: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        c = np.asarray(self.model.C[1:])
        d = np.asarray(self.model.D[1:])
        self._c, self._d = c, d
        nd, nc = max(d.size, 1), max(c.size, 1)
        self._n_hist = np.zeros(nd)  # n(t), n(t-1), ...
        self._e_hist = np.zeros(nc)  # e(t), e(t-1), ...
        # prediction matrix: columns = unit histories, rows = n(t+1..t+H)
        P = np.zeros((self.horizon, nd + nc))
        for col in range(nd + nc):
            z = np.zeros(nd + nc)
            z[col] = 1.0
            P[:, col] = self._simulate(z[:nd], z[nd:])
        self._P = P
        # the default 1/(1 - q^-1) predicts n(t+k|t) = n(t): skip the matrix product
        self._constant = self.model.C == (1.0,) and self.model.D == (1.0, -1.0)

    def _simulate(self, n_hist: np.ndarray, e_hist: np.ndarray) -> np.ndarray:
        c, d = self._c, self._d
        n = list(n_hist[::-1])  # oldest ... n(t)
        e = list(e_hist[::-1]) + [0.0] * self.horizon
        base = len(e_hist)
        out = np.empty(self.horizon)
        for k in range(1, self.horizon + 1):
            val = 0.0
            for i, di in enumerate(d, start=1):
                idx = len(n) - i
                val -= di * (n[idx] if idx >= 0 else 0.0)
            for i, ci in enumerate(c, start=1):
                idx = base - 1 + k - i  # e(t+k-i)
                val += ci * (e[idx] if 0 <= idx < len(e) else 0.0)
            n.append(val)
            out[k - 1] = val
        return out

    def reset(self) -> None:
        self._n_hist[:] = 0.0
        self._e_hist[:] = 0.0

    def update(self, n_t: float) -> None:
        """Record ``n(t) = y(t) - x(t)`` and recover ``e(t) = D/C n(t)``."""
        c, d = self._c, self._d
        e_t = n_t
        if d.size:
            e_t += float(d @ self._n_hist[: d.size])  # n(t-1), n(t-2), ...
        if c.size:
            e_t -= float(c @ self._e_hist[: c.size])  # e(t-1), ...
        self._n_hist[1:] = self._n_hist[:-1].copy()
        self._n_hist[0] = n_t
        self._e_hist[1:] = self._e_hist[:-1].copy()
        self._e_hist[0] = e_t

    def linear_form(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The predictor as a linear system: ``(A, B, P)`` with the memory
        ``s = [n(t), n(t-1), ..., e(t), e(t-1), ...]`` updated by ``s+ = A s + B n(t)``
        (what :meth:`update` does) and the prediction ``n(t+1..t+horizon|t) = P s+``."""
        c, d = self._c, self._d
        nd, nc = self._n_hist.size, self._e_hist.size
        A = np.zeros((nd + nc, nd + nc))
        B = np.zeros(nd + nc)
        # e(t) = n(t) + d . n_hist - c . e_hist (before the shift)
        e_row = np.zeros(nd + nc)
        e_row[: d.size] = d
        e_row[nd : nd + c.size] = -c
        B[0] = 1.0
        A[1:nd, : nd - 1] = np.eye(nd - 1)
        A[nd] = e_row
        B[nd] = 1.0
        A[nd + 1 :, nd : nd + nc - 1] = np.eye(nc - 1)
        return A, B, self._P.copy()

    def predict(self) -> np.ndarray:
        """``n(t+1|t) .. n(t+horizon|t)``."""
        if self._constant:
            return np.full(self.horizon, self._n_hist[0])
        return self._P @ np.concatenate([self._n_hist, self._e_hist])
