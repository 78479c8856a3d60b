"""What an EPSAC controller fixes between steps (:class:`EpsacStructure`).

From the model and a validated :class:`~robust_mpc.EpsacSpec`: the sizes and the move
basis, the weights and bounds as arrays, the measured-disturbance channel, the
prediction matrices of a linear model (free response ``O``, Toeplitz ``T``, the dynamic
matrix ``G``) or the prediction function of a nonlinear one, the grouped input rows, the
QP's size and back-end, NEPSAC's problem; and the cost about ``G``
(:class:`~robust_mpc.step_cost.StepCost`: Hessian, ``G_C' W``, the unconstrained gain),
set again by NEPSAC at each linearisation. A part of :class:`~robust_mpc.Epsac` (see
:mod:`robust_mpc._epsac_state`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _validation as v
from . import nepsac
from ._epsac_state import EpsacState
from .disturbance import DisturbanceModel
from .epsac_spec import EpsacSpec
from .exceptions import ProblemDefinitionError
from .input_rows import InputRows
from .models import LinearModel, NonlinearModel
from .prediction import EpsacMoves, ForcedResponse, build_G
from .qp import get_backend
from .screened_qp import ScreenedQp
from .step_cost import StepCost

__all__ = ["EpsacStructure"]


class EpsacStructure(EpsacState):
    """The structure of a controller and its cost about ``G`` (module docstring)."""

    def _check_moves_seen(self, model: LinearModel) -> None:
        """A move that no predicted output sees (dead time longer than the window after it)
        is refused."""
        blind = np.flatnonzero(~np.any(self.G != 0.0, axis=0))
        if blind.size and model.has_delay:
            j, k = divmod(int(blind[0]), self.Nu)
            raise ProblemDefinitionError(
                f"move {k} of input {j} comes too late: with the dead time "
                f"{model.min_dead_time().tolist()} samples no predicted output up to "
                f"N2={self.N2} sees it; use fewer moves (got Nu={self.Nu}) or a longer N2"
            )

    def _build(self, model: LinearModel | NonlinearModel, spec: EpsacSpec) -> None:
        """Everything fixed between steps, from the model and a validated spec."""
        self._spec = spec
        self.model = model
        self.nonlinear = isinstance(model, NonlinearModel)
        nu, ny = model.nu, model.ny
        self.nu, self.ny = nu, ny
        self.N1, self.N2 = spec.N1, spec.N2
        if isinstance(model, LinearModel):
            model.check_horizon(self.N2)  # a window that no move reaches (dead time)
        parameterization = (
            EpsacMoves(spec.Nu) if spec.parameterization is None else spec.parameterization
        )
        self.parameterization = parameterization
        self.Nu = int(parameterization.Nu)
        self.M = parameterization.basis(self.N2)  # (N2, Nu)
        self.n_rows = self.N2 - self.N1 + 1  # predicted samples per output

        self.alpha = v.as_vector("alpha", spec.alpha, ny)
        self._alpha_zero = not np.any(self.alpha)
        q = (
            np.ones(ny)
            if spec.output_weights is None
            else v.as_vector("output_weights", spec.output_weights, ny)
        )
        self.output_weights = q
        lam = spec.input_weight
        if lam.ndim == 0:
            lam_vec = np.full(nu * self.Nu, float(lam))
        elif lam.ndim == 1:
            lam_vec = np.repeat(v.as_vector("input_weight", lam, nu), self.Nu)
        else:
            if lam.shape != (self.Nu, nu):
                raise ProblemDefinitionError(
                    f"input_weight as a profile must have shape (Nu, nu) = ({self.Nu}, {nu}) "
                    f"(got shape {lam.shape})"
                )
            lam_vec = lam.T.reshape(-1).copy()  # input-major, like U
        self._lam_vec = lam_vec
        uniform = bool(np.all(lam_vec == lam_vec[0]))
        #: the scalar move weight (None when it differs per input or move)
        self.input_weight: float | None = float(lam_vec[0]) if uniform else None
        self.terminal_weight = v.as_vector("terminal_weight", spec.terminal_weight, ny)
        self._u_declared = spec.u_min is not None or spec.u_max is not None
        self.u_min, self.u_max, self._u_lo_h, self._u_hi_h = self._input_limits(
            spec.u_min, spec.u_max
        )
        self.du_min, self.du_max = v.bounds_pair("du_min", spec.du_min, "du_max", spec.du_max, nu)
        self.input_constraints = spec.input_constraints
        self.input_slack_weight = spec.input_slack_weight
        self._y_declared = spec.y_min is not None or spec.y_max is not None
        self.y_min, self.y_max = v.bounds_pair("y_min", spec.y_min, "y_max", spec.y_max, ny)
        self._ylo_default = np.repeat(self.y_min, self.N2 - self.N1 + 1)
        self._yhi_default = np.repeat(self.y_max, self.N2 - self.N1 + 1)
        self.output_constraints = spec.output_constraints
        self.slack_weight = spec.slack_weight
        self.mode = spec.mode
        self.base = spec.base or ("shifted" if self.nonlinear else "hold")
        self.structure = spec.structure
        self.on_infeasible = spec.on_infeasible
        self.on_failure = spec.on_failure
        self.nan_policy = spec.nan_policy
        self.nepsac_tol = spec.nepsac_tol
        self.nepsac_max_iter = spec.nepsac_max_iter
        self.on_not_converged = spec.on_not_converged
        self.screening = spec.screening
        self.unconstrained_first = spec.unconstrained_first
        disturbance = spec.disturbance if spec.disturbance is not None else DisturbanceModel()
        dists = (
            [disturbance] * ny if isinstance(disturbance, DisturbanceModel) else list(disturbance)
        )
        if len(dists) != ny:
            raise ProblemDefinitionError(
                f"disturbance must be a DisturbanceModel or a sequence of {ny} of them "
                f"(got {disturbance!r})"
            )
        self.disturbance = tuple(dists)
        self.solver = spec.solver
        if self.solver == "ipopt":
            if not self.nonlinear:
                raise ProblemDefinitionError(
                    "solver 'ipopt' is for NonlinearModel (NEPSAC); "
                    "use a QP back-end for linear models"
                )
            self._feas_tol = 1e-6
        else:
            self._feas_tol = get_backend(self.solver).feasibility_tol  # also checks the plugin
        self.solver_options = dict(spec.solver_options)
        self._u0 = v.as_vector("u0", spec.u0, nu)
        self._x0 = np.zeros(model.nx) if spec.x0 is None else v.as_vector("x0", spec.x0, model.nx)
        self._check_linear_only(spec, uniform)

        # ------------------------------------------------------- measured disturbance
        md = spec.measured_disturbance
        self.measured_disturbance = md
        self.nd = 0 if md is None else md.nu
        if md is not None:
            if md.ny != ny:
                raise ProblemDefinitionError(
                    f"measured_disturbance must have ny={ny} outputs like the model "
                    f"(got ny={md.ny})"
                )
            if abs(md.Ts - model.Ts) > 1e-12 * model.Ts:
                raise ProblemDefinitionError(
                    f"measured_disturbance.Ts must equal the model's Ts={model.Ts} (got {md.Ts})"
                )

        # ------------------------------------------------------- prediction structure
        self._Ac_cache: tuple[Any, np.ndarray] | None = None
        self._Mfull = np.kron(np.eye(nu), self.M)  # (nu*N2, nu*Nu), input-major
        self._M_identity = self._Mfull.shape[0] == self._Mfull.shape[1] and bool(
            np.array_equal(self._Mfull, np.eye(self._Mfull.shape[0]))
        )
        self.nU = nu * self.Nu
        rows = np.concatenate([i * self.N2 + np.arange(self.N1 - 1, self.N2) for i in range(ny)])
        self._rows = rows
        wrow = np.repeat(q, self.n_rows)  # weight per stacked row
        if np.any(self.terminal_weight):
            wrow[np.arange(ny) * self.n_rows + self.n_rows - 1] += self.terminal_weight
        self._wrow = wrow
        self._sqrt_w = np.sqrt(self._wrow)
        # the dynamic matrix G of a linear model; None for NEPSAC (no fixed G)
        self._G: np.ndarray | None = None
        self._Gc: np.ndarray
        if md is not None:
            Od, Td = md.free_response_matrices(self.N2)
            self._Od, self._Td = Od[rows], Td[rows]
        if not self.nonlinear:
            Obs, T = model.free_response_matrices(self.N2)  # type: ignore[union-attr]
            self._O = Obs[rows]
            self._T = T[rows]
            self._S_hold = self._T @ np.kron(np.eye(nu), np.ones((self.N2, 1)))  # (rows, nu)
            # T vec(u_base) by recursive filtering where it reproduces T (None: the product)
            self._forced = ForcedResponse.build(model.A, model.B, model.C, model.D, T, self.N2)  # type: ignore[union-attr]
            self._set_G(build_G(T, self.M, ny=ny, nu=nu, N1=self.N1, N2=self.N2))
            self._check_moves_seen(model)  # type: ignore[arg-type]
        else:
            self._pred_fun = model.prediction_function(self.N2)  # type: ignore[union-attr]

        self._inrows = InputRows(
            self.M,
            nu,
            u_min=self.u_min,
            u_max=self.u_max,
            du_min=self.du_min,
            du_max=self.du_max,
            u_lo_h=self._u_lo_h,
            u_hi_h=self._u_hi_h,
            declared=self._u_declared,
            soft=self.input_constraints == "soft",
        )
        self._n_in_slack = self._inrows.n_in_slack
        self._has_out_rows = self._y_declared and self.mode == "constrained"
        self._constrained = bool(self._inrows.samples.size or self._has_out_rows)
        self._n_slack = ny if (self._has_out_rows and self.output_constraints == "soft") else 0
        self._nz = self.nU + self._n_slack + self._n_in_slack
        self._no_slack = np.zeros(0)
        self._no_slack.flags.writeable = False
        self._qps = ScreenedQp(self._nz, self.solver, self.solver_options, self._feas_tol)
        self._qp_soft = None
        self._last_qp: dict[str, Any] | None = None
        self._last_parts: tuple[Any, ...] | None = None
        self._Hqp: np.ndarray | None = None
        self._A_s: np.ndarray | None = None
        self._n_out_rows = (
            (2 if self.output_constraints == "soft" else 1) * ny * self.n_rows
            if self._has_out_rows
            else 0
        )
        self._nepsac: nepsac.NepsacProblem | None = None
        self._ipopt: nepsac.IpoptNepsac | None = None
        if self.nonlinear:
            self._nepsac = nepsac.NepsacProblem(
                pred_fun=self._pred_fun,
                model=model,
                rows=self._rows,
                Mfull=self._Mfull,
                nu=nu,
                ny=ny,
                N2=self.N2,
                n_rows=self.n_rows,
                row_weights=self._wrow,
                input_weight=float(self.input_weight or 0.0),
                slack_weight=self.slack_weight,
                n_slack=self._n_slack,
                A_static=self._inrows.A_static,
                output_rows=self.output_constraints if self._has_out_rows else None,
                tol=self.nepsac_tol,
                max_iter=self.nepsac_max_iter,
                on_not_converged=nepsac.check_on_not_converged(self.on_not_converged),
                solver_options=self.solver_options,
            )
            if self.solver == "ipopt":
                self._ipopt = nepsac.IpoptNepsac(self._nepsac)

    def _check_linear_only(self, spec: EpsacSpec, uniform_weight: bool) -> None:
        """The point-3 options that the NEPSAC/IPOPT paths do not take are refused there."""
        if not self.nonlinear:
            return
        if not uniform_weight:
            raise ProblemDefinitionError(
                "input_weight per input or move needs a LinearModel (NEPSAC takes one scalar "
                "input_weight; got a NonlinearModel)"
            )
        if spec.measured_disturbance is not None:
            raise ProblemDefinitionError(
                "measured_disturbance needs a LinearModel (got a NonlinearModel: make the "
                "measured disturbance an input of the NonlinearModel)"
            )
        if spec.input_constraints == "soft" and spec.solver == "ipopt":
            raise ProblemDefinitionError(
                "input_constraints='soft' is not available with solver='ipopt' (use a QP "
                "back-end: the NEPSAC iteration takes soft input bounds)"
            )

    def _input_limits(
        self, lo: Any, hi: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(u_min, u_max)`` of the first sample ``u(t|t)`` (used for clipping and the
        fallback) and the (N2, nu) arrays over the horizon when they vary (else None)."""
        nu, N2 = self.nu, self.N2
        if np.ndim(lo) < 2 and np.ndim(hi) < 2:
            u_lo, u_hi = v.bounds_pair("u_min", lo, "u_max", hi, nu)
            return u_lo, u_hi, None, None
        arrs = []
        for name, b, fill in (("u_min", lo, -np.inf), ("u_max", hi, np.inf)):
            if b is None:
                arrs.append(np.full((N2, nu), fill))
                continue
            b = np.asarray(b, dtype=float)
            if b.ndim == 2:
                if b.shape != (N2, nu):
                    raise ProblemDefinitionError(
                        f"{name} over the horizon must have shape (N2, nu) = ({N2}, {nu}) "
                        f"(got shape {b.shape})"
                    )
                arrs.append(b.copy())
            else:
                arrs.append(np.repeat(v.as_vector(name, b, nu, allow_inf=True)[None], N2, axis=0))
        lo_h, hi_h = arrs
        bad = np.argwhere(lo_h > hi_h)
        if bad.size:
            j, i = (int(k) for k in bad[0])
            raise ProblemDefinitionError(
                f"u_min must be <= u_max (got u_min={lo_h[j, i]:g} > u_max={hi_h[j, i]:g} "
                f"at sample {j}, input {i})"
            )
        return lo_h[0].copy(), hi_h[0].copy(), lo_h, hi_h

    @property
    def G(self) -> np.ndarray:
        """The EPSAC matrix ``G`` (ny*(N2-N1+1), nu*Nu); for nonlinear models, the one of
        the last step (about its base trajectory)."""
        if self._G is None:
            raise ProblemDefinitionError(
                "G of a nonlinear model exists only after the first step()"
            )
        return self._G

    @property
    def row_weights(self) -> np.ndarray:
        """Weight of each stacked predicted row (output weights repeated over the horizon)."""
        return self._wrow.copy()

    @property
    def cost_G(self) -> np.ndarray:
        """The matrix in the Hessian and gradient (``G`` for EPSAC, ``G_C`` for Robust EPSAC)."""
        return self._Gc

    @property
    def hessian(self) -> np.ndarray:
        """``H`` of the cost in the form ``U'HU + 2fU`` (paper eq. 8): ``G'QG + input_weight I``."""
        return np.array(self._cost.hessian)

    def _cost_matrix(self, G: np.ndarray) -> np.ndarray:
        """Hook: the matrix used in the cost. Plain EPSAC uses ``G`` itself."""
        return G

    def _set_G(self, G: np.ndarray) -> None:
        st = self.__dict__  # NEPSAC sets G every iteration: past the write guard
        if G is st.get("_G"):
            return  # NEPSAC's simplified iteration reuses the last Jacobian: nothing changes
        st["_Ac_cache"] = None
        st["_Hqp"] = None
        st["_G"] = G
        Gc = self._cost_matrix(G)
        st["_Gc"] = Gc
        # Hessian, G_C'W and the unconstrained gain U = K (R - Ybar) from one product
        # a linear model's gain serves every step (dense); NEPSAC's a few solves per G
        cost = StepCost(Gc, self._wrow, self._lam_vec, dense_after=None if self.nonlinear else 2)
        st["_cost"] = cost
        st["_K"] = cost.gain
