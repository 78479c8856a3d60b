"""The constrained QP of one EPSAC step (:class:`StepQp`).

``min 0.5 z'Hz + g'z`` over ``z = [U, output slacks, input slacks]`` with the input and
rate rows of :class:`~robust_mpc.input_rows.InputRows`, the output rows over the horizon
(hard, or soft with one slack per output) and variable bounds; solved by the back-end
through :class:`~robust_mpc.screened_qp.ScreenedQp` (a working set of output rows), after
the exact unconstrained-first shortcut. ``on_infeasible="soften"`` re-solves with a soft
twin. The last QP is kept for inspection (:meth:`StepQp.last_qp`) and error reports, and
:meth:`StepQp.build_qp` / :meth:`StepQp.parametric_qp` give it as data. A part of
:class:`~robust_mpc.Epsac` (see :mod:`robust_mpc._epsac_state`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ._epsac_state import EpsacState
from .exceptions import ProblemDefinitionError
from .qp import QpSolution, SolveStatus
from .screened_qp import ROW_TOL as _ROW_TOL
from .screened_qp import ScreenedQp

if TYPE_CHECKING:
    from .condensed_qp import CondensedQp, ParametricQp
    from .controllers import Epsac

__all__ = ["StepQp"]


class StepQp(EpsacState):
    """The QP of a step (module docstring)."""

    def _input_bounds(
        self, ub: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Variable bounds and static-row bounds for this step's base sequence."""
        return self._inrows.bounds(ub, self._u_prev, self._nz, self._step_limits)

    def _output_rows(self, ybase: np.ndarray, ylo: np.ndarray, yhi: np.ndarray):
        """Candidate rows (A, lba, uba) of the output constraints over the horizon (nominal G);
        no rows when the controller has no output constraints in its QP."""
        if not self._has_out_rows:
            return np.zeros((0, self._nz)), np.zeros(0), np.zeros(0)
        G = cast(np.ndarray, self._G)  # set: the QP exists after the first G
        nrow = G.shape[0]
        key = (id(G), self.output_constraints)
        if self._Ac_cache is None or self._Ac_cache[0] != key:
            if self.output_constraints == "hard":
                A = np.zeros((nrow, self._nz))
                A[:, : self.nU] = G
            else:
                S = np.zeros((nrow, self._n_slack))
                S[np.arange(nrow), np.repeat(np.arange(self.ny), self.n_rows)] = 1.0
                A = np.vstack([np.hstack([G, S]), np.hstack([G, -S])])
                if self._n_in_slack:
                    A = np.hstack([A, np.zeros((2 * nrow, self._n_in_slack))])
            self._Ac_cache = (key, A)
        A = self._Ac_cache[1]
        if self.output_constraints == "hard":
            return A, ylo - ybase, yhi - ybase
        inf = np.full(nrow, np.inf)
        return A, np.concatenate([ylo - ybase, -inf]), np.concatenate([inf, yhi - ybase])

    def _qp_gradient(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        H = self._Hqp
        if H is None or H.shape[0] != self._nz:
            H = np.zeros((self._nz, self._nz))
            H[: self.nU, : self.nU] = 2.0 * self._cost.hessian
            n_out = self.nU + self._n_slack
            if self._n_slack:
                H[self.nU : n_out, self.nU : n_out] = (
                    2.0 * self.slack_weight[0] * np.eye(self._n_slack)
                )
            if self._n_in_slack:
                H[n_out:, n_out:] = 2.0 * self.input_slack_weight[0] * np.eye(self._n_in_slack)
            st = self.__dict__  # past the write guard (NEPSAC: every iteration)
            st["_Hqp"] = H
            st["_GcTw"] = -2.0 * self._cost.GtW
        g = np.empty(self._nz)
        g[: self.nU] = self._GcTw @ e
        if self._n_slack:
            g[self.nU : self.nU + self._n_slack] = self.slack_weight[1]
        if self._n_in_slack:
            g[self.nU + self._n_slack :] = self.input_slack_weight[1]
        return H, g

    def _static_rows(self) -> np.ndarray:
        """The input/rate rows that are not plain variable bounds, padded with the slack
        columns (constant: built once per controller and slack count)."""
        if self._A_s is None or self._A_s.shape[1] != self._nz:
            self._A_s = self._inrows.static_rows(self._nz, self._n_slack)
        return self._A_s

    def _solve_qp(self, ub, e, ybase, ylo, yhi) -> QpSolution:
        lbx, ubx, lba_s, uba_s = self._input_bounds(ub)
        # what it takes to rebuild the full numeric problem, for error reports, KKT checks
        # and users' inspection (built only when asked for, see _qp_data)
        st = self.__dict__  # hot path: past the write guard (see __setattr__)
        st["_last_parts"] = (self, e, ybase, ylo, yhi, lba_s, uba_s, lbx, ubx)
        st["_last_qp"] = None
        n_lin = self._inrows.n_lin
        if self._inrows.samples.size and (
            (lbx > ubx + 1e-12).any() or (n_lin and (lba_s > uba_s + 1e-12).any())
        ):
            return QpSolution(
                np.zeros(self._nz),
                np.nan,
                np.zeros(0),
                np.zeros(0),
                SolveStatus.INFEASIBLE,
                "input/rate bounds cannot hold together with the base sequence",
                0,
                0.0,
            )
        # The unconstrained optimum (the least-squares gain) is the QP's solution when it
        # satisfies every bound and row: zero multipliers, slacks at their bound 0 (their
        # linear weight is positive). Exact, and it skips the back-end in the many steps
        # where no constraint is active. Tried only when no output row was active at the
        # previous step (otherwise it almost never holds and the check would only cost
        # time); the result is the same either way.
        if self.unconstrained_first and self._qps.work.size == 0:
            U0 = self._K @ e
            if self._satisfies(U0, lbx, ubx, lba_s, uba_s, ybase, ylo, yhi):
                z = np.zeros(self._nz)
                z[: self.nU] = U0
                st["_z_prev"] = z
                st["_GU"] = (z, self._GU_checked)  # G U0 of the check, for the prediction
                # 0.5 z'Hz + g'z at the unconstrained minimiser (H z = -g, H = 2 hessian):
                # 0.5 g'U0 = -U0' hessian U0 (slacks at 0)
                return QpSolution(
                    z,
                    -float(U0 @ (self._cost.hessian @ U0)),
                    np.zeros(n_lin + self._n_out_rows),
                    np.zeros(self._nz),
                    SolveStatus.OPTIMAL,
                    "unconstrained optimum satisfies every constraint",
                    0,
                    0.0,
                )
        H, g = self._qp_gradient(e)
        A_s = self._static_rows()
        A_c, lba_c, uba_c = self._output_rows(ybase, ylo, yhi)
        m_c = A_c.shape[0]
        capacity = min(m_c, max(3 * self._nz, 24))
        if self.screening and m_c > capacity:
            sol = self._qps.solve_screened(
                H,
                g,
                A_s,
                lba_s,
                uba_s,
                A_c,
                lba_c,
                uba_c,
                lbx,
                ubx,
                capacity,
                x0=self._z_prev,
                full_data=self._qp_data,
            )
        else:
            data = self._qp_data()
            qp = self._qps.get(A_s.shape[0] + m_c, full=True)
            sol = qp.solve(g, data["lba"], data["uba"], lbx, ubx, H=H, A=data["A"], x0=self._z_prev)
            sol = self._qps.checked(sol, data)
        if sol.status.ok:
            st["_z_prev"] = sol.x.copy()
        if (
            sol.status is SolveStatus.INFEASIBLE
            and self.on_infeasible == "soften"
            and self.output_constraints == "hard"
            and self._has_out_rows
        ):
            sol = self._soft_twin()._solve_qp_from(self, ub, e, ybase, ylo, yhi)
        return sol

    def _satisfies(self, U, lbx, ubx, lba_s, uba_s, ybase, ylo, yhi) -> bool:
        tol = _ROW_TOL
        ir = self._inrows
        if ir.bt_targets.size:
            nU = self.nU
            if max((lbx[:nU] - U).max(), (U - ubx[:nU]).max()) > tol:
                return False
        if ir.n_lin:
            AU = ir.A_lin @ U
            if max((lba_s - AU).max(), (AU - uba_s).max()) > tol:
                return False
        if self._has_out_rows:
            GU = cast(np.ndarray, self._G) @ U
            self.__dict__["_GU_checked"] = GU
            y = ybase + GU
            if max((ylo - y).max(), (y - yhi).max()) > tol:
                return False
        else:
            self.__dict__["_GU_checked"] = None
        return True

    def _soft_twin(self) -> StepQp:
        """A soft-constrained copy of this controller's QP (used by on_infeasible='soften')."""
        if self._qp_soft is None:
            twin = object.__new__(type(self))
            twin.__dict__.update(self.__dict__)
            object.__setattr__(twin, "output_constraints", "soft")
            twin._n_slack = self.ny
            twin._nz = self.nU + self.ny + self._n_in_slack
            twin._qp_soft = None
            twin._qps = ScreenedQp(twin._nz, self.solver, self.solver_options, self._feas_tol)
            twin._Ac_cache = None
            twin._Hqp = None
            twin._z_prev = np.zeros(twin._nz)
            self._qp_soft = twin
        return self._qp_soft

    def _solve_qp_from(self, owner: StepQp, ub, e, ybase, ylo, yhi) -> QpSolution:
        self._xm, self._u_prev = owner._xm, owner._u_prev
        if self._G is not owner._G:  # NEPSAC: the owner's G of this iteration
            st = self.__dict__
            st["_G"], st["_Gc"], st["_cost"], st["_K"] = owner._G, owner._Gc, owner._cost, owner._K
            st["_Hqp"] = st["_Ac_cache"] = None
        sol = self._solve_qp(ub, e, ybase, ylo, yhi)
        owner._last_qp, owner._last_parts = self._last_qp, self._last_parts
        # the slacks stay in sol.x: the owner reports them as the step's slack
        return QpSolution(
            sol.x,
            sol.cost,
            sol.lam_a,
            sol.lam_x,
            sol.status,
            f"hard output bounds infeasible, softened: {sol.status_text}",
            sol.iterations,
            sol.solve_time,
        )

    def _qp_data(self) -> dict[str, np.ndarray]:
        if self._last_qp is None and self._last_parts is not None:
            owner, e, ybase, ylo, yhi, lba_s, uba_s, lbx, ubx = self._last_parts
            H, g = owner._qp_gradient(e)
            A_s = owner._static_rows()
            A_c, lba_c, uba_c = owner._output_rows(ybase, ylo, yhi)
            self._last_qp = {
                "H": H,
                "g": g,
                "A": np.vstack([A_s, A_c]),
                "lba": np.concatenate([lba_s, lba_c]),
                "uba": np.concatenate([uba_s, uba_c]),
                "lbx": lbx,
                "ubx": ubx,
            }
        return self._last_qp or {}

    def build_qp(self, y: Any, w: Any, **step_kwargs: Any) -> CondensedQp:
        """The condensed QP the next ``step(y, w, **step_kwargs)`` would solve, as data
        (see :func:`robust_mpc.condensed_qp.build_qp`); the state is left unchanged."""
        from .condensed_qp import build_qp

        return build_qp(cast("Epsac", self), y, w, **step_kwargs)

    def parametric_qp(self) -> ParametricQp:
        """The condensed QP with gradient and bounds affine in the step's numbers (see
        :func:`robust_mpc.condensed_qp.parametric_qp`)."""
        from .condensed_qp import parametric_qp

        return parametric_qp(cast("Epsac", self))

    def last_qp(self) -> dict[str, np.ndarray]:
        """The full numeric QP of the last constrained step (``H, g, A, lba, uba, lbx,
        ubx`` of ``min 0.5 z'Hz + g'z``; ``z = [U, slacks]``), all output rows included."""
        data = self._qp_data()
        if not data:
            raise ProblemDefinitionError("no constrained QP has been solved yet")
        return {k: np.array(val) for k, val in data.items()}
