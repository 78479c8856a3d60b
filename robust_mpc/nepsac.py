"""NEPSAC: EPSAC for nonlinear models (a line-searched Gauss-Newton iteration) and IPOPT.

The controller (:class:`~robust_mpc.Epsac`) hands this module what it needs through a
small, explicit interface:

* :class:`NepsacProblem`, the structure of the problem, fixed at construction (prediction
  function, stacked rows, move basis, weights, static input rows, output-row kind, the
  iteration's tolerance, limit and policy);
* per step the model state ``x``, the base sequence ``ub``, the reference ``R``, the
  disturbance prediction ``n_pred``, the output bounds and the previous optimal sequence
  (the warm start);
* for the NEPSAC iteration, a callback ``solve_linearised(ub, G_k, e, ybase)`` that solves
  the linear EPSAC sub-problem ``min |R - (ybase + G_k U)|^2_Q + input_weight |U|^2``
  subject to the step's input bounds about ``ub`` (least squares or the controller's
  constrained QP) and returns a :class:`LinearisedStep`.

The iteration (see ``docs/nepsac.md``)
--------------------------------------
The unknown is the total move ``U`` about the step's base ``ub`` (``u = ub + M U``); the
cost is the true nonlinear one, ``|R - y(ub + M U)|^2_Q + input_weight |U|^2`` (+ the soft
output penalty). At iterate ``U_k`` the model is linearised about ``u_k = ub + M U_k``
(``y(u_k)`` and ``G_k = dy/dU``) and the sub-problem is solved *for the total move*: the
callback gets ``e = R - y(u_k) + G_k U_k`` and ``ybase = y(u_k) - G_k U_k``, so the input
weight acts on the total ``U`` (not on the increment) and the bounds stay those of the
base. The Gauss-Newton direction ``d = V - U_k`` is then line-searched on the true cost
(backtracking with an Armijo test against the decrease the linearised model predicts; a
full step is extended, inside the input bounds, where the true cost is much flatter than
the model). After a full step, the next sub-problem keeps that step's ``G`` and takes
the exact gradient of the true cost (simplified Gauss-Newton: one reverse sweep instead of
a Jacobian). Without output rows, after three iterations the sub-problem is
given the exact Hessian of the true cost (made positive definite) instead: Newton steps,
for the large-residual problems (a reactor's exponential kinetics) on which Gauss-Newton
creeps. On a linear model the first direction is the exact optimum, so NEPSAC equals
EPSAC with any weights. The iteration has converged when ``max |d| <= tol``, or when the
model predicts a decrease below 1e-13 of the cost along ``d`` (flat to round-off); a step
that stops at the iteration limit, or whose line search finds no decrease, is reported as
:attr:`~robust_mpc.qp.SolveStatus.NOT_CONVERGED` and handled by ``on_not_converged``.

:func:`solve` returns a :class:`~robust_mpc._solution.MoveSolution`;
:class:`IpoptNepsac` solves the whole nonlinear problem with IPOPT instead, built on the
model's values only (IPOPT's derivatives come from CasADi) and warm-started.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from ._solution import MoveSolution
from .exceptions import ProblemDefinitionError, SolverError
from .qp import INF, SolveStatus

__all__ = [
    "ON_NOT_CONVERGED",
    "NotConvergedWarning",
    "NepsacProblem",
    "LinearisedStep",
    "IpoptSolution",
    "IpoptNepsac",
    "base_response",
    "check_on_not_converged",
    "solve",
]

#: what a step that did not converge does: warn (and apply the last iterate), raise
#: :class:`~robust_mpc.exceptions.SolverError`, or accept it silently
ON_NOT_CONVERGED = ("warn", "raise", "accept")

_ARMIJO = 1e-4  # sufficient-decrease fraction of the predicted decrease
_MAX_HALVINGS = 30
_MAX_EXTRAPOLATION = 10.0
#: Gauss-Newton iterations before the Newton sub-problem takes over (no output rows)
_NEWTON_AFTER = 3  # the longest extended step, in full Gauss-Newton steps


class NotConvergedWarning(UserWarning):
    """A NEPSAC step stopped before its convergence test held (``on_not_converged="warn"``)."""


def check_on_not_converged(value: Any) -> str:
    """Validate the ``on_not_converged`` option (one of :data:`ON_NOT_CONVERGED`)."""
    if not isinstance(value, str) or value not in ON_NOT_CONVERGED:
        raise ProblemDefinitionError(
            "on_not_converged must be one of "
            f"{', '.join(map(repr, ON_NOT_CONVERGED))} (got {value!r})"
        )
    return value


@dataclass(frozen=True)
class NepsacProblem:
    """What NEPSAC needs of the controller, fixed at construction.

    Attributes
    ----------
    pred_fun : CasADi function ``(x0, vec(u)) -> (Y, dY/du)`` over ``N2`` samples.
    rows : indices of the predicted rows ``N1..N2`` in the stacked (ny*N2,) output.
    Mfull : (nu*N2, nu*Nu) move basis, input-major.
    nu, ny, N2, n_rows : sizes (``n_rows = N2 - N1 + 1``).
    row_weights : (ny*n_rows,) output weight of each stacked row.
    input_weight : weight of ``|U|^2`` (a scalar, or one per move).
    slack_weight : (quadratic, linear) slack weights.
    n_slack : number of slack variables (``ny`` with soft output rows, else 0).
    A_static : (n_lin, nu*Nu) input/rate rows that are not plain variable bounds.
    output_rows : ``None`` (no output rows), ``"hard"`` or ``"soft"``.
    tol, max_iter : the iteration has converged when the Gauss-Newton direction satisfies
        ``max |d| <= tol`` [input units]; it stops after ``max_iter`` iterations.
    solver_options : extra IPOPT/CasADi options.
    on_not_converged : {"warn", "raise", "accept"}, see :data:`ON_NOT_CONVERGED`.
    model : the :class:`~robust_mpc.NonlinearModel` (its discrete map ``F`` and output map
        ``h``): IPOPT then uses multiple shooting; ``None``: single shooting.
    """

    pred_fun: Any
    rows: np.ndarray
    Mfull: np.ndarray
    nu: int
    ny: int
    N2: int
    n_rows: int
    row_weights: np.ndarray
    input_weight: Any
    slack_weight: tuple[float, float]
    n_slack: int
    A_static: np.ndarray
    output_rows: str | None
    tol: float
    max_iter: int
    solver_options: dict[str, Any]
    on_not_converged: str = "warn"
    model: Any = None
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_on_not_converged(self.on_not_converged)

    @property
    def nU(self) -> int:
        return int(self.Mfull.shape[1])

    # ------------------------------------------------------------------ cached functions
    def functions(self) -> tuple[Any, Any]:
        """``(jacobian_fun, values_fun)``: CasADi functions ``(x0, vec(u)) -> (Y, dY/du)``
        and ``-> Y`` (dense outputs), expanded to SX where the model allows it (several
        times faster than the MX graph)."""
        if "jac" not in self._cache:
            xs = ca.MX.sym("x0", self.pred_fun.size1_in(0))
            us = ca.MX.sym("u", self.pred_fun.size1_in(1))
            Y, J = self.pred_fun(xs, us)
            jac = _expanded(ca.Function("jacobian", [xs, us], [ca.densify(Y), ca.densify(J)]))
            vals = _expanded(ca.Function("values", [xs, us], [ca.densify(Y)]))
            self._cache["jac"], self._cache["vals"] = jac, vals
            self._cache["fast_jac"], self._cache["fast_vals"] = _FastCall(jac), _FastCall(vals)
            self._cache["identity_M"] = self.Mfull.shape[0] == self.Mfull.shape[1] and bool(
                np.array_equal(self.Mfull, np.eye(self.Mfull.shape[0]))
            )
        return self._cache["jac"], self._cache["vals"]

    def fast(self) -> tuple[_FastCall, _FastCall, bool]:
        """The numeric calls of :meth:`functions` and whether ``Mfull`` is the identity."""
        c = self._cache
        if "fast_jac" not in c:
            self.functions()
        return c["fast_jac"], c["fast_vals"], c["identity_M"]

    @property
    def all_rows(self) -> bool:
        """Every predicted sample is a row (``N1 = 1``): no selection of rows needed."""
        c = self._cache
        if "all_rows" not in c:
            n = self.ny * self.N2
            c["all_rows"] = self.rows.size == n and bool(np.array_equal(self.rows, np.arange(n)))
        return bool(c["all_rows"])

    def moves(self, U: np.ndarray) -> np.ndarray:
        """``Mfull @ U``: the input-sequence offset of the moves ``U`` (input-major)."""
        return U if self.fast()[2] else self.Mfull @ U

    def frozen_hessian(self, G: np.ndarray) -> tuple[np.ndarray, Any]:
        """``G'WG`` and its upper Cholesky factor (LAPACK ``dpotrf``) for the
        simplified iteration, kept while the same ``G`` is reused.

        Raises
        ------
        numpy.linalg.LinAlgError
            when ``G'WG`` is not positive definite.
        """
        c = self._cache
        hit = c.get("frozen")
        if hit is not None and hit[0] is G:
            return hit[1], hit[2]
        Hgn = G.T @ (self.row_weights[:, None] * G)
        fac, info = scipy.linalg.lapack.dpotrf(Hgn, lower=0, clean=1)
        if info != 0:
            raise np.linalg.LinAlgError("G'WG is not positive definite")
        c["frozen"] = (G, Hgn, fac)
        return Hgn, fac

    def tracking_hessian(self) -> Any:
        """CasADi function ``(x0, vec(u), R, n_pred) -> d^2/du^2 |R - Y - n_pred|^2_Q``
        (the exact Hessian of the tracking term in the input sequence)."""
        if "hess" not in self._cache:
            jac, vals = self.functions()
            sym: Any = ca.SX if vals.is_a("SXFunction") else ca.MX
            xs = sym.sym("x0", self.pred_fun.size1_in(0))
            us = sym.sym("u", self.pred_fun.size1_in(1))
            R = sym.sym("R", self.rows.size)
            npred = sym.sym("n", self.rows.size)
            Y = vals(xs, us)[self.rows.tolist()]
            err = R - Y - npred
            T = ca.dot(ca.DM(self.row_weights) * err, err)
            self._cache["hess"] = ca.Function(
                "tracking_hessian", [xs, us, R, npred], [ca.densify(ca.hessian(T, us)[0])]
            )
        return self._cache["hess"]

    def tracking_gradient(self) -> _FastCall:
        """``(x0, vec(u), R, n_pred) -> d/du |R - Y - n_pred|^2_Q`` (reverse mode)."""
        if "grad" not in self._cache:
            _, vals = self.functions()
            sym: Any = ca.SX if vals.is_a("SXFunction") else ca.MX
            xs = sym.sym("x0", self.pred_fun.size1_in(0))
            us = sym.sym("u", self.pred_fun.size1_in(1))
            R = sym.sym("R", self.rows.size)
            npred = sym.sym("n", self.rows.size)
            err = R - vals(xs, us)[self.rows.tolist()] - npred
            T = ca.dot(ca.DM(self.row_weights) * err, err)
            fun = ca.Function("tracking_gradient", [xs, us, R, npred], [ca.gradient(T, us)])
            self._cache["grad"] = _FastCall(fun)
        return self._cache["grad"]

    def projector(self) -> np.ndarray:
        """``pinv(Mfull)``: the moves of a sequence offset (for the warm start)."""
        if "pinvM" not in self._cache:
            self._cache["pinvM"] = np.linalg.pinv(self.Mfull)
        return self._cache["pinvM"]


class _FastCall:
    """A CasADi function evaluated through its buffer interface: numpy arrays in and out
    without DM conversions (dense outputs, column-major)."""

    def __init__(self, fun: Any) -> None:
        self._args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self._shapes = [(fun.size1_out(i), fun.size2_out(i)) for i in range(fun.n_out())]
        self._res = [np.zeros(r * c) for r, c in self._shapes]
        self._buf, self._eval = fun.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))  # type: ignore[arg-type]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, src in zip(self._args, args, strict=True):
            dst[:] = src
        self._eval()
        return [
            r.reshape(c, n).T.copy() if c > 1 else r.copy()
            for r, (n, c) in zip(self._res, self._shapes, strict=True)
        ]


def _expanded(fun: Any) -> Any:
    try:
        return fun.expand()
    except RuntimeError:  # a model with an MX-only part (e.g. a CVODES integrator)
        return fun


@dataclass(frozen=True)
class LinearisedStep:
    """The controller's solution of one linearised (EPSAC) sub-problem."""

    U: np.ndarray
    slack: np.ndarray
    status: SolveStatus
    status_text: str
    qp_iterations: int


