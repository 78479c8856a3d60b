"""Dense QP back-ends through CasADi ``conic``, built once, called per step with numbers.

The problem solved is::

    minimise    0.5 z' H z + g' z
    subject to  lbx <= z <= ubx,   lba <= A z <= uba

A :class:`DenseQp` builds one CasADi ``conic`` for fixed sizes (``n`` variables, ``m`` rows),
wraps it in a CasADi ``Function`` taking one packed numeric vector and calls it through a
CasADi function buffer, so that a control step only copies numbers (no symbolic work, no
per-call argument conversion). The back-ends are registered by name in :data:`BACKENDS`.
"""

from __future__ import annotations

import contextlib
import enum
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .exceptions import SolverNotAvailableError

__all__ = ["SolveStatus", "Backend", "BACKENDS", "available_backends", "DenseQp", "QpSolution"]

#: CasADi treats bounds beyond this as infinite; we pass it instead of inf
INF = 1e20


class SolveStatus(enum.Enum):
    """Outcome of one controller step."""

    OPTIMAL = "optimal"
    """the QP/NLP was solved (and passed our own feasibility check)"""
    UNCONSTRAINED = "unconstrained"
    """closed-form least-squares solution (no constraint in the problem, or clipping mode)"""
    INFEASIBLE = "infeasible"
    """the hard constraints admit no solution"""
    MAX_ITERATIONS = "max_iterations"
    """the back-end stopped at its iteration limit"""
    FAILED = "failed"
    """any other back-end failure, or a returned point that violates the constraints"""
    NOT_CONVERGED = "not_converged"
    """NEPSAC stopped before its convergence test held; the last iterate (feasible, not
    worse than the base) is applied, see ``on_not_converged``"""

    @property
    def ok(self) -> bool:
        return self in (SolveStatus.OPTIMAL, SolveStatus.UNCONSTRAINED, SolveStatus.NOT_CONVERGED)


@dataclass(frozen=True)
class Backend:
    """A CasADi conic plugin with the options that make it quiet and accurate."""

    name: str
    plugin: str
    options: dict[str, Any]
    install_hint: str = "it ships with the casadi wheel from PyPI"
    #: a returned point may violate a bound or row by this much (times 1 + max|z|);
    #: first-order methods (OSQP, ProxQP) stop at their eps, active-set/IPM near round-off
    feasibility_tol: float = 1e-7

    def available(self) -> bool:
        try:
            return bool(ca.has_conic(self.plugin))
        except Exception:
            return False


BACKENDS: dict[str, Backend] = {
    b.name: b
    for b in (
        Backend("qpoases", "qpoases", {"printLevel": "none"}),
        Backend(
            "osqp",
            "osqp",
            {
                "osqp": {
                    "verbose": False,
                    "eps_abs": 1e-7,
                    "eps_rel": 1e-7,
                    "polish": True,
                    "max_iter": 20000,
                }
            },
            feasibility_tol=1e-5,
        ),
        Backend("daqp", "daqp", {}),
        Backend(
            "proxqp",
            "proxqp",
            {"proxqp": {"eps_abs": 1e-9, "max_iter": 10000}},
            feasibility_tol=1e-5,
        ),
        Backend(
            "hpipm",
            "hpipm",
            {
                "hpipm": {
                    "res_g_max": 1e-10,
                    "res_b_max": 1e-10,
                    "res_d_max": 1e-10,
                    "res_m_max": 1e-9,
                    "iter_max": 300,
                    "mode": "robust",
                },
                "inf": 1e6,
            },
        ),
        Backend(
            "qrqp",
            "qrqp",
            {"print_iter": False, "print_header": False, "print_info": False, "max_iter": 1000},
        ),
        # HiGHS has been seen to hang on the screened walking QP: a time limit makes it fail instead
        Backend("highs", "highs", {"highs": {"output_flag": False, "time_limit": 2.0}}),
    )
}


def available_backends() -> list[str]:
    """Names of the registered QP back-ends whose CasADi plugin loads on this machine."""
    return [name for name, b in BACKENDS.items() if b.available()]


def get_backend(name: str) -> Backend:
    if name not in BACKENDS:
        raise SolverNotAvailableError(
            f"solver must be one of {', '.join(sorted(BACKENDS))} (got {name!r})"
        )
    backend = BACKENDS[name]
    if not backend.available():
        raise SolverNotAvailableError(
            f"solver {name!r} is registered but its CasADi plugin {backend.plugin!r} cannot be "
            f"loaded here ({backend.install_hint}); available: {', '.join(available_backends())}"
        )
    return backend


_INT_STATUS = {
    "daqp": {
        1: "optimal",
        2: "soft optimal",
        -1: "infeasible",
        -2: "cycling",
        -3: "unbounded",
        -4: "iteration limit",
        -5: "nonconvex",
        -6: "overdetermined initial active set",
    },
    "hpipm": {
        0: "success",
        1: "iteration limit",
        2: "minimum step length",
        3: "NaN in the solution",
        4: "inconsistent equality constraints",
    },
}


