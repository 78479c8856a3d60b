"""EPSAC prediction: ``Y = Ybar + G U`` (paper eqs. 3-6).

Names from the paper:

* ``N1``, ``N2``: first and last predicted sample (``y(t+N1|t) .. y(t+N2|t)``);
* ``Nu``: number of optimised moves ``U = [du(t|t) .. du(t+Nu-1|t)]``, deviations from the
  base input sequence ``u_base``;
* ``G``: the effect of ``U`` on the predicted outputs; ``Ybar`` (``y_base``) the effect of
  the past, of ``u_base`` and of the predicted disturbance.

The move parameterisation is a basis matrix ``M`` (``N2 x Nu``, one per input) with
``du(t+j|t) = (M U)_j``. The paper's (default, :class:`EpsacMoves`): moves 1..Nu-1 are pulses
acting at one sample, the last move is held to the end of the horizon, so that
``G[k, j] = h_(k-j+1)`` for ``j < Nu`` and ``G[k, Nu] = g_(k-Nu+1)`` (1-based). Other
parameterisations keep the same QP: :class:`MoveBlocking` (piecewise-constant moves spread
over the horizon) and :class:`Laguerre` (discrete Laguerre functions, Wang 2010).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal

from . import _validation as v
from .exceptions import ProblemDefinitionError

__all__ = [
    "InputParameterization",
    "EpsacMoves",
    "MoveBlocking",
    "Laguerre",
    "ForcedResponse",
    "build_G",
    "reference_trajectory",
]


class InputParameterization:
    """Maps ``Nu`` parameters to the input-deviation sequence over the horizon."""

    Nu: int

    def basis(self, N2: int) -> np.ndarray:  # pragma: no cover - interface
        """The ``(N2, Nu)`` matrix ``M`` with ``du(t+j|t) = (M U)_j``, ``j = 0..N2-1``."""
        raise NotImplementedError


@dataclass(frozen=True)
class EpsacMoves(InputParameterization):
    """The paper's moves: ``Nu - 1`` pulses then a step held to the end of the horizon."""

    Nu: int

    def __post_init__(self) -> None:
        v.integer("Nu", self.Nu, minimum=1)

    def basis(self, N2: int) -> np.ndarray:
        if self.Nu > N2:
            raise ProblemDefinitionError(
                f"control horizon must satisfy Nu <= N2 (got Nu={self.Nu}, N2={N2})"
            )
        M = np.zeros((N2, self.Nu))
        for j in range(self.Nu - 1):
            M[j, j] = 1.0
        M[self.Nu - 1 :, self.Nu - 1] = 1.0
        return M


@dataclass(frozen=True)
class MoveBlocking(InputParameterization):
    """Piecewise-constant deviations: block ``i`` holds ``U_i`` for ``blocks[i]`` samples;
    the last block extends to the end of the horizon."""

    blocks: tuple[int, ...]

    def __post_init__(self) -> None:
        blocks = tuple(v.integer(f"blocks[{i}]", b, minimum=1) for i, b in enumerate(self.blocks))
        if not blocks:
            raise ProblemDefinitionError("blocks must hold at least one block length (got ())")
        object.__setattr__(self, "blocks", blocks)

    @classmethod
    def spread(cls, Nu: int, N2: int, *, growth: float = 1.0) -> MoveBlocking:
        """``Nu`` blocks covering ``N2`` samples; with ``growth > 1`` the blocks lengthen
        geometrically (fine near ``t``, coarse far away)."""
        Nu = v.integer("Nu", Nu, minimum=1)
        N2 = v.integer("N2", N2, minimum=Nu)
        growth = v.positive_float("growth", growth)
        w = growth ** np.arange(Nu)
        edges = np.round(np.concatenate([[0.0], np.cumsum(w)]) / w.sum() * N2).astype(int)
        lengths = np.maximum(np.diff(edges), 1)
        lengths[-1] = max(1, N2 - int(lengths[:-1].sum()))
        return cls(tuple(int(b) for b in lengths))

    @property
    def Nu(self) -> int:  # type: ignore[override]
        return len(self.blocks)

    def basis(self, N2: int) -> np.ndarray:
        if sum(self.blocks[:-1]) >= N2:
            raise ProblemDefinitionError(
                "move blocks must start inside the horizon: sum(blocks[:-1]) < N2 "
                f"(got {sum(self.blocks[:-1])}, N2={N2})"
            )
        M = np.zeros((N2, self.Nu))
        start = 0
        for i, b in enumerate(self.blocks):
            stop = N2 if i == self.Nu - 1 else start + b
            M[start:stop, i] = 1.0
            start = stop
        return M