@dataclass(frozen=True)
class IpoptSolution:
    """IPOPT's step: the moves, the solver's point ``z`` (for the warm start), ``G`` about
    the base sequence and the numbers of the NLP call (for error reports)."""

    moves: MoveSolution
    z: np.ndarray
    G: np.ndarray
    data: dict[str, np.ndarray]


def _non_finite(what: str, values: np.ndarray, problem: NepsacProblem, x: np.ndarray, where: str):
    """The error for a model that returned NaN/inf."""
    bad = np.flatnonzero(~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1))
    k = int(bad[0])
    if what == "output":
        out, sample = divmod(k, problem.n_rows)
        loc = f"{out} at predicted sample {sample + 1 + problem.N2 - problem.n_rows}"
    else:
        loc = f"row {k} of dY/du"
    return SolverError(
        f"NEPSAC: the model's prediction is not finite ({what} {loc} is "
        f"{values.reshape(values.shape[0], -1)[k][0]!r}) {where}, from the model state "
        f"x = {np.asarray(x).tolist()}; check the model (f, h) for NaN/inf in this region",
        solver="nepsac",
        status="non-finite model prediction",
    )


def base_response(
    problem: NepsacProblem, x: np.ndarray, ub: np.ndarray, *, where: str = "in a step"
) -> tuple[np.ndarray, np.ndarray]:
    """Model free response under ``ub`` (rows N1..N2, output-major) and ``G`` about it.

    Raises
    ------
    SolverError
        when the model returns a non-finite value (naming the output and sample).
    """
    jac, _, identity = problem.fast()
    Y, J = jac(x, ub.T.reshape(-1))
    if not problem.all_rows:
        Y, J = Y[problem.rows], J[problem.rows]
    if not np.isfinite(Y).all():
        raise _non_finite("output", Y, problem, x, where)
    if not np.isfinite(J).all():
        raise _non_finite("derivative", J, problem, x, where)
    return Y, (J if identity else J @ problem.Mfull)