def classify(stats: dict[str, Any], ret: int, plugin: str = "") -> tuple[SolveStatus, str]:
    """Map a CasADi conic's stats to a :class:`SolveStatus` and a readable status text."""
    raw = stats.get("return_status", "")
    if stats.get("success", False) and isinstance(raw, str):
        return SolveStatus.OPTIMAL, raw  # the common case first
    if isinstance(raw, (int, np.integer)):
        text = _INT_STATUS.get(plugin, {}).get(int(raw), f"status {int(raw)}")
    else:
        text = str(raw)
    unified = str(stats.get("unified_return_status", ""))
    success = bool(stats.get("success", ret == 0))
    low = text.lower()
    if success:
        return SolveStatus.OPTIMAL, text
    if "INFEASIBLE" in unified or "infeasib" in low:
        return SolveStatus.INFEASIBLE, text
    if "LIMITED" in unified or "max" in low and "iter" in low or "iteration limit" in low:
        return SolveStatus.MAX_ITERATIONS, text
    return SolveStatus.FAILED, text or unified or f"return code {ret}"


@dataclass(frozen=True)
class QpSolution:
    """Primal/dual solution of one dense QP call."""

    x: np.ndarray
    cost: float
    lam_a: np.ndarray
    lam_x: np.ndarray
    status: SolveStatus
    status_text: str
    iterations: int
    solve_time: float


