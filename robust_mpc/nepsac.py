"""NEPSAC: EPSAC for nonlinear models (the iteration about the base sequence) and IPOPT.

The controller (:class:`~robust_mpc.Epsac`) hands this module what it needs through a
small, explicit interface:

* :class:`NepsacProblem`, the structure of the problem, fixed at construction (prediction
  function, stacked rows, move basis, weights, static input rows, output-row kind);
* per step the model state ``x``, the base sequence ``ub``, the reference ``R`` and the
  disturbance prediction ``n_pred``;
* for the NEPSAC iteration, a callback ``solve_linearised(ub_k, G_k, e, ybase)`` that
  solves the linear EPSAC sub-problem about ``ub_k`` (least squares or the constrained QP
  of the controller, with ``G_k`` the Jacobian-based ``G``) and returns a
  :class:`LinearisedStep`.

:func:`solve` returns a :class:`~robust_mpc._solution.MoveSolution`;
:class:`IpoptNepsac` solves the whole nonlinear problem with IPOPT instead.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ._solution import MoveSolution
from .qp import INF, SolveStatus

__all__ = [
    "NepsacProblem",
    "LinearisedStep",
    "IpoptSolution",
    "IpoptNepsac",
    "base_response",
    "solve",
]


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
    input_weight : weight of ``|U|^2``.
    slack_weight : (quadratic, linear) slack weights.
    n_slack : number of slack variables (``ny`` with soft output rows, else 0).
    A_static : (n_lin, nu*Nu) input/rate rows that are not plain variable bounds.
    output_rows : ``None`` (no output rows), ``"hard"`` or ``"soft"``.
    tol, max_iter : NEPSAC stops when ``max |U| <= tol`` or after ``max_iter`` iterations.
    solver_options : extra IPOPT/CasADi options.
    """

    pred_fun: Any
    rows: np.ndarray
    Mfull: np.ndarray
    nu: int
    ny: int
    N2: int
    n_rows: int
    row_weights: np.ndarray
    input_weight: float
    slack_weight: tuple[float, float]
    n_slack: int
    A_static: np.ndarray
    output_rows: str | None
    tol: float
    max_iter: int
    solver_options: dict[str, Any]

    @property
    def nU(self) -> int:
        return int(self.Mfull.shape[1])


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


