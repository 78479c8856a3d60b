"""The back-end calls of one EPSAC step: the full QP, or row generation (:class:`ScreenedQp`).

Row generation (``screening``): the QP is solved with the input rows and a small working
set of output rows; violated output rows join the set until every row holds (exact); the
rows active at the end seed the next step's set. When the set would overflow, or the
back-end fails, the full QP is solved. Every point a back-end calls optimal is checked
against every bound and row (:meth:`ScreenedQp.checked`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .qp import DenseQp, QpSolution, SolveStatus

__all__ = ["ScreenedQp", "ROW_TOL"]

ROW_TOL = 1e-9  # an output row counts as violated (and joins the working set) above this
_ROW_TOL = ROW_TOL


class ScreenedQp:
    """The QP objects, the working set and the buffers of one controller.

    Parameters
    ----------
    nz : number of variables (moves and slacks).
    solver, options : the back-end and its extra options.
    feas_tol : the back-end's feasibility tolerance (relative to ``1 + max |z|``).
    """

    def __init__(self, nz: int, solver: str, options: dict[str, Any], feas_tol: float) -> None:
        self.nz = nz
        self.solver = solver
        self.options = options
        self.feas_tol = feas_tol
        self._qp: DenseQp | None = None
        self._qp_full: DenseQp | None = None
        self.work = np.zeros(0, dtype=int)  # the output rows of the working set
        self._scr_buf: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._rs_cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the working set."""
        self.work = np.zeros(0, dtype=int)

    def get(self, m: int, full: bool) -> DenseQp:
        attr = "_qp_full" if full else "_qp"
        qp = getattr(self, attr)
        if qp is None or qp.m != m:
            qp = DenseQp(self.nz, m, solver=self.solver, options=self.options)
            setattr(self, attr, qp)
        return qp

    def checked(self, sol: QpSolution, data: dict[str, np.ndarray]) -> QpSolution:
        """Our own primal feasibility check of a solution the back-end called optimal."""
        if sol.status is not SolveStatus.OPTIMAL:
            return sol
        viol = _violation(sol.x, data)
        if viol > self.feas_tol * (1.0 + float(np.max(np.abs(sol.x), initial=0.0))):
            return QpSolution(
                sol.x,
                sol.cost,
                sol.lam_a,
                sol.lam_x,
                SolveStatus.FAILED,
                f"{sol.status_text}; returned point violates the constraints by {viol:.3g}",
                sol.iterations,
                sol.solve_time,
            )
        return sol

    def at_bound(
        self, rows: np.ndarray, Az: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> np.ndarray:
        """The rows (of ``rows``) at one of their bounds, within the row tolerance: the
        active rows, whatever the back-end reports as multipliers (interior-point methods
        leave small non-zero ones on every row)."""
        gap = np.minimum(Az[rows] - lo[rows], hi[rows] - Az[rows])
        return rows[gap <= 10.0 * max(_ROW_TOL, 1e-2 * self.feas_tol)]

    def solve_screened(
        self,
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
        *,
        x0,
        full_data: Callable[[], dict[str, np.ndarray]],
    ) -> QpSolution:
        """Row generation: solve with a working set of output rows; add violated rows."""
        m_s = A_s.shape[0]
        qp = self.get(m_s + capacity, full=False)
        qp.set_hessian(H)
        work = self.work[self.work < A_c.shape[0]]
        if self._scr_buf is None or self._scr_buf[0].shape != (m_s + capacity, self.nz):
            self._scr_buf = (
                np.zeros((m_s + capacity, self.nz)),
                np.empty(m_s + capacity),
                np.empty(m_s + capacity),
            )
        A_small, lba, uba = self._scr_buf  # reused every step (DenseQp copies what it is given)
        A_small[:m_s] = A_s
        lba[:m_s], uba[:m_s] = lba_s, uba_s
        # row equilibration factors of the candidate rows, computed once per A_c
        if self._rs_cache is None or self._rs_cache[0] is not A_c:
            rs_c = _row_scale(A_c)
            rs_small = np.ones(m_s + capacity)
            rs_small[:m_s] = _row_scale(A_s)
            self._rs_cache = (A_c, rs_c, rs_small)
        _, rs_c, rs_small = self._rs_cache
        rs_small[m_s:] = 1.0
        total_iters, total_time = 0, 0.0
        z_start = x0
        for _ in range(8):
            k = work.size
            A_small[m_s : m_s + k] = A_c[work]
            A_small[m_s + k :] = 0.0
            lba[m_s : m_s + k], uba[m_s : m_s + k] = lba_c[work], uba_c[work]
            lba[m_s + k :], uba[m_s + k :] = -np.inf, np.inf
            rs_small[m_s : m_s + k] = rs_c[work]
            sol = qp.solve(g, lba, uba, lbx, ubx, A=A_small, x0=x0, row_scale=rs_small)
            total_iters += max(sol.iterations, 0)
            total_time += sol.solve_time
            if sol.status is SolveStatus.INFEASIBLE:
                return sol  # a subset of the rows is infeasible: so is the full problem
            if not sol.status.ok:
                break
            Az = A_c @ sol.x
            viol = np.maximum(lba_c - Az, Az - uba_c)
            viol[work] = -np.inf
            new = np.flatnonzero(viol > max(_ROW_TOL, 1e-2 * self.feas_tol))
            if new.size == 0:
                # every output row holds; the working rows and the bounds were the solver's job
                lam_a = np.zeros(m_s + A_c.shape[0])
                lam_a[:m_s] = sol.lam_a[:m_s]
                lam_a[m_s + work] = sol.lam_a[m_s : m_s + k]
                active = self.at_bound(work, Az, lba_c, uba_c)
                keep = np.zeros(A_c.shape[0] + 2, dtype=bool)
                keep[active] = keep[active + 1] = keep[active + 2] = (
                    True  # rows active-1 .. active+1
                )
                self.work = np.flatnonzero(keep[1:-1])[:capacity]
                x = sol.x
                if max((lbx - x).max(), (x - ubx).max()) > self.feas_tol * (1.0 + np.abs(x).max()):
                    return QpSolution(
                        sol.x,
                        sol.cost,
                        lam_a,
                        sol.lam_x,
                        SolveStatus.FAILED,
                        f"{sol.status_text}; returned point violates its bounds",
                        total_iters,
                        total_time,
                    )
                return QpSolution(
                    sol.x,
                    sol.cost,
                    lam_a,
                    sol.lam_x,
                    sol.status,
                    sol.status_text,
                    total_iters,
                    total_time,
                )
            order = new[np.argsort(-viol[new])]
            if work.size + new.size > capacity:
                # no room for every violated row: keep the working rows that are active,
                # fill the rest with the most violated ones (the relaxation then is not
                # monotone, but its final solution is still checked against every row)
                active_w = self.at_bound(work, Az, lba_c, uba_c)
                room = capacity - active_w.size
                if room <= 0:
                    break
                work = np.concatenate([active_w, order[:room]])
            else:
                work = np.concatenate([work, order])
            x0 = sol.x
        # overflow or failure: the full QP
        data = full_data()
        full = self.get(data["A"].shape[0], full=True)
        sol = full.solve(g, data["lba"], data["uba"], lbx, ubx, H=H, A=data["A"], x0=z_start)
        if sol.status.ok:
            rows = np.nonzero(np.abs(sol.lam_a[m_s:]) > 0)[0]
            self.work = rows[:capacity]
        return self.checked(
            QpSolution(
                sol.x,
                sol.cost,
                sol.lam_a,
                sol.lam_x,
                sol.status,
                sol.status_text,
                total_iters + max(sol.iterations, 0),
                total_time + sol.solve_time,
            ),
            data,
        )


def _row_scale(A: np.ndarray) -> np.ndarray:
    """1 / max |A_i| per row (1 for zero rows), as DenseQp computes it."""
    peak = np.abs(A).max(axis=1) if A.size else np.zeros(A.shape[0])
    return np.where(peak > 0.0, 1.0 / np.where(peak > 0.0, peak, 1.0), 1.0)


def _violation(x: np.ndarray, data: dict[str, np.ndarray]) -> float:
    viol = 0.0
    if data["A"].shape[0]:
        Az = data["A"] @ x
        viol = max(viol, float(np.max(np.maximum(data["lba"] - Az, Az - data["uba"]), initial=0.0)))
    viol = max(viol, float(np.max(np.maximum(data["lbx"] - x, x - data["ubx"]), initial=0.0)))
    return viol
