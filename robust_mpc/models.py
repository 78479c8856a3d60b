"""Prediction models: discrete linear state space and nonlinear CasADi ODEs.

Conventions (see ``docs/conventions.md``):

* discrete time ``x(t+1) = A x(t) + B u(t)``, ``y(t) = C x(t) + D u(t)``;
* continuous models are discretised by zero-order hold at the sampling period ``Ts`` [s];
* impulse coefficients ``h_k = C A^(k-1) B`` for ``k >= 1`` and ``h_0 = D``; step coefficients
  ``g_k = h_0 + h_1 + ... + h_k`` (``= h_1 + ... + h_k`` for strictly proper models).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.signal

from . import _validation as v
from .exceptions import ProblemDefinitionError

__all__ = ["LinearModel", "NonlinearModel", "Model"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation through the matrix exponential of ``[[A, B], [0, 0]]``."""
    nx, nu = B.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx] = A * Ts
    M[:nx, nx:] = B * Ts
    E = scipy.linalg.expm(M)
    return E[:nx, :nx], E[:nx, nx:]


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A discrete linear time-invariant model ``x+ = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    A, B, C, D : array_like
        discrete-time matrices of shapes (nx, nx), (nx, nu), (ny, nx), (ny, nu). ``D``
        defaults to zeros.
    Ts : float
        sampling period [s], > 0.
    name : str
        label used in logs and plots.

    Use :meth:`from_continuous` for a continuous model (zero-order hold) and
    :meth:`from_transfer_function` for (MIMO) transfer functions.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ts: float
    name: str = ""
    _has_feedthrough: bool = field(init=False, repr=False, compare=False)

    def __init__(self, A: Any, B: Any, C: Any, D: Any = None, *, Ts: float, name: str = "") -> None:
        A_ = v.as_matrix("A", A)
        if A_.shape[0] != A_.shape[1]:
            raise ProblemDefinitionError(f"A must be square (got shape {A_.shape})")
        nx = A_.shape[0]
        B_ = v.as_matrix("B", B, (nx, None))
        C_ = v.as_matrix("C", C, (None, nx))
        nu, ny = B_.shape[1], C_.shape[0]
        D_ = np.zeros((ny, nu)) if D is None else v.as_matrix("D", D, (ny, nu))
        object.__setattr__(self, "A", _readonly(A_))
        object.__setattr__(self, "B", _readonly(B_))
        object.__setattr__(self, "C", _readonly(C_))
        object.__setattr__(self, "D", _readonly(D_))
        object.__setattr__(self, "_has_feedthrough", bool(np.any(D_)))
        object.__setattr__(self, "Ts", v.positive_float("Ts", Ts, unit=" [s]"))
        object.__setattr__(self, "name", str(name))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_discrete(
        cls, A: Any, B: Any, C: Any, D: Any = None, *, Ts: float, name: str = ""
    ) -> LinearModel:
        """The model from discrete-time matrices (same as the constructor)."""
        return cls(A, B, C, D, Ts=Ts, name=name)

    @classmethod
    def from_continuous(
        cls, A: Any, B: Any, C: Any, D: Any = None, *, Ts: float, name: str = ""
    ) -> LinearModel:
        """Discretise ``xdot = A x + B u``, ``y = C x + D u`` by zero-order hold at ``Ts`` [s]."""
        A_ = v.as_matrix("A", A)
        if A_.shape[0] != A_.shape[1]:
            raise ProblemDefinitionError(f"A must be square (got shape {A_.shape})")
        B_ = v.as_matrix("B", B, (A_.shape[0], None))
        Ts_ = v.positive_float("Ts", Ts, unit=" [s]")
        Ad, Bd = zoh(A_, B_, Ts_)
        return cls(Ad, Bd, C, D, Ts=Ts_, name=name)

    @classmethod
    def from_transfer_function(
        cls,
        num: Any,
        den: Any,
        *,
        Ts: float,
        domain: str = "s",
        name: str = "",
    ) -> LinearModel:
        """A model from transfer functions.

        Parameters
        ----------
        num, den : sequence of float, or nested lists ``[ny][nu]`` of them
            polynomial coefficients, highest power first. SISO: ``num=[1, 2]``,
            ``den=[1, 3, 2]``. MIMO: ``num[i][j]``, ``den[i][j]`` from input j to output i.
        Ts : float
            sampling period [s].
        domain : {"s", "z"}
            ``"s"``: continuous transfer functions, discretised by zero-order hold;
            ``"z"``: discrete transfer functions in powers of ``z``.
        """
        domain = v.choice("domain", domain, ("s", "z"))
        Ts_ = v.positive_float("Ts", Ts, unit=" [s]")
        num_m, den_m = _tf_matrix("num", num), _tf_matrix("den", den)
        if len(num_m) != len(den_m) or any(
            len(a) != len(b) for a, b in zip(num_m, den_m, strict=True)
        ):
            raise ProblemDefinitionError(
                "num and den must have the same [ny][nu] layout "
                f"(got num {[len(r) for r in num_m]}, den {[len(r) for r in den_m]})"
            )
        ny, nu = len(num_m), len(num_m[0])
        blocks_A, blocks_B, D = [], [], np.zeros((ny, nu))
        rows_C: list[tuple[int, np.ndarray]] = []
        for i in range(ny):
            for j in range(nu):
                n_ij, d_ij = num_m[i][j], den_m[i][j]
                if d_ij.size == 0 or d_ij[0] == 0:
                    raise ProblemDefinitionError(
                        f"den[{i}][{j}] must have a non-zero leading coefficient "
                        f"(got {d_ij.tolist()})"
                    )
                if np.trim_zeros(n_ij, "f").size > d_ij.size:
                    raise ProblemDefinitionError(
                        f"transfer function ({i}, {j}) must be proper: deg num <= deg den "
                        f"(got num {n_ij.tolist()}, den {d_ij.tolist()})"
                    )
                a, b, c, d = scipy.signal.tf2ss(n_ij, d_ij)
                blocks_A.append(a)
                bj = np.zeros((a.shape[0], nu))
                bj[:, j] = b[:, 0]
                blocks_B.append(bj)
                rows_C.append((i, c))
                D[i, j] = d[0, 0] if d.size else 0.0
        A = scipy.linalg.block_diag(*blocks_A) if blocks_A else np.zeros((0, 0))
        B = np.vstack(blocks_B)
        nx = A.shape[0]
        C = np.zeros((ny, nx))
        col = 0
        for (i, c), a in zip(rows_C, blocks_A, strict=True):
            C[i, col : col + a.shape[0]] = c[0]
            col += a.shape[0]
        if nx == 0:  # static gain: keep one dummy state so that the matrices stay 2-D
            A, B, C = np.zeros((1, 1)), np.zeros((1, nu)), np.zeros((ny, 1))
        if domain == "s":
            return cls.from_continuous(A, B, C, D, Ts=Ts_, name=name)
        return cls(A, B, C, D, Ts=Ts_, name=name)

    # ------------------------------------------------------------------ properties
    @property
    def nx(self) -> int:
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        return int(self.B.shape[1])

    @property
    def ny(self) -> int:
        return int(self.C.shape[0])

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (discrete poles)."""
        return np.linalg.eigvals(self.A)

    @property
    def is_stable(self) -> bool:
        return bool(np.all(np.abs(self.poles) < 1.0))

    # ------------------------------------------------------------------ responses
    def impulse_response(self, n: int) -> np.ndarray:
        """``h_1 .. h_n`` as an array of shape (n, ny, nu), ``h_k = C A^(k-1) B``."""
        n = v.integer("n", n, minimum=1)
        out = np.empty((n, self.ny, self.nu))
        AkB = np.array(self.B)
        for k in range(n):
            out[k] = self.C @ AkB
            AkB = self.A @ AkB
        return out

    def step_response(self, n: int) -> np.ndarray:
        """``g_1 .. g_n`` of shape (n, ny, nu): ``g_k = D + h_1 + ... + h_k``."""
        return np.cumsum(self.impulse_response(n), axis=0) + self.D[None]

    def free_response_matrices(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(O, T)`` with ``Y = O x(t) + T vec(u)``: outputs ``y(t+1..t+n)`` (stacked
        output-major, shape (ny*n,)) from the state ``x(t)`` and the inputs
        ``u(t..t+n-1)`` (stacked input-major, shape (nu*n,)). ``y(t+k)`` includes
        ``D u(t+k)``, with ``u(t+n) = u(t+n-1)`` (last input held)."""
        n = v.integer("n", n, minimum=1)
        ny, nu, nx = self.ny, self.nu, self.nx
        Obs = np.empty((ny, n, nx))  # the O of Y = O x(t) + T vec(u)
        CAk = self.C @ self.A
        for k in range(n):
            Obs[:, k, :] = CAk
            CAk = CAk @ self.A
        h = np.concatenate([self.D[None], self.impulse_response(n)], axis=0)  # h_0..h_n
        T = np.zeros((ny, n, nu, n))
        for k in range(n):  # y(t+k+1)
            for j in range(k + 2):  # u(t+j), j <= k+1 (j = k+1 is the feedthrough)
                # u(t+n) lies past the sequence: the last input is held
                T[:, k, :, min(j, n - 1)] += h[k + 1 - j]
        return Obs.reshape(ny * n, nx), T.reshape(ny * n, nu * n)

    # ------------------------------------------------------------------ simulation
    def step(self, x: Any, u: Any) -> np.ndarray:
        """The next state ``A x + B u``."""
        return self.A @ np.asarray(x, dtype=float) + self.B @ np.asarray(u, dtype=float)

    def output(self, x: Any, u: Any = None) -> np.ndarray:
        """``C x + D u`` (``u`` may be omitted for strictly proper models)."""
        y = self.C @ np.asarray(x, dtype=float)
        if u is not None and self._has_feedthrough:
            y = y + self.D @ np.asarray(u, dtype=float)
        return y

    def simulate(self, u: Any, x0: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Simulate inputs ``u`` of shape (n, nu) from ``x0``.

        Returns ``(X, Y)``: states of shape (n+1, nx) and outputs ``y(t) = C x(t) + D u(t)``
        of shape (n, ny).
        """
        U = _input_sequence(u, self.nu)
        x = np.zeros(self.nx) if x0 is None else v.as_vector("x0", x0, self.nx)
        X = np.empty((U.shape[0] + 1, self.nx))
        X[0] = x
        for k in range(U.shape[0]):
            X[k + 1] = self.A @ X[k] + self.B @ U[k]
        Y = X[:-1] @ self.C.T + U @ self.D.T
        return X, Y

    def __repr__(self) -> str:
        name = f", name={self.name!r}" if self.name else ""
        return f"LinearModel(nx={self.nx}, nu={self.nu}, ny={self.ny}, Ts={self.Ts}{name})"


def _tf_matrix(name: str, value: Any) -> list[list[np.ndarray]]:
    """Normalise SISO / MIMO polynomial input to a [ny][nu] list of 1-D arrays."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) == 0:
        raise ProblemDefinitionError(
            f"{name} must be a list of coefficients or a [ny][nu] nested list (got {value!r})"
        )
    first = value[0]
    try:
        if np.isscalar(first):
            return [[v.as_vector(name, value)]]
        if isinstance(first, Sequence | np.ndarray) and len(first) and np.isscalar(first[0]):
            # a list of polynomials: one per output, single input ([ny][1])
            return [[v.as_vector(f"{name}[{i}]", row)] for i, row in enumerate(value)]
        rows = [
            [v.as_vector(f"{name}[{i}][{j}]", p) for j, p in enumerate(row)]
            for i, row in enumerate(value)
        ]
    except TypeError as exc:
        raise ProblemDefinitionError(
            f"{name} is not a valid polynomial layout (got {value!r})"
        ) from exc
    if len({len(r) for r in rows}) != 1:
        raise ProblemDefinitionError(
            f"{name} rows must all have nu entries (got {[len(r) for r in rows]})"
        )
    return rows


def _input_sequence(u: Any, nu: int) -> np.ndarray:
    U = np.asarray(u, dtype=float)
    if U.ndim == 1 and nu == 1:
        U = U[:, None]
    if U.ndim != 2 or U.shape[1] != nu:
        raise ProblemDefinitionError(f"u must have shape (n, {nu}) (got {U.shape})")
    if not np.all(np.isfinite(U)):
        raise ProblemDefinitionError("u must contain only finite numbers")
    return U


# ---------------------------------------------------------------------------- nonlinear


def _as_function(name: str, fn: Any, nx: int, nu: int, n_out: int | None) -> ca.Function:
    """A CasADi Function (x, u) -> out from a Function or a Python callable on symbols."""
    if isinstance(fn, ca.Function):
        if fn.n_in() != 2 or fn.n_out() != 1:
            raise ProblemDefinitionError(
                f"{name} must map (x, u) to one output "
                f"(got {fn.n_in()} inputs, {fn.n_out()} outputs)"
            )
        if fn.size1_in(0) != nx or fn.size1_in(1) != nu:
            raise ProblemDefinitionError(
                f"{name} inputs must be x ({nx},) and u ({nu},) "
                f"(got {fn.size_in(0)} and {fn.size_in(1)})"
            )
        return fn
    if not callable(fn):
        raise ProblemDefinitionError(
            f"{name} must be a casadi.Function or a callable f(x, u) (got {fn!r})"
        )
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    try:
        out = fn(x, u)
        out = ca.vertcat(*out) if isinstance(out, (list, tuple)) else ca.SX(out)
    except Exception as exc:
        raise ProblemDefinitionError(
            f"{name}(x, u) could not be evaluated on CasADi symbols: {exc}"
        ) from exc
    if out.size2() != 1 or (n_out is not None and out.size1() != n_out):
        raise ProblemDefinitionError(
            f"{name}(x, u) must return a vector of length {n_out} (got shape {out.shape})"
        )
    return ca.Function(name, [x, u], [out], ["x", "u"], [name])


class NonlinearModel:
    """A nonlinear model ``xdot = f(x, u)``, ``y = h(x, u)`` discretised at ``Ts``.

    Parameters
    ----------
    f : casadi.Function or callable
        continuous dynamics (x, u) -> xdot; a Python callable is evaluated once on CasADi
        symbols (use ``casadi.sin`` etc.).
    h : casadi.Function or callable, optional
        output map (x, u) -> y; defaults to ``y = x``.
    nx, nu : int
        state and input dimensions.
    Ts : float
        sampling period [s].
    integrator : {"rk4", "cvodes", "idas", "collocation"}
        ``"rk4"`` uses ``substeps`` fixed Runge-Kutta 4 steps per sample; the others call
        ``casadi.integrator`` over ``Ts`` with the input held (zero-order hold).
    substeps : int
        RK4 steps per sampling period.
    discrete : bool
        if True, ``f`` already is the discrete map ``x(t+1) = f(x(t), u(t))``.
    integrator_options : dict, optional
        options of ``casadi.integrator`` (default tolerances 1e-10 for CVODES/IDAS).
    """

    def __init__(
        self,
        f: Any,
        h: Any = None,
        *,
        nx: int,
        nu: int,
        Ts: float,
        integrator: str = "rk4",
        substeps: int = 4,
        discrete: bool = False,
        integrator_options: dict[str, Any] | None = None,
        name: str = "",
    ) -> None:
        self.nx = v.integer("nx", nx, minimum=1)
        self.nu = v.integer("nu", nu, minimum=1)
        self.Ts = v.positive_float("Ts", Ts, unit=" [s]")
        self.integrator = v.choice(
            "integrator", integrator, ("rk4", "cvodes", "idas", "collocation")
        )
        self.substeps = v.integer("substeps", substeps, minimum=1)
        self.name = str(name)
        self.f = _as_function("f", f, self.nx, self.nu, self.nx)
        if h is None:
            xs, us = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
            self.h = ca.Function("h", [xs, us], [xs], ["x", "u"], ["h"])
        else:
            self.h = _as_function("h", h, self.nx, self.nu, None)
        self.ny = int(self.h.size1_out(0))
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
        if discrete:
            x_next = self.f(x, u)
        elif self.integrator == "rk4":
            dt = self.Ts / self.substeps
            xk = x
            for _ in range(self.substeps):
                k1 = self.f(xk, u)
                k2 = self.f(xk + dt / 2 * k1, u)
                k3 = self.f(xk + dt / 2 * k2, u)
                k4 = self.f(xk + dt * k3, u)
                xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x_next = xk
        else:
            xm, um = ca.MX.sym("x", self.nx), ca.MX.sym("u", self.nu)
            ode = {"x": xm, "p": um, "ode": self.f(xm, um)}
            iopts = (
                {"abstol": 1e-10, "reltol": 1e-10} if self.integrator in ("cvodes", "idas") else {}
            )
            iopts.update(integrator_options or {})
            intg = ca.integrator("integrator", self.integrator, ode, 0.0, self.Ts, iopts)
            self.F = ca.Function("F", [xm, um], [intg(x0=xm, p=um)["xf"]], ["x", "u"], ["x_next"])
            x_next = None
        if x_next is not None:
            self.F = ca.Function("F", [x, u], [x_next], ["x", "u"], ["x_next"])
        self._jac_cache: dict[int, ca.Function] = {}

    # ------------------------------------------------------------------ numeric helpers
    def step(self, x: Any, u: Any) -> np.ndarray:
        """The state one sample later."""
        return np.asarray(self.F(np.asarray(x, float), np.asarray(u, float)), dtype=float).ravel()

    def output(self, x: Any, u: Any = None) -> np.ndarray:
        uu = np.zeros(self.nu) if u is None else np.asarray(u, float)
        return np.asarray(self.h(np.asarray(x, float), uu), dtype=float).ravel()

    def simulate(self, u: Any, x0: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """States (n+1, nx) and outputs ``y(t) = h(x(t), u(t))`` (n, ny) under inputs (n, nu)."""
        U = _input_sequence(u, self.nu)
        x = np.zeros(self.nx) if x0 is None else v.as_vector("x0", x0, self.nx)
        X = np.empty((U.shape[0] + 1, self.nx))
        Y = np.empty((U.shape[0], self.ny))
        X[0] = x
        for k in range(U.shape[0]):
            Y[k] = self.output(X[k], U[k])
            X[k + 1] = self.step(X[k], U[k])
        return X, Y

    def linearize(self, x0: Any, u0: Any) -> LinearModel:
        """The discrete linear model of the deviations about ``(x0, u0)``.

        ``dx(t+1) = A dx + B du``, ``dy = C dx + D du`` with the Jacobians of the
        discretised map ``F`` and of ``h`` (exact, by CasADi's algorithmic differentiation).
        """
        xs = v.as_vector("x0", x0, self.nx)
        us = v.as_vector("u0", u0, self.nu)
        x, u = ca.MX.sym("x", self.nx), ca.MX.sym("u", self.nu)
        J = ca.Function(
            "J",
            [x, u],
            [
                ca.jacobian(self.F(x, u), x),
                ca.jacobian(self.F(x, u), u),
                ca.jacobian(self.h(x, u), x),
                ca.jacobian(self.h(x, u), u),
            ],
        )
        A, B, C, D = (np.asarray(m, dtype=float) for m in J(xs, us))
        return LinearModel(
            A, B, C, D, Ts=self.Ts, name=f"{self.name} linearised" if self.name else "linearised"
        )

    def prediction_function(self, n: int) -> ca.Function:
        """CasADi Function ``(x0, u[n*nu]) -> (Y[n*ny], dY/du)`` of the outputs
        ``y(t+1..t+n)`` under inputs ``u(t..t+n-1)`` (input-major stacking, output-major
        result), built once per horizon and cached."""
        if n in self._jac_cache:
            return self._jac_cache[n]
        x0 = ca.MX.sym("x0", self.nx)
        useq = ca.MX.sym("u", self.nu * n)
        Umat = ca.reshape(useq, n, self.nu).T  # (nu, n): column j is u(t+j)
        sim = self.F.mapaccum("sim", n)
        X = sim(x0, Umat)  # (nx, n): column k is x(t+k+1)
        U_next = ca.horzcat(Umat[:, 1:], Umat[:, n - 1]) if n > 1 else Umat
        hmap = self.h.map(n)
        Ymat = hmap(X, U_next)  # (ny, n): y(t+k+1) with u(t+k+1) (last input held beyond)
        Y = ca.reshape(Ymat.T, self.ny * n, 1)
        fun = ca.Function(
            "prediction", [x0, useq], [Y, ca.jacobian(Y, useq)], ["x0", "u"], ["Y", "dYdu"]
        )
        self._jac_cache[n] = fun
        return fun

    def __repr__(self) -> str:
        return (
            f"NonlinearModel(nx={self.nx}, nu={self.nu}, ny={self.ny}, Ts={self.Ts}, "
            f"integrator={self.integrator!r})"
        )


Model = LinearModel | NonlinearModel
