"""SVD conditioning of the EPSAC matrix ``G`` (Robust EPSAC, paper section 3, eq. 12).

Names from the paper:

* ``G = T diag(sigma) V'``: thin SVD of ``G`` (``T`` is rows x Nu, ``V`` is Nu x Nu,
  ``sigma`` sorted decreasing);
* ``Cp(k) = |h_N1| / sum_(j=1..k) |G(k, j)|``, ``k = 1..Nu`` (eq. 12, without the 100 %):
  the share of the first impulse coefficient in row ``k`` of ``G``. With the paper's moves
  it equals ``|h_1| / (|h_1| + ... + |h_k|)``: ``Cp(1) = 1`` and it does not increase;
* ``sigma_C``: the modified singular values. Only their magnitudes change; ``T`` and ``V``
  stay, so that ``G_C = T diag(sigma_C) V'``.

The default map is affine in ``Cp`` and keeps both end points stated in the paper::

    sigma_C[k] = sigma_C[Nu] + (sigma_C[1] - sigma_C[Nu])(Cp(k) - Cp(Nu)) / (Cp(1) - Cp(Nu))

with ``sigma_C[1] = sigma_1`` and ``sigma_C[Nu] = sigma_Nu`` for one model. For ``Nu <= 2``
it changes nothing. The clamp option takes ``max(sigma_C, sigma)`` elementwise.

The uncertainty hypersphere (section 3.1): for a set of models, ``sigma_C[1]`` is the
largest ``sigma_1`` over the set, ``sigma_C[Nu]`` the nominal ``sigma_Nu`` (or the largest
over the set), and the inner values come from the same map with the nominal ``Cp``.

Several outputs: ``G`` is stacked output-major (``ny`` blocks of ``n_rows`` rows) and is
passed here already multiplied by the square roots of the output weights. ``|G(k, j)|``
is then the Euclidean norm over the outputs of the entries of row ``k`` of every block
(for one output, the absolute value). Only single-input ``G`` can be mapped (``Nu``
columns); the identity map accepts any ``G``.

Everything here is plain numpy (and :func:`least_squares_gain`, the controllers'
unconstrained gain, a Cholesky factor from SciPy).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from .exceptions import ProblemDefinitionError
from .models import LinearModel
from .prediction import EpsacMoves, InputParameterization, build_G

__all__ = [
    "SIGMA_MAPS",
    "ConditionedG",
    "thin_svd",
    "contribution_profile",
    "contribution_profile_from_impulse",
    "map_singular_values",
    "hypersphere_singular_values",
    "condition_number",
    "condition",
    "epsac_G",
    "set_singular_values",
    "parameter_box",
    "parameter_samples",
    "model_set",
]

#: names of the singular-value maps
SIGMA_MAPS = ("affine", "identity")

_CP_TOL = 1e-12  # Cp(1) - Cp(Nu) below this: the profile is flat, the map keeps the inner values


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _as_G(G: Any) -> np.ndarray:
    arr = np.asarray(G, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < arr.shape[1] or arr.shape[1] == 0:
        raise ProblemDefinitionError(
            f"G must be a 2-D matrix with rows >= columns >= 1 (got shape {arr.shape})"
        )
    if not np.all(np.isfinite(arr)):
        raise ProblemDefinitionError("G must contain only finite numbers")
    return arr


#: the Cholesky path of :class:`LeastSquaresGain` is taken while the factor's smallest
#: diagonal entry is at least this fraction of its largest (``cond(A)`` of about 1e3 or
#: less): the normal equations then lose no more than about 1e-10 relative accuracy
_CHOL_RATIO = 1e-3
#: applications of a :class:`LeastSquaresGain` after which it keeps the dense matrix
_DENSE_AFTER = 2


class LeastSquaresGain:
    """The unconstrained EPSAC gain ``K = pinv(A)[:, :m] diag(col_scale)``, applied lazily.

    ``U = K e`` is the solution of ``min |b - A U|`` for right-hand sides ``b`` that are
    ``col_scale * e`` in the first ``m`` rows and zero below (``A`` the weighted ``G``
    stacked on ``sqrt(input_weight) I``).

    A well-conditioned ``A`` of full column rank (always so with an input weight) is
    handled through the Cholesky factor of ``A'A``: ``K @ e`` costs a matrix-vector
    product and two small triangular solves, and the dense ``K`` is formed only once the
    gain has been applied :data:`_DENSE_AFTER` times (a linear model's gain is used every
    step; NEPSAC's, about a new trajectory each iteration, once or twice). No SVD: several
    times faster for the matrices of a step and free of the BLAS-thread stalls of
    LAPACK's SVD under load (docs/nepsac.md). A rank-deficient or ill-conditioned ``A``
    uses the SVD pseudo-inverse. ``numpy.asarray(K)`` gives the dense matrix.
    """

    __array_priority__ = 1000.0

    def __init__(self, A: np.ndarray, m: int, col_scale: np.ndarray) -> None:
        self.shape = (A.shape[1], m)
        self._uses = 0
        self._dense: np.ndarray | None = None
        self._Bt = A[:m].T * col_scale[None, :]
        H = A.T @ A
        c, info = scipy.linalg.lapack.dpotrf(H, lower=0, clean=1)
        d = np.abs(np.diag(c))
        if info != 0 or not np.isfinite(d).all() or d.min() < _CHOL_RATIO * d.max():
            self._dense = np.linalg.pinv(A)[:, :m] * col_scale[None, :]
        self._c = c

    def dense(self) -> np.ndarray:
        """The matrix ``K`` (nU, m)."""
        if self._dense is None:
            Hinv, info = scipy.linalg.lapack.dpotri(self._c, lower=0)  # upper triangle
            Hinv = np.triu(Hinv) + np.triu(Hinv, 1).T
            self._dense = Hinv @ self._Bt
        return self._dense

    def __matmul__(self, e: np.ndarray) -> np.ndarray:
        if self._dense is not None:
            return self._dense @ e
        self._uses += 1
        if self._uses >= _DENSE_AFTER:
            return self.dense() @ e
        x, _ = scipy.linalg.lapack.dpotrs(self._c, self._Bt @ e, lower=0)
        return x

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        K = self.dense()
        return K if dtype is None else K.astype(dtype)


def least_squares_gain(A: np.ndarray, m: int, col_scale: np.ndarray | None = None) -> Any:
    """:class:`LeastSquaresGain` of ``A`` for its first ``m`` rows (``col_scale`` default
    ones)."""
    scale = np.ones(m) if col_scale is None else np.asarray(col_scale, dtype=float)
    return LeastSquaresGain(A, m, scale)


def thin_svd(G: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD ``G = T diag(sigma) V'``.

    Returns
    -------
    T : (rows, Nu) left singular vectors.
    sigma : (Nu,) singular values, decreasing.
    V : (Nu, Nu) right singular vectors (columns).
    """
    Gm = _as_G(G)
    T, s, Vt = np.linalg.svd(Gm, full_matrices=False)
    return T, s, Vt.T


def condition_number(sigma: Any) -> float:
    """``sigma_1 / sigma_Nu`` (``inf`` for a rank-deficient matrix). The Hessian ``G'G`` has
    the square of it."""
    s = np.asarray(sigma, dtype=float).ravel()
    if s.size == 0:
        raise ProblemDefinitionError(
            "sigma must hold at least one singular value (got an empty array)"
        )
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def contribution_profile(G: Any, *, ny: int = 1) -> np.ndarray:
    """``Cp(k)``, k = 1..Nu, of eq. (12) read on the rows of ``G``.

    Parameters
    ----------
    G : (ny*n_rows, Nu) EPSAC matrix of a single input, output-major, rows ``N1..N2``
        (already scaled by the square roots of the output weights when there are several).
    ny : int
        number of stacked output blocks.

    Returns
    -------
    (Nu,) array with ``Cp(1) = 1``.
    """
    Gm = _as_G(G)
    if isinstance(ny, bool) or not isinstance(ny, (int, np.integer)) or ny < 1 or Gm.shape[0] % ny:
        raise ProblemDefinitionError(
            "ny must be a positive integer dividing the rows of G "
            f"(got ny={ny!r}, rows={Gm.shape[0]})"
        )
    n_rows, Nu = Gm.shape[0] // ny, Gm.shape[1]
    if n_rows < Nu:
        raise ProblemDefinitionError(
            f"each output block of G needs at least Nu rows (got {n_rows} rows, Nu={Nu})"
        )
    blocks = Gm.reshape(ny, n_rows, Nu)
    mag = np.sqrt(np.sum(blocks[:, :Nu, :] ** 2, axis=0))  # (Nu, Nu): |G(k, j)|
    h1 = mag[0, 0]
    if not h1 > 0:
        raise ProblemDefinitionError(
            "Cp (eq. 12) needs a non-zero first impulse coefficient h_N1 (got |G(1, 1)| = 0); "
            "choose N1 at least the dead time + 1"
        )
    sums = np.array([mag[k, : k + 1].sum() for k in range(Nu)])
    return h1 / sums


def contribution_profile_from_impulse(h: Any, Nu: int) -> np.ndarray:
    """``Cp(k) = |h_1| / (|h_1| + ... + |h_k|)`` from impulse coefficients.

    Parameters
    ----------
    h : (n,) or (n, ny) impulse coefficients ``h_N1, h_N1+1, ...`` (several outputs: the
        Euclidean norm over them is used, as in :func:`contribution_profile`).
    Nu : int
        control horizon, ``1 <= Nu <= n``.
    """
    arr = np.asarray(h, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    arr = arr.reshape(arr.shape[0], -1)
    if isinstance(Nu, bool) or not isinstance(Nu, (int, np.integer)) or not 1 <= Nu <= arr.shape[0]:
        raise ProblemDefinitionError(
            f"Nu must satisfy 1 <= Nu <= len(h) (got Nu={Nu!r}, len(h)={arr.shape[0]})"
        )
    mag = np.sqrt(np.sum(arr[:Nu] ** 2, axis=1))
    if not mag[0] > 0:
        raise ProblemDefinitionError(
            "Cp (eq. 12) needs a non-zero first impulse coefficient (got h_1 = 0)"
        )
    return mag[0] / np.cumsum(mag)


def _check_profile(cp: np.ndarray, n: int) -> np.ndarray:
    cp = np.asarray(cp, dtype=float).ravel()
    if cp.size != n:
        raise ProblemDefinitionError(
            f"cp must have one entry per singular value ({n}) (got {cp.size})"
        )
    if (
        not np.all(np.isfinite(cp))
        or abs(cp[0] - 1.0) > 1e-9
        or np.any(np.diff(cp) > 1e-12)
        or np.any(cp <= 0)
    ):
        raise ProblemDefinitionError(
            f"cp must start at 1, be positive and non-increasing (got {np.round(cp, 6).tolist()})"
        )
    return cp


def map_singular_values(
    sigma: Any,
    cp: Any,
    *,
    first: float | None = None,
    last: float | None = None,
    clamp: bool = False,
) -> np.ndarray:
    """The affine map of the singular values onto the ``Cp`` profile.

    Parameters
    ----------
    sigma : (Nu,) nominal singular values, decreasing.
    cp : (Nu,) contribution profile (``Cp(1) = 1``, non-increasing).
    first, last : the end points ``sigma_C[1]`` and ``sigma_C[Nu]`` (default ``sigma_1`` and
        ``sigma_Nu``: the paper's single-model map).
    clamp : take ``max(sigma_C, sigma)``, so that no value is lowered.

    For ``Nu <= 2`` the inner part is empty: the result is ``[first, last]`` (``[first]``
    for ``Nu = 1``). A flat profile (``Cp(1) = Cp(Nu)``) keeps the nominal inner values.
    """
    s = np.asarray(sigma, dtype=float).ravel()
    if (
        s.size == 0
        or not np.all(np.isfinite(s))
        or np.any(s < 0)
        or np.any(np.diff(s) > 1e-12 * max(s[0], 1.0))
    ):
        raise ProblemDefinitionError(
            f"sigma must be finite, >= 0 and decreasing (got {np.asarray(sigma).tolist()})"
        )
    c = _check_profile(np.asarray(cp, dtype=float), s.size)
    hi = float(s[0]) if first is None else float(first)
    lo = float(s[-1]) if last is None else float(last)
    if not (np.isfinite(hi) and np.isfinite(lo)) or lo < 0 or hi < lo:
        raise ProblemDefinitionError(
            f"the end points must satisfy 0 <= last <= first (got first={hi:g}, last={lo:g})"
        )
    n = s.size
    if n == 1:
        out = np.array([hi])
    else:
        out = s.copy()
        out[0], out[-1] = hi, lo
        span = c[0] - c[-1]
        if n > 2 and span > _CP_TOL:
            out[1:-1] = lo + (hi - lo) * (c[1:-1] - c[-1]) / span
        elif n > 2:
            out[1:-1] = np.clip(s[1:-1], lo, hi)
    if clamp:
        out = np.maximum(out, s)
    return out


def hypersphere_singular_values(
    sigma: Any,
    sigma_set: Any,
    cp: Any,
    *,
    last: str = "nominal",
    clamp: bool = False,
) -> np.ndarray:
    """``sigma_C`` covering a set of models (section 3.1).

    Parameters
    ----------
    sigma : (Nu,) nominal singular values.
    sigma_set : (n_models, Nu) singular values of the models of the set (the nominal one
        need not be among them: it always counts).
    cp : (Nu,) nominal contribution profile.
    last : {"nominal", "max"}
        ``sigma_C[Nu]`` is the nominal ``sigma_Nu`` or the largest ``sigma_Nu`` of the set.
    clamp : see :func:`map_singular_values`.

    ``sigma_C[1] = max(sigma_1 over the set and the nominal)``: never below the nominal.
    """
    s = np.asarray(sigma, dtype=float).ravel()
    S = np.asarray(sigma_set, dtype=float)
    if S.ndim == 1 and s.size == 1:
        S = S[:, None]
    if S.ndim != 2 or S.shape[1] != s.size or S.shape[0] == 0:
        raise ProblemDefinitionError(
            f"sigma_set must have shape (n_models, {s.size}) with n_models >= 1 "
            f"(got {np.shape(sigma_set)})"
        )
    if not np.all(np.isfinite(S)) or np.any(S < 0):
        raise ProblemDefinitionError("sigma_set must hold finite singular values >= 0")
    if last not in ("nominal", "max"):
        raise ProblemDefinitionError(f"last must be one of 'nominal', 'max' (got {last!r})")
    first = max(float(s[0]), float(S[:, 0].max()))
    lo = float(s[-1]) if last == "nominal" else max(float(s[-1]), float(S[:, -1].max()))
    if s.size == 1:
        lo = first
    return map_singular_values(s, cp, first=first, last=lo, clamp=clamp)


@dataclass(frozen=True)
class ConditionedG:
    """The decomposition of one ``G`` and its conditioned twin (read-only arrays).

    Attributes
    ----------
    G : the decomposed matrix (for weighted outputs: ``Q^(1/2) G``).
    T, sigma, V : its thin SVD ``G = T diag(sigma) V'``.
    cp : the contribution profile used (``None`` for the identity map).
    sigma_C : the modified singular values.
    G_C : ``T diag(sigma_C) V'`` (exactly ``G`` for the identity map).
    """

    G: np.ndarray
    T: np.ndarray
    sigma: np.ndarray
    V: np.ndarray
    cp: np.ndarray | None
    sigma_C: np.ndarray
    G_C: np.ndarray

    def __post_init__(self) -> None:
        for name in ("G", "T", "sigma", "V", "sigma_C", "G_C"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        if self.cp is not None:
            object.__setattr__(self, "cp", _ro(self.cp))

    @property
    def condition_number(self) -> float:
        """``sigma_1 / sigma_Nu`` of ``G``."""
        return condition_number(self.sigma)

    @property
    def robust_condition_number(self) -> float:
        """``sigma_C1 / sigma_CNu`` of ``G_C``."""
        return condition_number(self.sigma_C)


def condition(
    G: Any,
    *,
    ny: int = 1,
    sigma_map: str = "affine",
    clamp: bool = False,
    sigma_set: Any = None,
    last: str = "nominal",
) -> ConditionedG:
    """Decompose ``G`` and build ``G_C = T diag(sigma_C) V'``.

    Parameters
    ----------
    G : (ny*n_rows, Nu) EPSAC matrix (weighted), single input for the affine map.
    ny : number of stacked outputs (for ``Cp``).
    sigma_map : {"affine", "identity"}
        ``"identity"`` returns ``G_C = G`` unchanged (plain EPSAC, bit for bit).
    clamp : never lower a singular value (``max(sigma_C, sigma)``).
    sigma_set : (n_models, Nu), optional
        singular values of an uncertainty set (the hypersphere); with the identity map it is
        not allowed.
    last : {"nominal", "max"}
        ``sigma_C[Nu]`` of the hypersphere.
    """
    if sigma_map not in SIGMA_MAPS:
        raise ProblemDefinitionError(
            f"sigma_map must be one of {', '.join(map(repr, SIGMA_MAPS))} (got {sigma_map!r})"
        )
    Gm = _as_G(G)
    T, s, V = thin_svd(Gm)
    if sigma_map == "identity":
        if sigma_set is not None:
            raise ProblemDefinitionError(
                "sigma_set (an uncertainty set) needs sigma_map='affine' (got 'identity')"
            )
        return ConditionedG(Gm, T, s, V, None, s.copy(), Gm)
    cp = contribution_profile(Gm, ny=ny)
    if sigma_set is None:
        sC = map_singular_values(s, cp, clamp=clamp)
    else:
        sC = hypersphere_singular_values(s, sigma_set, cp, last=last, clamp=clamp)
    return ConditionedG(Gm, T, s, V, cp, sC, (T * sC[None, :]) @ V.T)


# ---------------------------------------------------------------------------- model sets


def epsac_G(
    model: LinearModel,
    *,
    N2: int,
    Nu: int = 1,
    N1: int = 1,
    parameterization: InputParameterization | None = None,
    output_weights: Any = None,
) -> np.ndarray:
    """The EPSAC ``G`` of a linear model, as :class:`~robust_mpc.Epsac` builds it,
    optionally scaled row-wise by the square roots of ``output_weights`` (one per output)."""
    if not isinstance(model, LinearModel):
        raise ProblemDefinitionError(f"model must be a LinearModel (got {type(model).__name__})")
    par = EpsacMoves(Nu) if parameterization is None else parameterization
    M = par.basis(N2)
    _, T = model.free_response_matrices(N2)
    G = build_G(T, M, ny=model.ny, nu=model.nu, N1=N1, N2=N2)
    if output_weights is not None:
        q = np.asarray(output_weights, dtype=float).ravel()
        if q.size != model.ny or np.any(q <= 0):
            raise ProblemDefinitionError(
                f"output_weights must hold {model.ny} positive numbers (got {q.tolist()})"
            )
        G = np.repeat(np.sqrt(q), N2 - N1 + 1)[:, None] * G
    return G


def set_singular_values(Gs: Sequence[Any]) -> np.ndarray:
    """Singular values (n_models, Nu) of a sequence of ``G`` matrices of equal shape."""
    mats = [_as_G(G) for G in Gs]
    if not mats:
        raise ProblemDefinitionError("the model set must hold at least one model (got none)")
    shapes = {m.shape for m in mats}
    if len(shapes) != 1:
        raise ProblemDefinitionError(
            f"every G of the set must have the same shape (got {sorted(shapes)})"
        )
    return np.array([np.linalg.svd(m, compute_uv=False) for m in mats])


def parameter_box(
    nominal: Mapping[str, float], bounds: Mapping[str, tuple[float, float]]
) -> list[dict[str, float]]:
    """The ``2^m`` vertices of a parameter box: ``nominal`` with each parameter of
    ``bounds`` at its lower or upper end (the others keep their nominal values)."""
    names = list(bounds)
    for name in names:
        if name not in nominal:
            raise ProblemDefinitionError(
                f"bounds names a parameter absent from nominal: {name!r} (known: {sorted(nominal)})"
            )
        lo, hi = bounds[name]
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
            raise ProblemDefinitionError(
                f"bounds[{name!r}] must be finite with lo <= hi (got {bounds[name]!r})"
            )
    out = []
    for corner in itertools.product(*[bounds[n] for n in names]):
        p = dict(nominal)
        p.update({n: float(val) for n, val in zip(names, corner, strict=True)})
        out.append(p)
    return out


def parameter_samples(
    nominal: Mapping[str, float],
    bounds: Mapping[str, tuple[float, float]],
    n: int,
    *,
    seed: int = 0,
) -> list[dict[str, float]]:
    """``n`` uniform samples of the parameter box (seeded, reproducible)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ProblemDefinitionError(f"n must be an integer >= 1 (got {n!r})")
    parameter_box(nominal, bounds)  # validates
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p = dict(nominal)
        p.update({name: float(rng.uniform(*bounds[name])) for name in bounds})
        out.append(p)
    return out


def model_set(factory: Callable[..., Any], parameters: Sequence[Mapping[str, Any]]) -> list[Any]:
    """``[factory(**p) for p in parameters]``: the models of an uncertainty set."""
    if not callable(factory):
        raise ProblemDefinitionError(f"factory must be callable params -> model (got {factory!r})")
    return [factory(**dict(p)) for p in parameters]