def _values(problem: NepsacProblem, x: np.ndarray, useq_vec: np.ndarray) -> np.ndarray:
    _, vals, _ = problem.fast()
    Y = vals(x, useq_vec)[0]
    return Y if problem.all_rows else Y[problem.rows]


class _Merit:
    """The true cost of a total move ``U`` (tracking + input weight + output penalty)."""

    def __init__(self, problem, x, ub, R, n_pred, ylo, yhi) -> None:
        self.pb = problem
        self.x = x
        self.ubv = ub.T.reshape(-1)
        self.R = R
        self.n_pred = n_pred
        self.ylo, self.yhi = ylo, yhi
        self.w_in = np.broadcast_to(np.asarray(problem.input_weight, dtype=float), problem.nU)
        self.penalised = problem.output_rows is not None and ylo is not None and yhi is not None

    def slack(self, y: np.ndarray) -> np.ndarray:
        """Per output, the largest violation of its bounds over the horizon (>= 0)."""
        pb = self.pb
        if not self.penalised:
            return np.zeros(pb.n_slack)
        viol = np.maximum(np.maximum(self.ylo - y, y - self.yhi), 0.0)
        return viol.reshape(pb.ny, pb.n_rows).max(axis=1)

    def of(self, y: np.ndarray, U: np.ndarray) -> float:
        """Cost of the predicted outputs ``y`` (disturbance included) and moves ``U``."""
        err = self.R - y
        cost = float(err @ (self.pb.row_weights * err)) + float(U @ (self.w_in * U))
        if self.penalised:
            s = self.slack(y)
            q, lin = self.pb.slack_weight
            cost += float(q * (s @ s) + lin * s.sum())
        return cost

    def noise(self, y: np.ndarray, U: np.ndarray) -> float:
        """The rounding error of :meth:`of` at ``(y, U)``: each error ``r - y`` carries
        about ``eps (|r| + |y|)``, each squared term twice that times its size (a cost
        change below ten times this is not resolvable)."""
        eps = np.finfo(float).eps
        err = np.abs(self.R - y)
        scale = np.abs(self.R) + np.abs(y)
        tracking = float(self.pb.row_weights @ (err * scale))
        moves = float(self.w_in @ (U * U))
        return 20.0 * eps * (tracking + moves)

    def at(self, U: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and predicted outputs of the total move ``U`` (``inf`` if not finite)."""
        useq = self.ubv + self.pb.moves(U)
        y = _values(self.pb, self.x, useq) + self.n_pred
        if not np.isfinite(y).all():
            return np.inf, y
        return self.of(y, U), y


def _within(problem: NepsacProblem, U: np.ndarray, bounds, tol: float = 1e-9) -> bool:
    """``U`` satisfies the step's input and rate bounds (``bounds``: ``(lbx, ubx, lba, uba)``
    of the controller, None: no bounds)."""
    if bounds is None:
        return True
    lbx, ubx, lba, uba = bounds
    nU = U.size
    if np.any(U < lbx[:nU] - tol) or np.any(U > ubx[:nU] + tol):
        return False
    if lba.size:
        rows = problem.A_static @ U
        if np.any(rows < lba - tol) or np.any(rows > uba + tol):
            return False
    return True


def _warm_start(
    problem: NepsacProblem, merit: _Merit, warm: np.ndarray | None, phi0: float, bounds=None
):
    """The previous optimal sequence shifted by one sample, as a total move about this
    step's base, when the move basis represents it exactly, it satisfies this step's input
    and rate bounds (they may have changed: per-step bounds, ``retune``) and it lowers the
    cost."""
    if warm is None:
        return None
    shifted = np.vstack([warm[1:], warm[-1:]])
    target = shifted.T.reshape(-1) - merit.ubv
    U0 = problem.projector() @ target
    resid = float(np.max(np.abs(problem.Mfull @ U0 - target), initial=0.0))
    if resid > 1e-9 * (1.0 + float(np.max(np.abs(target), initial=0.0))):
        return None
    if not _within(problem, U0, bounds):
        return None
    phi, y = merit.at(U0)
    return (U0, phi, y) if phi < phi0 else None


def _max_step(U: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest ``a`` with ``lo <= U + a d <= hi`` (``U`` feasible; inf if unbounded)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(d > 0, (hi - U) / d, np.inf)
        down = np.where(d < 0, (lo - U) / d, np.inf)
    return float(max(0.0, min(np.min(up, initial=np.inf), np.min(down, initial=np.inf))))


def _extrapolate(merit, G, y, U, d, phi0, phi1, y1, bounds):
    """After a full Gauss-Newton step: where the true cost along ``d`` is much flatter
    than the linearised model (large residuals and curvature, e.g. a reactor's exponential
    kinetics), the model's steps are too short and the iteration creeps. The slope at 0 is
    exact in the model; with the true value at 1 a parabola gives the step ``a*``; a longer
    step (kept inside the input bounds) is taken when it lowers the true cost."""
    m0 = merit.of(y, U)
    mh = merit.of(y + 0.5 * (G @ d), U + 0.5 * d)
    m1 = merit.of(y + G @ d, U + d)
    slope = 4.0 * mh - 3.0 * m0 - m1  # exact d/da at 0 of the model (a quadratic there)
    curv = phi1 - phi0 - slope  # the true cost's parabola through 0 and 1 with that slope
    if slope >= 0.0:
        return 1.0, phi1, y1
    a_star = -slope / (2.0 * curv) if curv > 0.0 else _MAX_EXTRAPOLATION  # concave: go on
    if a_star < 1.5:
        return 1.0, phi1, y1
    lbx, ubx, lba, uba = bounds
    nU = U.size
    a_max = _max_step(U, d, lbx[:nU], ubx[:nU])
    if lba.size:
        a_max = min(a_max, _max_step(merit.pb.A_static @ U, merit.pb.A_static @ d, lba, uba))
    a = min(a_star, 0.999 * a_max if np.isfinite(a_max) else a_star, _MAX_EXTRAPOLATION)
    while a > 1.2:  # the longest of a, a/2, a/4, ... that improves on the full step
        phi_a, y_a = merit.at(U + a * d)
        if phi_a < phi1:
            return a, phi_a, y_a
        a *= 0.5
    return 1.0, phi1, y1


def _newton_problem(problem, merit, x, ub, U, y, G):
    """The sub-problem data that make the controller's linear EPSAC solve take a Newton
    step (exact Hessian of the true cost, made positive definite) instead of the
    Gauss-Newton one; ``None`` when it cannot be formed.

    The callback minimises ``|e - G~ V|^2_W + input_weight |V|^2`` (``W`` the row
    weights): with ``G~ = W^-1/2 Qo L'`` (``Qo`` orthonormal columns from a QR of
    ``W^1/2 G``, ``L L'`` the modified half Hessian of the tracking term) its Hessian is
    the Newton one, and ``e = W^-1/2 Qo L^-1 b`` gives the Newton gradient. Used only
    without output rows (the rows would be built on ``G~``)."""
    rows, cols = G.shape
    if rows < cols:
        return None
    hess = problem.tracking_hessian()
    useq = merit.ubv + problem.Mfull @ U
    Hu = np.asarray(hess(x, useq, merit.R, merit.n_pred), dtype=float)
    M = problem.Mfull
    Ht = 0.5 * (M.T @ Hu @ M)  # half the tracking term's Hessian in the moves
    Ht = 0.5 * (Ht + Ht.T)
    lam, V = np.linalg.eigh(Ht)
    if not np.isfinite(lam).all():
        return None
    floor = max(1e-10 * float(np.max(np.abs(lam), initial=0.0)), 1e-14)
    Hs = (V * np.maximum(lam, floor)) @ V.T
    try:
        L = np.linalg.cholesky(Hs)
    except np.linalg.LinAlgError:
        return None
    sw = np.sqrt(problem.row_weights)
    Qo, _ = np.linalg.qr(sw[:, None] * G)
    G_new = (Qo @ L.T) / sw[:, None]
    w_in = merit.w_in
    r = merit.R - y
    grad = -2.0 * G.T @ (problem.row_weights * r) + 2.0 * w_in * U  # exact gradient
    Hn = Hs + np.diag(w_in)  # the callback's Hessian (objective V'HnV + ...)
    b = Hn @ U - 0.5 * grad - w_in * U  # G~'Q e, the linear term's match
    e = (Qo @ np.linalg.solve(L, b)) / sw
    return G_new, e, y - G_new @ U, grad, Hn


def _frozen_problem(problem, merit, x, U, y, G):
    """A simplified Gauss-Newton sub-problem at ``U``: the exact gradient of the true cost
    (one reverse sweep, several times cheaper than the Jacobian) with the Hessian
    ``G'QG + input_weight I`` of the last exact Jacobian ``G``. Its solution is a descent
    direction, and its fixed points are the stationary points of the true cost, so the
    convergence test keeps its meaning; ``None`` where the output penalty acts (its
    gradient is not in the sweep) or ``G'QG`` is singular."""
    if merit.penalised and np.any(merit.slack(y) > 0.0):
        return None
    grad_fun = problem.tracking_gradient()
    useq = merit.ubv + problem.moves(U)
    gT = grad_fun(x, useq, merit.R, merit.n_pred)[0]
    if not np.isfinite(gT).all():
        return None
    c = -0.5 * (gT if problem.fast()[2] else problem.Mfull.T @ gT)  # G_true' W r (exact)
    try:
        Hgn, fac = problem.frozen_hessian(G)
    except np.linalg.LinAlgError:
        return None
    sol, info = scipy.linalg.lapack.dpotrs(fac, c, lower=0)
    if info != 0 or not np.isfinite(sol).all():
        return None
    delta = G @ sol  # G' W delta = c
    grad = -2.0 * c + 2.0 * merit.w_in * U
    Hn = Hgn + np.diag(merit.w_in)
    return G, G @ U + delta, y - G @ U, grad, Hn