class DenseQp:
    """One dense QP of fixed size, solved repeatedly with new numbers.

    Parameters
    ----------
    n : int
        number of variables.
    m : int
        number of linear rows (may be 0).
    solver : str
        back-end name from :data:`BACKENDS`.
    options : dict, optional
        extra CasADi conic options, merged over the back-end defaults.
    """

    def __init__(
        self,
        n: int,
        m: int,
        *,
        solver: str = "qpoases",
        options: dict[str, Any] | None = None,
    ) -> None:
        self.n, self.m = int(n), int(m)
        self.backend = get_backend(solver)
        self.solver = solver
        opts: dict[str, Any] = {"error_on_fail": False}
        opts.update(_deep_copy(self.backend.options))
        if self.backend.plugin == "hpipm":
            opts.update({"N": 0, "nx": [self.n], "nu": [0], "ng": [self.m]})
        for key, val in (options or {}).items():
            if isinstance(val, dict) and isinstance(opts.get(key), dict):
                opts[key] = {**opts[key], **val}
            else:
                opts[key] = val
        n, m = self.n, self.m
        self._noisy = self.backend.plugin == "qpoases"  # banner until the first solve
        # CasADi's qpOASES ignores the variable bounds of a one-variable QP without rows
        # (it returns the unconstrained minimiser): it gets one free row instead
        pad = self.backend.plugin == "qpoases" and n == 1 and m == 0
        with _quiet_stdout(self._noisy):
            self._conic = ca.conic(
                "qp",
                self.backend.plugin,
                {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(1 if pad else m, n)},
                opts,
            )
        sizes = [
            ("H", n * n),
            ("g", n),
            ("A", m * n),
            ("lba", m),
            ("uba", m),
            ("lbx", n),
            ("ubx", n),
            ("x0", n),
            ("lam_a0", m),
            ("lam_x0", n),
        ]
        self._slices: dict[str, slice] = {}
        start = 0
        for key, size in sizes:
            self._slices[key] = slice(start, start + size)
            start += size
        p = ca.MX.sym("p", start)
        s = self._slices
        rows: dict[str, Any] = {
            "a": ca.reshape(p[s["A"]], m, n),
            "lba": p[s["lba"]],
            "uba": p[s["uba"]],
            "lam_a0": p[s["lam_a0"]],
        }
        if pad:
            rows = {"a": ca.DM.ones(1, n), "lba": -ca.inf, "uba": ca.inf, "lam_a0": 0.0}
        res = self._conic(
            h=ca.reshape(p[s["H"]], n, n),
            g=p[s["g"]],
            lbx=p[s["lbx"]],
            ubx=p[s["ubx"]],
            x0=p[s["x0"]],
            lam_x0=p[s["lam_x0"]],
            **rows,
        )
        lam_a = ca.MX(0, 1) if pad else res["lam_a"]
        self._fun = ca.Function(
            "qp_step", [p], [ca.vertcat(res["x"], res["cost"], lam_a, res["lam_x"])]
        )
        self._pin = np.zeros(start)
        self._row_scale = np.ones(m)
        self._H_last: np.ndarray | None = None
        self._tmp_m = np.empty(m)
        self._pout = np.zeros(2 * n + m + 1)
        self._buf, self._trigger = self._fun.buffer()
        # two wrong stubs: casadi's lists the SWIG (buffer, size) pair as two arguments (Python
        # passes the buffer only), numpy's ndarray declares __buffer__ only for Python >= 3.12
        self._buf.set_arg(0, memoryview(self._pin))  # type: ignore[call-arg, arg-type]
        self._buf.set_res(0, memoryview(self._pout))  # type: ignore[call-arg, arg-type]
        # views in CasADi's column-major layout: view[j, i] = M[i, j]
        self._H_view = self._pin[s["H"]].reshape(n, n)
        self._A_view = self._pin[s["A"]].reshape(n, m)

    # -------------------------------------------------------------- data
    # The back-ends see an equilibrated problem: each row of A divided by its largest entry
    # (the walking G has entries from 1e-9 to 1e-2; unscaled, qpOASES has been seen to
    # return points that violate such rows). The solution is the same; the row multipliers
    # are mapped back in :meth:`solve`. (Jacobi scaling of the variables was tried and made
    # qrqp and DAQP worse on the soft-constrained problems of the tests.)
    def set_hessian(self, H: np.ndarray) -> None:
        if H is self._H_last:  # the controllers replace H, never change it in place
            return
        self._H_last = H
        self._H_view[...] = H.T

    def set_matrix(self, A: np.ndarray, row_scale: np.ndarray | None = None) -> None:
        """Set ``A``; ``row_scale`` (1/max|A_i| per row) may be passed when the caller has it."""
        if self.m:
            if row_scale is None:
                peak = np.max(np.abs(A), axis=1)
                row_scale = np.where(peak > 0.0, 1.0 / np.where(peak > 0.0, peak, 1.0), 1.0)
            self._row_scale = np.array(row_scale, dtype=float)
            np.multiply(A.T, self._row_scale[None, :], out=self._A_view)

    def qp_data(self) -> dict[str, np.ndarray]:
        """The numeric problem of the last call (for error reports and reproduction)."""
        s = self._slices
        return {
            "H": self._H_view.T.copy(),
            "g": self._pin[s["g"]].copy(),
            "A": self._A_view.T / self._row_scale[:, None],
            "lba": _from_casadi_inf(self._pin[s["lba"]]) / self._row_scale,
            "uba": _from_casadi_inf(self._pin[s["uba"]]) / self._row_scale,
            "lbx": _from_casadi_inf(self._pin[s["lbx"]]),
            "ubx": _from_casadi_inf(self._pin[s["ubx"]]),
        }

    # -------------------------------------------------------------- solve
    def solve(
        self,
        g: np.ndarray,
        lba: np.ndarray,
        uba: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        *,
        H: np.ndarray | None = None,
        A: np.ndarray | None = None,
        x0: np.ndarray | None = None,
        lam_a0: np.ndarray | None = None,
        row_scale: np.ndarray | None = None,
    ) -> QpSolution:
        """Solve with new numbers; ``H`` and ``A`` keep their previous values when omitted."""
        s, pin = self._slices, self._pin
        if H is not None:
            self.set_hessian(H)
        if A is not None:
            self.set_matrix(A, row_scale)
        rs = self._row_scale
        np.clip(np.multiply(lba, rs, out=self._tmp_m), -INF, INF, out=pin[s["lba"]])
        np.clip(np.multiply(uba, rs, out=self._tmp_m), -INF, INF, out=pin[s["uba"]])
        pin[s["g"]] = g
        np.clip(lbx, -INF, INF, out=pin[s["lbx"]])
        np.clip(ubx, -INF, INF, out=pin[s["ubx"]])
        pin[s["x0"]] = 0.0 if x0 is None else x0
        pin[s["lam_a0"]] = 0.0 if lam_a0 is None else lam_a0
        pin[s["lam_x0"]] = 0.0
        if self._noisy:
            with _quiet_stdout():
                self._trigger()
            self._noisy = False
        t0 = time.perf_counter()
        self._trigger()
        elapsed = time.perf_counter() - t0
        stats = self._buf.stats()
        status, text = classify(stats, self._buf.ret(), self.backend.plugin)
        out = self._pout
        n, m = self.n, self.m
        return QpSolution(
            x=out[:n].copy(),
            cost=float(out[n]),
            lam_a=out[n + 1 : n + 1 + m] * rs,
            lam_x=out[n + 1 + m :].copy(),
            status=status,
            status_text=text,
            iterations=int(stats.get("iter_count", -1))
            if isinstance(stats.get("iter_count", -1), (int, float))
            else -1,
            solve_time=elapsed,
        )


@contextlib.contextmanager
def _quiet_stdout(active: bool = True) -> Iterator[None]:
    """Silence C-level writes to stdout (qpOASES prints a banner on construction and first
    solve whatever its print level)."""
    if not active:
        yield
        return
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            try:
                yield
            finally:
                sys.stdout.flush()
                os.dup2(saved, fd)
    finally:
        os.close(saved)


def _from_casadi_inf(a: np.ndarray) -> np.ndarray:
    a = a.astype(float)
    a[a >= INF] = np.inf
    a[a <= -INF] = -np.inf
    return a


def _deep_copy(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (_deep_copy(v) if isinstance(v, dict) else v) for k, v in d.items()}