def base_response(
    problem: NepsacProblem, x: np.ndarray, ub: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Model free response under ``ub`` (rows N1..N2, output-major) and ``G`` about it."""
    Y, J = problem.pred_fun(x, ub.T.reshape(-1))
    Y = np.asarray(Y, dtype=float).ravel()[problem.rows]
    J = np.asarray(J, dtype=float)[problem.rows]
    return Y, J @ problem.Mfull


def _cost(problem: NepsacProblem, R, ypred, U, slack) -> float:
    err = R - ypred
    cost = float(err @ (problem.row_weights * err))
    if problem.input_weight:
        cost += problem.input_weight * float(U @ U)
    if slack.size:
        cost += float(
            problem.slack_weight[0] * (slack @ slack) + problem.slack_weight[1] * slack.sum()
        )
    return cost


def solve(
    problem: NepsacProblem,
    x: np.ndarray,
    ub: np.ndarray,
    R: np.ndarray,
    n_pred: np.ndarray,
    *,
    solve_linearised: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], LinearisedStep],
) -> MoveSolution:
    """The NEPSAC iteration: linearise about ``ub_k``, solve, update ``ub_k``, repeat."""
    iters = 0
    qp_iters = 0
    U_total = np.zeros(problem.nU)
    status, text = SolveStatus.UNCONSTRAINED, "least squares"
    slack = np.zeros(problem.n_slack)
    ub_k = ub
    ybase_first = None
    while True:
        iters += 1
        ymodel, Gk = base_response(problem, x, ub_k)
        ybase = ymodel + n_pred
        if ybase_first is None:
            ybase_first = ybase
        e = R - ybase
        lin = solve_linearised(ub_k, Gk, e, ybase)
        qp_iters += lin.qp_iterations
        status, text = lin.status, lin.status_text
        U = lin.U
        slack = lin.slack
        if not status.ok:
            break
        U_total = U_total + U
        ub_k = ub_k + (problem.Mfull @ U).reshape(problem.nu, problem.N2).T
        if np.max(np.abs(U)) <= problem.tol or iters >= problem.max_iter:
            break
    useq = ub_k  # u_base + M U_total
    ypred = base_response(problem, x, useq)[0] + n_pred  # nonlinear prediction of useq
    cost = _cost(problem, R, ypred, U_total, slack)
    return MoveSolution(
        U_total, useq, ybase_first, ypred, status, text, iters, qp_iters, slack, cost
    )


class IpoptNepsac:
    """The whole nonlinear problem of one step solved by IPOPT (built on first use)."""

    def __init__(self, problem: NepsacProblem) -> None:
        self.problem = problem
        self._nlp: Any = None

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
    ) -> IpoptSolution:
        """``bounds``: the controller's ``(lbx, ubx, lba, uba)`` of the moves for ``ub``;
        ``z0``: the initial point (the previous solution)."""
        pb = self.problem
        if self._nlp is None:
            self._nlp = self._build_nlp()
        nlp = self._nlp
        lbx, ubx, lba_s, uba_s = bounds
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
        p = np.concatenate([x, ub.T.reshape(-1), R, n_pred])
        sol = nlp(
            x0=z0,
            p=p,
            lbx=np.clip(lbx, -INF, INF),
            ubx=np.clip(ubx, -INF, INF),
            lbg=np.clip(lbg, -INF, INF),
            ubg=np.clip(ubg, -INF, INF),
        )
        stats = nlp.stats()
        z = np.asarray(sol["x"], dtype=float).ravel()
        text = str(stats.get("return_status", ""))
        if stats.get("success", False):
            status = SolveStatus.OPTIMAL
        elif "Infeasible" in text:
            status = SolveStatus.INFEASIBLE
        elif "Maximum_Iterations" in text:
            status = SolveStatus.MAX_ITERATIONS
        else:
            status = SolveStatus.FAILED
        data = {"nlp_p": p, "lbg": lbg, "ubg": ubg, "lbx": lbx, "ubx": ubx}
        nU = pb.nU
        U = z[:nU]
        slack = z[nU:]
        useq = ub + (pb.Mfull @ U).reshape(pb.nu, pb.N2).T
        ybase_model, G0 = base_response(pb, x, ub)
        ybase = ybase_model + n_pred
        ypred = base_response(pb, x, useq)[0] + n_pred
        cost = float(np.asarray(sol["f"]).ravel()[0])
        moves = MoveSolution(
            U, useq, ybase, ypred, status, text, 1, int(stats.get("iter_count", -1)), slack, cost
        )
        return IpoptSolution(moves, z, G0, data)

    def _build_nlp(self) -> Any:
        pb = self.problem
        nU = pb.nU
        nz = nU + pb.n_slack
        n_lin = pb.A_static.shape[0]
        nx = pb.pred_fun.size1_in(0)
        z = ca.MX.sym("z", nz)
        x0 = ca.MX.sym("x0", nx)
        ubv = ca.MX.sym("ub", pb.nu * pb.N2)
        R = ca.MX.sym("R", pb.rows.size)
        npred = ca.MX.sym("n", pb.rows.size)
        useq = ubv + ca.DM(pb.Mfull) @ z[:nU]
        Y, _ = pb.pred_fun(x0, useq)
        Y = Y[pb.rows.tolist()]
        err = R - (Y + npred)
        sqrt_w = np.sqrt(pb.row_weights)
        J = ca.sumsqr(ca.DM(sqrt_w) * err) + pb.input_weight * ca.sumsqr(z[:nU])
        g_rows = (
            [ca.DM(np.hstack([pb.A_static, np.zeros((n_lin, pb.n_slack))])) @ z] if n_lin else []
        )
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
        g = ca.vertcat(*g_rows) if g_rows else ca.MX(0, 1)
        opts: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-10,
            "ipopt.max_iter": 200,
        }
        opts.update(pb.solver_options)
        return ca.nlpsol(
            "nepsac", "ipopt", {"x": z, "p": ca.vertcat(x0, ubv, R, npred), "f": J, "g": g}, opts
        )