def solve(
    problem: NepsacProblem,
    x: np.ndarray,
    ub: np.ndarray,
    R: np.ndarray,
    n_pred: np.ndarray,
    *,
    solve_linearised: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], LinearisedStep],
    ylo: np.ndarray | None = None,
    yhi: np.ndarray | None = None,
    warm_start: np.ndarray | None = None,
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> MoveSolution:
    """The NEPSAC iteration (module docstring) about the base ``ub`` (N2, nu).

    Parameters
    ----------
    problem, x, ub, R, n_pred :
        structure, model state, base sequence, reference and disturbance prediction.
    solve_linearised :
        the controller's linear EPSAC solve (module docstring).
    ylo, yhi :
        the step's stacked output bounds (for the output penalty of the line search).
    warm_start :
        the previous step's optimal sequence (N2, nu), shifted here by one sample and used
        as the first iterate when the move basis represents it and it lowers the cost.
    bounds :
        the controller's ``(lbx, ubx, lba, uba)`` of the moves about ``ub`` (the input and
        rate bounds): with them a full step may be extended inside the bounds.

    Raises
    ------
    SolverError
        for a non-finite model prediction, and for a step that did not converge when
        ``on_not_converged="raise"``.
    """
    merit = _Merit(problem, x, ub, R, n_pred, ylo, yhi)
    nU = problem.nU
    U_t = np.zeros(nU)
    phi, ybase_first = merit.at(U_t)
    G_t: np.ndarray | None = None
    if not np.isfinite(phi):
        base_response(problem, x, ub, where="at the base sequence")  # raises, naming it
    y_t = ybase_first
    warm = _warm_start(problem, merit, warm_start, phi, bounds)
    if warm is not None:
        U_t, phi, y_t = warm
    infeasible = not _within(problem, U_t, bounds)
    iters = qp_iters = 0
    last_change = np.inf
    converged = False
    reason = ""
    status, text = SolveStatus.UNCONSTRAINED, "least squares"
    G_prev: np.ndarray | None = None  # the last exact Jacobian, while its steps are good
    while iters < problem.max_iter:
        iters += 1
        frozen = None
        newton_turn = iters > _NEWTON_AFTER and problem.output_rows is None
        if G_t is None and G_prev is not None and not newton_turn:
            frozen = _frozen_problem(problem, merit, x, U_t, y_t, G_prev)
        if G_t is None and frozen is None:
            G_prev = None
            ym, G_t = base_response(
                problem,
                x,
                ub + (problem.Mfull @ U_t).reshape(problem.nu, problem.N2).T,
                where=f"in NEPSAC iteration {iters}",
            )
            y_t = ym + n_pred
        newton = None
        if frozen is None and newton_turn:
            assert G_t is not None
            newton = _newton_problem(problem, merit, x, ub, U_t, y_t, G_t)
        if frozen is not None:
            lin = solve_linearised(ub, *frozen[:3])
        elif newton is None:
            assert G_t is not None
            GU = G_t @ U_t
            lin = solve_linearised(ub, G_t, R - y_t + GU, y_t - GU)
        else:
            lin = solve_linearised(ub, *newton[:3])
        qp_iters += lin.qp_iterations
        status, text = lin.status, lin.status_text
        if not status.ok:
            break
        d = lin.U - U_t
        last_change = float(np.max(np.abs(d), initial=0.0))
        if last_change <= problem.tol:
            U_t = lin.U
            phi, y_t = merit.at(U_t)
            converged = True
            break
        if infeasible:
            # the start breaks this step's input or rate bounds (they changed: per-step
            # bounds, retune): the sub-problem's point is feasible, take it whole
            U_t = lin.U
            phi, y_t = merit.at(U_t)
            infeasible = False
            G_t = G_prev = None
            continue
        # decrease predicted by the linearised (or Newton) model at the full step
        if frozen is not None:
            grad, Hn = frozen[3], frozen[4]
            pred = -float(grad @ d + d @ (Hn @ d))
        elif newton is None:
            assert G_t is not None
            pred = phi - merit.of(y_t + G_t @ d, lin.U)
        else:
            grad, Hn = newton[3], newton[4]
            pred = -float(grad @ d + d @ (Hn @ d))
        if pred <= 1e-13 * abs(phi) or (pred <= 1e-3 * abs(phi) and pred <= merit.noise(y_t, U_t)):
            # the model sees no decrease along d that the cost can resolve (below 1e-13 of
            # the cost, or below the rounding error of evaluating it): stationary to
            # round-off along a direction the cost barely depends on
            converged = True
            break
        a = 1.0
        for _ in range(_MAX_HALVINGS):
            phi_a, y_a = merit.at(U_t + a * d)
            if phi_a <= phi - _ARMIJO * a * pred:
                break
            a *= 0.5
        else:
            if frozen is not None:  # the frozen model was too far off: linearise here
                G_prev = None
                continue
            reason = "the line search found no decrease"
            break
        if a == 1.0 and bounds is not None and newton is None and frozen is None:
            assert G_t is not None
            a, phi_a, y_a = _extrapolate(merit, G_t, y_t, U_t, d, phi, phi_a, y_a, bounds)
        if frozen is None:
            # a full Gauss-Newton step: its Jacobian serves the next iteration's (cheaper)
            # simplified step; a shorter, extended or Newton step: linearise again
            G_prev = G_t if (a == 1.0 and newton is None) else None
        elif a != 1.0:
            G_prev = None
        U_t = U_t + a * d
        phi, y_t = phi_a, y_a
        G_t = None
    if status.ok and not converged:
        if not reason:
            reason = f"the iteration limit nepsac_max_iter={problem.max_iter} was reached"
        text = (
            f"NEPSAC did not converge in {iters} iterations ({reason}; last change "
            f"max|dU| = {last_change:.3g} > tol {problem.tol:.3g})"
        )
        status = SolveStatus.NOT_CONVERGED
        if problem.on_not_converged == "raise":
            raise SolverError(
                text + "; on_not_converged='warn' or 'accept' applies the last iterate",
                solver="nepsac",
                status="not converged",
            )
        if problem.on_not_converged == "warn":
            warnings.warn(text, NotConvergedWarning, stacklevel=4)
    if converged:
        text = (
            f"{text}; NEPSAC converged in {iters} iteration{'s' if iters > 1 else ''} "
            f"(max|dU| = {last_change:.3g})"
        )
    useq = ub + (problem.Mfull @ U_t).reshape(problem.nu, problem.N2).T
    slack = merit.slack(y_t) if problem.n_slack else np.zeros(0)
    return MoveSolution(
        U_t,
        useq,
        ybase_first,
        y_t,
        status,
        text,
        iters,
        qp_iters,
        slack,
        phi,
        last_change=last_change if np.isfinite(last_change) else 0.0,
    )


