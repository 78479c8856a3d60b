"""The quadratic cost of one EPSAC step about a dynamic matrix (:class:`StepCost`).

With the stacked prediction ``Y = Ybar + G U``, the row weights ``W`` (output weights,
terminal weight) and the move weights ``Lambda`` (``input_weight``, one per move), the
cost of a step is::

    J(U) = |R - Ybar - G_C U|^2_W + U' Lambda U = U' H U - 2 (G_C' W e)' U + const

with ``e = R - Ybar`` and ``H = G_C' W G_C + Lambda`` (``G_C = G`` for EPSAC, the
conditioned matrix for Robust EPSAC). :class:`StepCost` forms ``G_C' W`` and ``H`` once per
``G`` (a linear model: once; NEPSAC: once per linearisation) and gives the unconstrained
optimum ``U = K e`` through the Cholesky factor of ``H`` (:class:`NormalEquationsGain`),
so that the QP's Hessian and the least-squares gain share one matrix product.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg

from .conditioning import _CHOL_RATIO, _DENSE_AFTER

__all__ = ["NormalEquationsGain", "StepCost"]


class NormalEquationsGain:
    """``K = H^-1 G_C' W``, the unconstrained EPSAC gain, applied lazily.

    ``K @ e`` solves ``H U = G_C' W e`` with the Cholesky factor of ``H`` (factored on
    first use); after :data:`~robust_mpc.conditioning._DENSE_AFTER` applications the dense
    ``K`` is kept (a linear model's gain serves every step, NEPSAC's one or two). An
    ill-conditioned ``H`` (the factor's diagonal spread beyond ``1/_CHOL_RATIO``, i.e.
    ``cond(A)`` above about 1e3) uses the SVD pseudo-inverse of the weighted matrix
    ``A = [W^1/2 G_C; Lambda^1/2]`` instead, as
    :class:`~robust_mpc.conditioning.LeastSquaresGain` does. ``numpy.asarray(K)`` gives
    the dense matrix.

    Parameters
    ----------
    H : (nU, nU) Hessian ``G_C' W G_C + Lambda``.
    GtW : (nU, m) ``G_C' W``.
    weighted : callable returning ``(A, sqrt_w)`` for the pseudo-inverse fallback.
    dense_after : applications after which the dense ``K`` is formed (None: never, for
        a gain that serves only a few applications, e.g. NEPSAC's per linearisation).
    """

    __array_priority__ = 1000.0

    def __init__(
        self,
        H: np.ndarray,
        GtW: np.ndarray,
        weighted: Callable[[], tuple[np.ndarray, np.ndarray]],
        dense_after: int | None = _DENSE_AFTER,
    ) -> None:
        self.shape = GtW.shape
        self._dense_after = dense_after
        self._H = H
        self._GtW = GtW
        self._weighted = weighted
        self._c: np.ndarray | None = None
        self._dense: np.ndarray | None = None
        self._uses = 0

    def _factor(self) -> np.ndarray | None:
        if self._c is None and self._dense is None:
            c, info = scipy.linalg.lapack.dpotrf(self._H, lower=0, clean=1)
            d = np.abs(np.diag(c))
            if info != 0 or not np.isfinite(d).all() or d.min() < _CHOL_RATIO * d.max():
                A, sqrt_w = self._weighted()
                m = sqrt_w.size
                self._dense = np.linalg.pinv(A)[:, :m] * sqrt_w[None, :]
            else:
                self._c = c
        return self._c

    def dense(self) -> np.ndarray:
        """The matrix ``K`` (nU, m)."""
        c = self._factor()
        if self._dense is None:
            assert c is not None
            Hinv, _ = scipy.linalg.lapack.dpotri(c, lower=0)  # upper triangle
            Hinv = np.triu(Hinv) + np.triu(Hinv, 1).T
            self._dense = Hinv @ self._GtW
        return self._dense

    def __matmul__(self, e: np.ndarray) -> np.ndarray:
        if self._dense is not None:
            return self._dense @ e
        self._uses += 1
        c = self._factor()
        if c is None or (self._dense_after is not None and self._uses >= self._dense_after):
            return self.dense() @ e
        x, _ = scipy.linalg.lapack.dpotrs(c, self._GtW @ e, lower=0)
        return x

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        K = self.dense()
        return K if dtype is None else K.astype(dtype)


class StepCost:
    """The cost matrices of a step about one ``G_C`` (module docstring).

    Parameters
    ----------
    Gc : (m, nU) the matrix of the cost (``G``, or Robust EPSAC's ``G_C``).
    row_weights : (m,) weight of each stacked predicted row.
    move_weights : (nU,) weight of each squared move (``input_weight``).
    dense_after : see :class:`NormalEquationsGain`.

    Attributes
    ----------
    GtW : (nU, m) ``G_C' W``.
    hessian : (nU, nU) ``G_C' W G_C + diag(move_weights)`` (read-only).
    gain : :class:`NormalEquationsGain`, ``U = gain @ e`` the unconstrained optimum.
    """

    def __init__(
        self,
        Gc: np.ndarray,
        row_weights: np.ndarray,
        move_weights: np.ndarray,
        *,
        dense_after: int | None = _DENSE_AFTER,
    ) -> None:
        self.GtW = Gc.T * row_weights[None, :]
        H = Gc.T @ (row_weights[:, None] * Gc)
        H.flat[:: H.shape[0] + 1] += move_weights  # the diagonal
        H.flags.writeable = False
        self.hessian = H

        def weighted() -> tuple[np.ndarray, np.ndarray]:
            sqrt_w = np.sqrt(row_weights)
            A = sqrt_w[:, None] * Gc
            if np.any(move_weights):
                A = np.vstack([A, np.diag(np.sqrt(move_weights))])
            return A, sqrt_w

        self.gain = NormalEquationsGain(H, self.GtW, weighted, dense_after)