@dataclass(frozen=True)
class Laguerre(InputParameterization):
    """Discrete Laguerre functions ``l_1..l_Nu`` with pole ``a`` in [0, 1) (Wang 2010).

    ``a = 0`` gives pulses (the first ``Nu`` samples); larger ``a`` spreads the moves
    over a longer part of the horizon with exponentially decaying shapes.
    """

    Nu: int
    a: float

    def __post_init__(self) -> None:
        v.integer("Nu", self.Nu, minimum=1)
        if not (0.0 <= float(self.a) < 1.0):
            raise ProblemDefinitionError(f"Laguerre pole a must satisfy 0 <= a < 1 (got {self.a})")

    def basis(self, N2: int) -> np.ndarray:
        a = float(self.a)
        beta = 1.0 - a * a
        M = np.zeros((N2, self.Nu))
        # l_1(k) = sqrt(beta) a^k; l_{i+1} = filter of l_i by (q^-1 - a)/(1 - a q^-1)
        M[:, 0] = np.sqrt(beta) * a ** np.arange(N2)
        for i in range(1, self.Nu):
            M[:, i] = scipy.signal.lfilter([-a, 1.0], [1.0, -a], M[:, i - 1])
        return M


class ForcedResponse:
    """``T vec(u)`` of a linear model, computed by recursive filtering.

    ``T`` is the lower-triangular block Toeplitz matrix of
    :meth:`LinearModel.free_response_matrices` (outputs ``y(t+1..t+n)``, output-major, from
    inputs ``u(t..t+n-1)``, the last input held for the feedthrough of ``y(t+n)``). The
    product costs ``ny nu n^2`` multiply-adds and reads the whole matrix at every call
    (1.3 MB for n = 400, more than the cache keeps between two control steps); the
    transfer-function recursion of each input-output pair costs ``ny nu (2 nx + 1) n``.

    The recursion is the product only as far as the polynomial coefficients are exact, so
    :meth:`build` checks it against ``T`` on test sequences (an impulse at the first sample,
    a step, and a fixed random sequence) and returns None when it does not reproduce them to
    ``rtol`` relative to the response's size (high-order or badly conditioned models): the
    caller then keeps the matrix product.
    """

    def __init__(self, num: np.ndarray, den: np.ndarray, n: int, filt: Any = None) -> None:
        self._filter = _public_filter if filt is None else filt
        self._num = num  # (ny, nu, nx+1)
        self._den = den  # (nx+1,), shared by every pair
        self.n = n
        self.ny, self.nu = num.shape[:2]
        self._pairs = [(i, j) for i in range(self.ny) for j in range(self.nu) if np.any(num[i, j])]

    @classmethod
    def build(
        cls,
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        D: np.ndarray,
        T: np.ndarray,
        n: int,
        *,
        rtol: float = 1e-9,
    ) -> ForcedResponse | None:
        ny, nu = D.shape
        nx = A.shape[0]
        if nx == 0:
            return None
        # denominator: the characteristic polynomial of A; numerator from the Markov
        # parameters h_0 = D, h_k = C A^(k-1) B, so that num/den reproduces h_0..h_nx exactly
        # (scipy's ss2tf subtracts two polynomials and loses the digits that a pure
        # integrator amplifies by n^3)
        den = np.real(np.poly(A))
        h = np.empty((nx + 1, ny, nu))
        h[0] = D
        AkB = np.array(B, dtype=float)
        for k in range(1, nx + 1):
            h[k] = C @ AkB
            AkB = A @ AkB
        num = np.zeros((ny, nu, nx + 1))
        for k in range(nx + 1):
            num[:, :, k] = np.tensordot(den[: k + 1], h[k::-1], axes=(0, 0))
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            return None
        rng = np.random.default_rng(0)
        tests = (np.eye(n, 1).repeat(nu, axis=1), np.ones((n, nu)), rng.standard_normal((n, nu)))
        # scipy's C filter without lfilter's argument handling (a third of the time of the
        # whole recursion here), if this scipy has it and it passes the checks; else lfilter
        for filt in (_c_filter, _public_filter):
            if filt is None:
                continue
            fr = cls(num, den, n, filt)
            try:
                ok = all(cls._reproduces(fr(u), T, u, rtol) for u in tests)
            except (TypeError, ValueError):
                ok = False
            if ok:
                return fr
        return None

    @staticmethod
    def _reproduces(y: np.ndarray, T: np.ndarray, u: np.ndarray, rtol: float) -> bool:
        vec = u.T.reshape(-1)
        scale = float(np.max(np.abs(T) @ np.abs(vec)))
        return scale == 0.0 or float(np.max(np.abs(y - T @ vec))) <= rtol * scale

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """``T vec(u)`` for ``u`` of shape (n, nu); returns (ny*n,), output-major."""
        n = self.n
        u_ext = np.empty((n + 1, self.nu))
        u_ext[:n] = u
        u_ext[n] = u[-1]  # u(t+n) = u(t+n-1): the last input held
        y = np.zeros((self.ny, n))
        filt = self._filter
        for i, j in self._pairs:
            y[i] += filt(self._num[i, j], self._den, np.ascontiguousarray(u_ext[:, j]))[1:]
        return y.reshape(-1)

    def columns(self, u: np.ndarray) -> np.ndarray:
        """``T u[:, k]`` for every column of ``u`` (n, m) of a single-input single-output
        model, in one pass of the filter: (m, n), row ``k`` what :meth:`__call__` returns
        for ``u[:, k:k+1]`` (the same numbers)."""
        if (self.ny, self.nu) != (1, 1):
            raise ProblemDefinitionError(
                f"columns() needs a single-input single-output model (got ny={self.ny}, "
                f"nu={self.nu})"
            )
        n = self.n
        u_ext = np.empty((u.shape[1], n + 1))
        u_ext[:, :n] = u.T
        u_ext[:, n] = u[-1]  # u(t+n) = u(t+n-1): the last input held
        y = np.zeros((u.shape[1], n))
        if self._pairs:
            y += self._filter(self._num[0, 0], self._den, u_ext)[:, 1:]
        return y