class IpoptNepsac:
    """The whole nonlinear problem of one step solved by IPOPT (built on first use).

    The NLP is built on the model's values only: IPOPT's gradient, constraint Jacobian
    and exact Hessian of the Lagrangian come from CasADi's algorithmic differentiation of
    that graph (expanded to SX where the model allows it), not from a prediction function
    that also builds ``dY/du``. With the model's discrete map available
    (``NepsacProblem.model``) it is multiple shooting: the predicted states are unknowns
    tied by ``x(k+1) = F(x(k), u(k))`` (sparse derivatives, well conditioned for unstable
    models); otherwise single shooting in the moves. Each step starts from the previous
    solution shifted by one sample (when the move basis represents it) or from the
    previous point, with the states rolled out from that input.
    """

    def __init__(self, problem: NepsacProblem) -> None:
        self.problem = problem
        self._nlp: Any = None
        self._rollout: Any = None
        self._multiple = problem.model is not None

    def solve(
        self,
        x: np.ndarray,
        ub: np.ndarray,
        R: np.ndarray,
        n_pred: np.ndarray,
        ylo: np.ndarray,
        yhi: np.ndarray,
        *,
        bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        z0: np.ndarray,
        warm_start: np.ndarray | None = None,
    ) -> IpoptSolution:
        """``bounds``: the controller's ``(lbx, ubx, lba, uba)`` of the moves for ``ub``;
        ``z0``: the previous point (moves and slacks); ``warm_start``: the previous
        optimal sequence."""
        pb = self.problem
        if self._nlp is None:
            self._nlp = self._build_nlp()
        nlp = self._nlp
        lbx, ubx, lba_s, uba_s = bounds
        nU, nz = pb.nU, pb.nU + pb.n_slack
        n_out = pb.rows.size if pb.output_rows is not None else 0
        if pb.output_rows is not None:
            if pb.output_rows == "hard":
                lbg = np.concatenate([lba_s, ylo - n_pred])
                ubg = np.concatenate([uba_s, yhi - n_pred])
            else:
                inf = np.full(n_out, np.inf)
                lbg = np.concatenate([lba_s, ylo - n_pred, -inf])
                ubg = np.concatenate([uba_s, inf, yhi - n_pred])
        else:
            lbg, ubg = lba_s, uba_s
        z_init = np.zeros(nz)
        z0 = np.asarray(z0, dtype=float).ravel()
        z_init[: min(nz, z0.size)] = z0[:nz]
        if warm_start is not None:
            shifted = np.vstack([warm_start[1:], warm_start[-1:]])
            target = shifted.T.reshape(-1) - ub.T.reshape(-1)
            U0 = pb.projector() @ target
            if np.max(np.abs(pb.Mfull @ U0 - target), initial=0.0) <= 1e-9 * (
                1.0 + float(np.max(np.abs(target), initial=0.0))
            ):
                z_init[:nU] = U0
        z_init[:nU] = np.clip(z_init[:nU], lbx[:nU], ubx[:nU])
        lbx_full, ubx_full = lbx, ubx
        if self._multiple:
            nxN = x.size * pb.N2
            useq0 = ub.T.reshape(-1) + pb.Mfull @ z_init[:nU]
            Xr = np.asarray(self._rollout(x, useq0), dtype=float).T.reshape(-1)
            if not np.isfinite(Xr).all():
                Xr = np.tile(x, pb.N2)
            z_init = np.concatenate([z_init, Xr])
            lbx_full = np.concatenate([lbx, np.full(nxN, -np.inf)])
            ubx_full = np.concatenate([ubx, np.full(nxN, np.inf)])
            lbg = np.concatenate([np.zeros(nxN), lbg])
            ubg = np.concatenate([np.zeros(nxN), ubg])
        p = np.concatenate([x, ub.T.reshape(-1), R, n_pred])
        sol = nlp(
            x0=z_init,
            p=p,
            lbx=np.clip(lbx_full, -INF, INF),
            ubx=np.clip(ubx_full, -INF, INF),
            lbg=np.clip(lbg, -INF, INF),
            ubg=np.clip(ubg, -INF, INF),
        )
        stats = nlp.stats()
        z = np.asarray(sol["x"], dtype=float).ravel()[:nz]
        text = str(stats.get("return_status", ""))
        if stats.get("success", False):
            status = SolveStatus.OPTIMAL
        elif "Infeasible" in text:
            status = SolveStatus.INFEASIBLE
        elif "Maximum_Iterations" in text:
            status = SolveStatus.MAX_ITERATIONS
        else:
            status = SolveStatus.FAILED
        data = {"nlp_p": p, "lbg": lbg, "ubg": ubg, "lbx": lbx_full, "ubx": ubx_full}
        U = z[:nU]
        slack = z[nU:]
        useq = ub + (pb.Mfull @ U).reshape(pb.nu, pb.N2).T
        ybase_model, G0 = base_response(pb, x, ub, where="at the base sequence (IPOPT)")
        ybase = ybase_model + n_pred
        ypred = _values(pb, x, useq.T.reshape(-1)) + n_pred
        cost = float(np.asarray(sol["f"]).ravel()[0])
        moves = MoveSolution(
            U, useq, ybase, ypred, status, text, 1, int(stats.get("iter_count", -1)), slack, cost
        )
        return IpoptSolution(moves, z, G0, data)

    def _outputs(self, sym: Any, x0: Any, useq: Any, g_dyn: list[Any], z_states: Any) -> Any:
        """The stacked outputs ``Y`` (ny*N2, output-major) as an expression of the
        unknowns; appends the shooting constraints to ``g_dyn`` (multiple shooting)."""
        pb = self.problem
        if not self._multiple:
            _, vals = pb.functions()
            return vals(x0, useq)
        model = pb.model
        nx, N = model.nx, pb.N2
        Umat = ca.reshape(useq, N, pb.nu).T  # (nu, N): column j is u(t+j)
        X = ca.reshape(z_states, nx, N)  # column k is x(t+k+1)
        Xprev = ca.horzcat(x0, X[:, : N - 1]) if N > 1 else x0
        Fmap = _expanded(model.F).map(N)
        g_dyn.append(ca.reshape(Fmap(Xprev, Umat) - X, nx * N, 1))
        U_next = ca.horzcat(Umat[:, 1:], Umat[:, N - 1]) if N > 1 else Umat
        Ymat = _expanded(model.h).map(N)(X, U_next)  # (ny, N)
        return ca.reshape(Ymat.T, pb.ny * N, 1)

    def _build_nlp(self) -> Any:
        pb = self.problem
        nU = pb.nU
        nz = nU + pb.n_slack
        n_lin = pb.A_static.shape[0]
        nx = pb.pred_fun.size1_in(0)
        _, vals = pb.functions()
        sym: Any = ca.SX if vals.is_a("SXFunction") else ca.MX
        if self._multiple:
            try:
                _expanded(pb.model.F).is_a("SXFunction") or (_ for _ in ()).throw(RuntimeError)
            except RuntimeError:
                sym = ca.MX
        n_states = nx * pb.N2 if self._multiple else 0
        w = sym.sym("w", nz + n_states)
        z = w[:nz]
        x0 = sym.sym("x0", nx)
        ubv = sym.sym("ub", pb.nu * pb.N2)
        R = sym.sym("R", pb.rows.size)
        npred = sym.sym("n", pb.rows.size)
        useq = ubv + ca.DM(pb.Mfull) @ z[:nU]
        g_rows: list[Any] = []
        Y = self._outputs(sym, x0, useq, g_rows, w[nz:])
        if self._multiple:
            xs, us = ca.MX.sym("x0", nx), ca.MX.sym("u", pb.nu * pb.N2)
            Xr = pb.model.F.mapaccum("roll", pb.N2)(xs, ca.reshape(us, pb.N2, pb.nu).T)
            self._rollout = ca.Function("rollout", [xs, us], [Xr])
        Y = Y[pb.rows.tolist()]
        err = R - (Y + npred)
        sqrt_w = np.sqrt(pb.row_weights)
        w_in = np.broadcast_to(np.asarray(pb.input_weight, dtype=float), nU)
        J = ca.sumsqr(ca.DM(sqrt_w) * err) + ca.dot(ca.DM(w_in) * z[:nU], z[:nU])
        if n_lin:
            g_rows.append(ca.DM(np.hstack([pb.A_static, np.zeros((n_lin, pb.n_slack))])) @ z)
        if pb.output_rows is not None:
            if pb.output_rows == "hard":
                g_rows.append(Y)
            else:
                S = np.zeros((pb.rows.size, pb.n_slack))
                S[np.arange(pb.rows.size), np.repeat(np.arange(pb.ny), pb.n_rows)] = 1.0
                s = ca.DM(S) @ z[nU:]
                J = (
                    J
                    + pb.slack_weight[0] * ca.sumsqr(z[nU:])
                    + pb.slack_weight[1] * ca.sum1(z[nU:])
                )
                g_rows += [Y + s, Y - s]
        g = ca.vertcat(*g_rows) if g_rows else sym(0, 1)
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 200,
        }
        opts.update(pb.solver_options)
        return ca.nlpsol(
            "nepsac", "ipopt", {"x": w, "p": ca.vertcat(x0, ubv, R, npred), "f": J, "g": g}, opts
        )