def _public_filter(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
    return scipy.signal.lfilter(b, a, x)


try:  # private, hence checked by ForcedResponse.build before use
    from scipy.signal._sigtools import _linear_filter as _scipy_linear_filter

    def _c_filter(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
        return _scipy_linear_filter(b, a, x, -1)
except ImportError:  # pragma: no cover - depends on the scipy version
    _c_filter = None  # type: ignore[assignment]


def build_G(T: np.ndarray, M: np.ndarray, *, ny: int, nu: int, N1: int, N2: int) -> np.ndarray:
    """``G`` (ny*(N2-N1+1), nu*Nu) from the impulse Toeplitz matrix and the move basis."""
    Nu = M.shape[1]
    T4 = T.reshape(ny, N2, nu, N2)[:, N1 - 1 :, :, :]
    G = np.einsum("ikjl,lm->ikjm", T4, M)  # (ny, n_rows, nu, Nu)
    return G.reshape(ny * (N2 - N1 + 1), nu * Nu)


def reference_trajectory(y: np.ndarray, w: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """``r(t+k|t) = alpha r(t+k-1|t) + (1-alpha) w(t+k|t)``, ``r(t|t) = y(t)``, k = 1..N2.

    Parameters
    ----------
    y : (ny,) current measured outputs.
    w : (N2, ny) set-points ``w(t+1..t+N2)``.
    alpha : (ny,) filter constants in [0, 1).

    Returns
    -------
    (N2, ny) array.
    """
    r = np.empty_like(w)
    for i in range(w.shape[1]):
        a = float(alpha[i])
        if a == 0.0:
            r[:, i] = w[:, i]
        else:
            r[:, i], _ = scipy.signal.lfilter([1.0 - a], [1.0, -a], w[:, i], zi=[a * y[i]])
    return r


def as_setpoint(name: str, w: Any, N2: int, ny: int) -> np.ndarray:
    """Normalise a set-point: scalar, (ny,), (n, ny) or (n,) for one output -> (N2, ny).

    A preview shorter than ``N2`` is padded with its last value, a longer one cut.
    """
    arr = np.asarray(w, dtype=float)
    if arr.shape == (N2, ny):  # the common case of a full preview: no copy
        if not np.isfinite(arr).all():
            raise ProblemDefinitionError(f"{name} must contain only finite numbers")
        return arr
    if arr.ndim == 0:
        arr = np.full((1, ny), float(arr))
    elif arr.ndim == 1:
        arr = arr[None, :] if arr.size == ny and ny > 1 else (arr[:, None] if ny == 1 else None)  # type: ignore[assignment]
        if arr is None:
            raise ProblemDefinitionError(
                f"{name} must be a scalar, ({ny},) or (n, {ny}) (got shape {np.shape(w)})"
            )
    if arr.ndim != 2 or arr.shape[1] != ny or arr.shape[0] == 0:
        raise ProblemDefinitionError(
            f"{name} must be a scalar, ({ny},) or (n, {ny}) (got shape {np.shape(w)})"
        )
    if not np.all(np.isfinite(arr)):
        raise ProblemDefinitionError(f"{name} must contain only finite numbers")
    if arr.shape[0] >= N2:
        return arr[:N2]
    return np.vstack([arr, np.repeat(arr[-1:], N2 - arr.shape[0], axis=0)])
