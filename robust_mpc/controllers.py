"""EPSAC, NEPSAC and Robust EPSAC controllers.

The tuning is an :class:`~robust_mpc.EpsacSpec` (frozen, validated): ``Epsac(model, N2,
Nu, **options)`` builds one from its keyword arguments, :meth:`Epsac.from_spec` takes one,
:attr:`Epsac.spec` returns it. A built controller refuses attribute writes;
:meth:`Epsac.retune` changes the tuning (rebuilding what depends on it, keeping the state)
or says why a field cannot change. The condensed QP of a step is available as data from
:mod:`robust_mpc.condensed_qp` (:meth:`Epsac.build_qp`, :meth:`Epsac.parametric_qp`); the
NEPSAC iteration and IPOPT live in :mod:`robust_mpc.nepsac`.

``Epsac(model, N2=..., Nu=...)`` builds everything once: the move basis, ``G``, the
free-response matrices, the QP (a CasADi conic of fixed size) and the disturbance
predictors. :meth:`Epsac.step` then only updates numbers:

1. disturbance ``n(t) = y(t) - x(t)`` and its prediction ``n(t+k|t)`` (C/D filter);
2. base response ``Ybar`` = free response of the model under ``u_base`` + ``n(t+k|t)``
   (+ the predicted effect of the measured disturbances, when declared);
3. reference ``R`` from the set-point with the first-order filter ``alpha``;
4. the optimal deviations ``U``: least squares through the SVD (clipping mode or no
   constraints) or the constrained QP; for nonlinear models the NEPSAC loop repeats 2-4
   about the updated base sequence until ``U`` is below ``nepsac_tol``;
5. ``u(t) = u_base(t|t) + du(t|t)`` is applied; the model state moves on.

Cost (paper eq. 7, with the optional terms off by default)::

    J = sum_k q_i (r_i(t+k|t) - y_i(t+k|t))^2 + terminal_weight_i (r_i - y_i)^2 at k = N2
        + sum_j input_weight_j U_j^2 + slack terms

:class:`RobustEpsac` differs only by :meth:`Epsac._cost_matrix`: the Hessian and gradient
use ``G_C = T diag(sigma_C) V'`` while predictions and output constraints keep ``G``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from . import _validation as v
from . import nepsac
from ._solution import MoveSolution
from .blas import single_threaded
from .disturbance import DisturbanceModel
from .epsac_spec import FIXED_AFTER_CONSTRUCTION, EpsacSpec
from .exceptions import (
    InfeasibleProblemError,
    MeasurementError,
    ProblemDefinitionError,
    SolverError,
)
from .input_rows import InputRows
from .models import LinearModel, NonlinearModel
from .prediction import (
    EpsacMoves,
    ForcedResponse,
    InputParameterization,
    as_setpoint,
    build_G,
    reference_trajectory,
)
from .qp import QpSolution, SolveStatus, get_backend
from .results import StepResult
from .screened_qp import ROW_TOL as _ROW_TOL
from .screened_qp import ScreenedQp
from .step_cost import StepCost

if TYPE_CHECKING:
    from .condensed_qp import CondensedQp, ParametricQp

__all__ = ["Epsac"]

_E = TypeVar("_E", bound="Epsac")

_SOFT_DEFAULT = (1e6, 1e4)  # (quadratic, linear) slack weights


class Epsac:
    """EPSAC model predictive controller (De Keyser 2003), linear or nonlinear (NEPSAC).

    Parameters
    ----------
    model : LinearModel or NonlinearModel
        prediction model (discrete, sampling period ``model.Ts``).
    N2 : int
        last predicted sample (prediction horizon) [samples].
    Nu : int
        number of optimised moves (control horizon), ``1 <= Nu <= N2 - N1 + 1``. Ignored
        when ``parameterization`` is given (its own ``Nu`` counts).
    N1 : int
        first predicted sample, >= 1.
    alpha : float or sequence
        reference filter constant(s) in [0, 1), per output.
    output_weights : sequence of float, optional
        positive weight per output (default all 1).
    input_weight : float, (nu,) or (Nu, nu)
        weight of the squared moves ``U`` (0 = the paper's cost): one number, one per
        input, or a profile per move and input [1/input unit^2].
    terminal_weight : float or (ny,)
        extra weight on the squared error of the last predicted sample ``y(t+N2|t)``
        (0 = none) [1/output unit^2].
    u_min, u_max : float, (nu,) or (N2, nu), optional
        input bounds over the horizon; a (N2, nu) array varies over it (row ``j`` bounds
        ``u(t+j|t)``). Declared bounds may be replaced per step in :meth:`step`.
    input_constraints : {"hard", "soft"}
        ``"soft"``: the input bounds (not the rate bounds) are relaxed by one slack per
        input, weighted by ``input_slack_weight = (quadratic, linear)``.
    du_min, du_max : float or sequence, optional
        bounds on ``u(t+j) - u(t+j-1)`` over the horizon (per sample).
    y_min, y_max : float or sequence, optional
        output bounds over the horizon; per-step bounds (arrays over the horizon) can be
        given to :meth:`step`, which requires declaring them here (``-inf``/``inf`` allowed).
    output_constraints : {"soft", "hard"}
        hard rows may make a step infeasible; soft rows add one slack per output with
        weights ``slack_weight = (quadratic, linear)``.
    mode : {"constrained", "clipping"}
        ``"clipping"``: the unconstrained least-squares solution (eq. 10, through the
        SVD), then the applied input is saturated to the input and rate bounds.
    solver : str
        QP back-end: ``"qpoases"`` (default), ``"osqp"``, ``"daqp"``, ``"proxqp"``,
        ``"hpipm"``, ``"qrqp"``, ``"highs"``; ``"ipopt"`` for a nonlinear model solves
        the whole nonlinear problem with IPOPT instead of the NEPSAC loop.
    base : {"hold", "shifted"}, optional
        base input sequence: the last applied input held (the paper), or the previous
        optimal sequence shifted by one sample. Default: ``"hold"`` for linear models,
        ``"shifted"`` for nonlinear ones (NEPSAC linearises about it; see docs/nepsac.md).
    disturbance : DisturbanceModel or sequence of them
        ``C/D`` noise model per output (default ``1/(1 - q^-1)``).
    structure : {"independent", "realigned"}
        independent (parallel) model running on its own inputs, or realigned on the
        measured plant state passed to :meth:`step`.
    parameterization : InputParameterization, optional
        move basis (default :class:`~robust_mpc.prediction.EpsacMoves`).
    measured_disturbance : LinearModel, optional
        the channel from measured disturbances ``d`` (its inputs) to the outputs (same
        ``ny`` and ``Ts``); :meth:`step` then needs ``d`` (the measured value, or a
        preview for feed-forward). Linear models only.
    nepsac_tol, nepsac_max_iter :
        NEPSAC has converged when its Gauss-Newton direction has ``max |dU| <= nepsac_tol``
        and stops after ``nepsac_max_iter`` iterations.
    on_not_converged : {"warn", "raise", "accept"}
        a NEPSAC step that did not converge (status ``NOT_CONVERGED``) warns and applies
        the last iterate, raises :class:`SolverError`, or applies it silently.
    on_infeasible : {"raise", "soften", "fallback"}
        a hard-constrained infeasible step raises :class:`InfeasibleProblemError`, is
        re-solved with soft output bounds, or applies the safe action (see below).
    on_failure : {"raise", "fallback"}
        other solver failures raise :class:`SolverError` or apply the safe action.
        The safe action is the base input ``u_base(t|t)`` saturated to the input and rate
        bounds; the result has ``fallback=True``.
    nan_policy : {"raise", "predict"}
        non-finite measurements raise :class:`MeasurementError`, or are replaced by the
        model's prediction (``x(t) + n(t-1)``; realigned: the model's one-step state
        prediction) with ``measurement_replaced=True``.
    screening : bool
        solve with a small working set of output rows and add violated rows until all
        hold (exact; falls back to the full QP when the set would overflow).
    unconstrained_first : bool
        return the least-squares optimum without calling the back-end when it already
        satisfies every bound and row (exact: it is then the QP's optimum).
    u0 : float or sequence
        input assumed applied before the first step.
    x0 : sequence, optional
        initial model state (independent structure), default zeros.
    """

    # set per G (once for a linear model, per NEPSAC linearisation) by _set_G
    _cost: StepCost
    _K: Any
    _GcTw: np.ndarray

    def __init__(
        self,
        model: LinearModel | NonlinearModel,
        N2: int,
        Nu: int = 1,
        N1: int = 1,
        *,
        alpha: float | Sequence[float] = 0.0,
        output_weights: Sequence[float] | None = None,
        input_weight: Any = 0.0,
        terminal_weight: Any = 0.0,
        u_min: Any = None,
        u_max: Any = None,
        du_min: Any = None,
        du_max: Any = None,
        input_constraints: str = "hard",
        input_slack_weight: tuple[float, float] = _SOFT_DEFAULT,
        y_min: Any = None,
        y_max: Any = None,
        output_constraints: str = "soft",
        slack_weight: tuple[float, float] = _SOFT_DEFAULT,
        mode: str = "constrained",
        solver: str = "qpoases",
        solver_options: dict[str, Any] | None = None,
        base: str | None = None,
        disturbance: DisturbanceModel | Sequence[DisturbanceModel] | None = None,
        structure: str = "independent",
        parameterization: InputParameterization | None = None,
        measured_disturbance: LinearModel | None = None,
        nepsac_tol: float = 1e-8,
        nepsac_max_iter: int = 20,
        on_not_converged: str = "warn",
        on_infeasible: str = "raise",
        on_failure: str = "raise",
        nan_policy: str = "raise",
        screening: bool = True,
        unconstrained_first: bool = True,
        u0: Any = 0.0,
        x0: Any = None,
    ) -> None:
        if not isinstance(model, (LinearModel, NonlinearModel)):
            raise ProblemDefinitionError(
                f"model must be a LinearModel or a NonlinearModel (got {type(model).__name__})"
            )
        spec = EpsacSpec(
            N2=N2,
            Nu=Nu,
            N1=N1,
            alpha=alpha,
            output_weights=output_weights,
            input_weight=input_weight,
            terminal_weight=terminal_weight,
            u_min=u_min,
            u_max=u_max,
            du_min=du_min,
            du_max=du_max,
            input_constraints=input_constraints,
            input_slack_weight=input_slack_weight,
            y_min=y_min,
            y_max=y_max,
            output_constraints=output_constraints,
            slack_weight=slack_weight,
            mode=mode,
            solver=solver,
            solver_options=dict(solver_options or {}),
            base=base,
            disturbance=disturbance,
            structure=structure,
            parameterization=parameterization,
            measured_disturbance=measured_disturbance,
            nepsac_tol=nepsac_tol,
            nepsac_max_iter=nepsac_max_iter,
            on_not_converged=on_not_converged,
            on_infeasible=on_infeasible,
            on_failure=on_failure,
            nan_policy=nan_policy,
            screening=screening,
            unconstrained_first=unconstrained_first,
            u0=u0,
            x0=x0,
        )
        self._build(model, spec)
        self.reset()
        self._frozen = True

    @classmethod
    def from_spec(
        cls: type[_E], model: LinearModel | NonlinearModel, spec: EpsacSpec, **extra: Any
    ) -> _E:
        """The controller of ``spec`` for ``model``; ``extra``: a subclass's own keyword
        arguments (e.g. ``sigma_map`` of :class:`~robust_mpc.RobustEpsac`)."""
        if not isinstance(spec, EpsacSpec):
            raise ProblemDefinitionError(f"spec must be an EpsacSpec (got {type(spec).__name__})")
        return cls(model, spec.N2, spec.Nu, spec.N1, **spec.options(), **extra)

    @property
    def spec(self) -> EpsacSpec:
        """The controller's validated, frozen tuning (change it with :meth:`retune`)."""
        return self._spec

    def __setattr__(self, name: str, value: Any) -> None:
        # (the per-step writes of private state go to __dict__ directly: this guard costs
        # about 0.2 us per write)
        if name[0] != "_" and self.__dict__.get("_frozen", False):
            cls = type(self).__name__
            if name in EpsacSpec.__dataclass_fields__:
                raise ProblemDefinitionError(
                    f"{cls}.{name} cannot be set on a built controller (it would not reach the "
                    f"prediction or the QP): use ctrl.retune({name}=...), which rebuilds what "
                    "depends on it or says why it cannot change"
                )
            raise ProblemDefinitionError(
                f"{cls}.{name} cannot be set on a built controller: its tuning changes through "
                "ctrl.retune(**changes) (the fields of EpsacSpec), its state through reset()"
            )
        object.__setattr__(self, name, value)

    def retune(self, **changes: Any) -> None:
        """Change tuning parameters of a built controller, keeping its state.

        ``changes`` are fields of :class:`~robust_mpc.EpsacSpec` (weights, bounds, constraint
        kinds, solver and options, modes, policies, NEPSAC tolerances); the controller is
        validated and rebuilt as a new one would be (``G`` and the gains, the QP, the rows),
        while the model state, the last input, the disturbance history and the previous
        sequence are kept. Fields that size or define the prediction (``N1``, ``N2``,
        ``Nu``, ``parameterization``, ``structure``, the disturbance models, ``u0``, ``x0``)
        raise :class:`ProblemDefinitionError` naming the field and the reason; so does a
        change that the model cannot take.
        """
        fixed = [k for k in changes if k in FIXED_AFTER_CONSTRUCTION]
        if fixed:
            k = fixed[0]
            raise ProblemDefinitionError(
                f"{k} cannot change after construction ({FIXED_AFTER_CONSTRUCTION[k]}); "
                f"build a new controller, e.g. {type(self).__name__}.from_spec(model, "
                f"ctrl.spec.replace({k}=...))"
            )
        spec = self._spec.replace(**changes)
        before = dict(self.__dict__)  # a refused change leaves the controller as it was
        keep = {
            k: self.__dict__[k]
            for k in ("_xm", "_u_prev", "_useq_prev", "_n_prev", "_predictors", "_xd", "_d_prev")
        }
        try:
            self._retune_hook()
            object.__setattr__(self, "_frozen", False)
            self._build(self.model, spec)
            self.reset()
            self.__dict__.update(keep)
            self._retuned()
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(before)
            raise
        finally:
            object.__setattr__(self, "_frozen", True)

    def _retune_hook(self) -> None:
        """Hook: a subclass forgets what it derived from the old tuning before a rebuild."""

    def _retuned(self) -> None:
        """Hook: a subclass checks the rebuilt controller after :meth:`retune` (e.g. a
        stability check); a raise there refuses the change (the controller stays as it was)."""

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
        self._qp_soft: Epsac | None = None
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

    # ------------------------------------------------------------------ structure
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
        cost = StepCost(Gc, self._wrow, self._lam_vec)
        st["_cost"] = cost
        st["_K"] = cost.gain

    # ------------------------------------------------------------------ state
    def reset(self, *, x0: Any = None, u0: Any = None) -> None:
        """Forget the past: model state, last input, disturbance history, warm starts."""
        if x0 is not None:
            self._x0 = v.as_vector("x0", x0, self.model.nx)
        if u0 is not None:
            self._u0 = v.as_vector("u0", u0, self.nu)
        self._xm = self._x0.copy()
        self._u_prev = self._u0.copy()
        self._useq_prev: np.ndarray | None = None
        self._n_prev = np.zeros(self.ny)
        self._predictors = [d.predictor(self.N2) for d in self.disturbance]
        self._constant_disturbance = all(getattr(p, "_constant", False) for p in self._predictors)
        self._qps.reset()
        self._z_prev = np.zeros(self._nz)
        md = self.measured_disturbance
        self._xd = np.zeros(0 if md is None else md.nx)
        self._d_prev = np.zeros(self.nd)
        self._step_limits: tuple[np.ndarray, np.ndarray] | None = None
        self._step_bounds_h: tuple[np.ndarray, np.ndarray] | None = None  # (N2, nu) each
        self._forced_last: tuple[np.ndarray, np.ndarray] | None = None
        self._GU: tuple[np.ndarray, np.ndarray | None] | None = None
        self._GU_checked: np.ndarray | None = None

    @property
    def model_state(self) -> np.ndarray:
        return self._xm.copy()

    @property
    def last_input(self) -> np.ndarray:
        return self._u_prev.copy()

    # ------------------------------------------------------------------ step
    @single_threaded  # one BLAS thread for the step's small matrices (robust_mpc.blas)
    def step(
        self,
        y: Any,
        w: Any,
        *,
        x: Any = None,
        u_base: Any = None,
        y_min: Any = None,
        y_max: Any = None,
        u_min: Any = None,
        u_max: Any = None,
        d: Any = None,
    ) -> StepResult:
        """One control step.

        Parameters
        ----------
        y : (ny,) measured outputs ``y(t)``.
        w : set-point: scalar, (ny,), or a preview (n, ny) of ``w(t+1..t+n)`` (padded with
            its last value up to ``N2``).
        x : (nx,) measured plant state; required by the realigned structure.
        u_base : (N2, nu) optional base input sequence for this step (feed-forward),
            overriding the ``base`` option.
        y_min, y_max : optional output bounds for this step, (ny,) or (N2-N1+1, ny) over
            the predicted samples; needs ``y_min``/``y_max`` declared at construction.
        u_min, u_max : optional input bounds for this step, (nu,) or (N2, nu) over the
            horizon (row ``j`` bounds ``u(t+j|t)``); needs ``u_min``/``u_max`` declared at
            construction (``-inf``/``inf`` allowed).
        d : measured disturbances (with ``measured_disturbance`` only, then required):
            ``d(t)`` as (nd,), or a preview (n, nd) of ``d(t), d(t+1), ..`` (padded with its
            last value up to ``N2``; a single row is held over the horizon).
        """
        t_start = time.perf_counter()
        ny = self.ny
        (y_arr, n_t, n_pred, R, ub, held, ylo, yhi, u_lo0, u_hi0, D_seq, replaced) = self._prepare(
            y, w, x, u_base, y_min, y_max, u_min, u_max, d
        )

        if self._ipopt is not None:
            res = self._solve_ipopt(ub, R, n_pred, ylo, yhi)
        elif self._nepsac is not None:
            res = nepsac.solve(
                self._nepsac,
                self._xm,
                ub,
                R,
                n_pred,
                solve_linearised=lambda ub_k, G_k, e, ybase: self._solve_linearised(
                    ub_k, e, ybase, ylo, yhi, G=G_k
                ),
                ylo=ylo,
                yhi=yhi,
                warm_start=self._useq_prev,
                bounds=self._input_bounds(ub),
            )
        else:
            res = self._solve_linear(ub, R, n_pred, ylo, yhi, held)
        U, useq, ybase, ypred, sol_status, text, iters, qp_iters, slack, cost = res[:10]

        clipped = fallback = False
        u_now = useq[0].copy()
        if self.mode == "clipping":
            u_sat = np.clip(u_now, u_lo0, u_hi0)
            u_sat = np.clip(u_sat, self._u_prev + self.du_min, self._u_prev + self.du_max)
            clipped = bool(np.any(u_sat != u_now))
            u_now = u_sat
            useq = useq.copy()
            useq[0] = u_now
        if not sol_status.ok:
            policy = self.on_infeasible if sol_status is SolveStatus.INFEASIBLE else self.on_failure
            if policy == "raise":
                cls = (
                    InfeasibleProblemError if sol_status is SolveStatus.INFEASIBLE else SolverError
                )
                raise cls(
                    f"EPSAC step failed with solver {self.solver!r}: {sol_status.value} ({text})",
                    solver=self.solver,
                    status=text,
                    qp_data=self._qp_data(),
                )
            fallback = True
            u_now = np.clip(ub[0], u_lo0, u_hi0)
            u_now = np.clip(u_now, self._u_prev + self.du_min, self._u_prev + self.du_max)
            useq = np.repeat(u_now[None, :], self.N2, axis=0)
            U = np.zeros(self.nU)

        # ---------------------------------------------- move on
        st = self.__dict__  # hot path: past the write guard (see __setattr__)
        if self.structure == "independent":
            st["_xm"] = self.model.step(self._xm, u_now)
        if D_seq is not None:
            self._xd = self.measured_disturbance.step(self._xd, D_seq[0])  # type: ignore[union-attr]
            self._d_prev = D_seq[0].copy()
        st["_u_prev"] = u_now.copy()
        st["_useq_prev"] = useq
        return StepResult(
            u=u_now,
            U=U,
            u_sequence=useq,
            u_base=ub,
            y_pred=ypred.reshape(ny, self.n_rows).T,
            y_base=ybase.reshape(ny, self.n_rows).T,
            reference=R.reshape(ny, self.n_rows).T,
            disturbance=n_t,
            cost=cost,
            status=sol_status,
            status_text=text,
            iterations=iters,
            qp_iterations=qp_iters,
            solve_time=time.perf_counter() - t_start,
            slack=slack,
            clipped=clipped,
            fallback=fallback,
            measurement_replaced=replaced,
            last_change=res.last_change,
            input_slack=self._input_slack(useq) if self._n_in_slack else self._no_slack,
        )

    def _input_slack(self, useq: np.ndarray) -> np.ndarray:
        """Per input, the largest violation of this step's input bounds by ``useq`` (the
        slack of the soft input bounds at the optimum)."""
        lo, hi = self._step_bounds_h or (self._u_lo_h, self._u_hi_h)
        if lo is None or hi is None:
            lo, hi = self.u_min[None, :], self.u_max[None, :]
        viol = np.maximum(lo - useq, useq - hi).max(axis=0)
        return np.maximum(viol, 0.0)

    def _prepare(self, y, w, x, u_base, y_min, y_max, u_min, u_max, d) -> tuple[Any, ...]:
        """Measurements, disturbance prediction, reference, base sequence and bounds of a
        step (updates the model state of the realigned structure and the disturbance
        filters)."""
        ny, nu = self.ny, self.nu
        y_arr = np.asarray(y, dtype=float).reshape(-1) if np.ndim(y) else np.array([float(y)])
        if y_arr.size != ny:
            raise MeasurementError(f"y must have {ny} entries (got shape {np.shape(y)})")
        replaced = False

        # ---------------------------------------------- model state and disturbance
        if self.structure == "realigned":
            if x is None:
                raise MeasurementError(
                    "the realigned structure needs the measured plant state x in step()"
                )
            x_arr = np.asarray(x, dtype=float).reshape(-1)
            if x_arr.size != self.model.nx:
                raise MeasurementError(
                    f"x must have {self.model.nx} entries (got shape {np.shape(x)})"
                )
            if not np.isfinite(x_arr).all():
                if self.nan_policy == "raise":
                    raise MeasurementError(
                        f"x must be finite (got {x_arr.tolist()}); nan_policy='predict' replaces it"
                    )
                x_arr = np.where(np.isfinite(x_arr), x_arr, self._xm)
                replaced = True
            self._xm = x_arr.copy()
        x_model_out = self.model.output(self._xm, self._u_prev)
        D_seq = None if (d is None and not self.nd) else self._measured_disturbance(d)
        if D_seq is not None:
            x_model_out = x_model_out + self.measured_disturbance.output(self._xd, D_seq[0])  # type: ignore[union-attr]
        if not np.isfinite(y_arr).all():
            if self.nan_policy == "raise":
                raise MeasurementError(
                    f"y must be finite (got {y_arr.tolist()}); nan_policy='predict' replaces it"
                )
            y_arr = np.where(np.isfinite(y_arr), y_arr, x_model_out + self._n_prev)
            replaced = True
        n_t = y_arr - x_model_out
        self.__dict__["_n_prev"] = n_t  # hot path: past the write guard (see __setattr__)
        preds = self._predictors
        for i, pred in enumerate(preds):
            pred.update(float(n_t[i]))
        if self._constant_disturbance:  # 1/(1 - q^-1) on every output: n(t+k|t) = n(t)
            n_pred = np.repeat(n_t, self.n_rows)
        else:
            n_pred = np.empty(ny * self.n_rows)
            for i, pred in enumerate(preds):
                n_pred[i * self.n_rows : (i + 1) * self.n_rows] = pred.predict()[self.N1 - 1 :]
        if D_seq is not None:  # the measured disturbance's predicted effect joins the base
            n_pred = n_pred + self._Od @ self._xd + self._Td @ D_seq.T.reshape(-1)

        # ---------------------------------------------- reference
        R = self._reference(y_arr, w)

        # ---------------------------------------------- base input sequence
        held = False
        if u_base is not None:
            ub = np.array(u_base, dtype=float)  # a copy: results hand out read-only arrays
            if ub.ndim == 1 and nu == 1:
                ub = ub[:, None]
            if ub.shape != (self.N2, nu) or not np.isfinite(ub).all():
                raise ProblemDefinitionError(
                    f"u_base must be a finite array of shape ({self.N2}, {nu}) "
                    f"(got {np.shape(u_base)})"
                )
        elif self.base == "shifted" and self._useq_prev is not None:
            ub = np.vstack([self._useq_prev[1:], self._useq_prev[-1:]])
        else:
            ub = np.repeat(self._u_prev[None, :], self.N2, axis=0)
            held = True

        # ---------------------------------------------- output bounds for this step
        ylo, yhi = self._step_output_bounds(y_min, y_max)
        if u_min is None and u_max is None and self._step_limits is None:
            u_lo0, u_hi0 = self.u_min, self.u_max  # the common case, without a call
        else:
            u_lo0, u_hi0 = self._step_input_bounds(u_min, u_max)

        return y_arr, n_t, n_pred, R, ub, held, ylo, yhi, u_lo0, u_hi0, D_seq, replaced

    def _reference(self, y_arr: np.ndarray, w: Any) -> np.ndarray:
        """The stacked reference ``R`` (rows N1..N2, output-major) of the set-point ``w``."""
        if self._alpha_zero:
            arr = np.asarray(w, dtype=float)
            if arr.shape == (self.ny,) and np.isfinite(arr).all():
                return np.repeat(arr, self.n_rows)  # one set-point held: R = w on every row
            if arr.ndim == 0 and np.isfinite(arr):
                return np.full(self.ny * self.n_rows, float(arr))
        W = as_setpoint("w", w, self.N2, self.ny)
        return reference_trajectory(y_arr, W, self.alpha)[self.N1 - 1 :].T.reshape(-1)

    def _measured_disturbance(self, d: Any) -> np.ndarray | None:
        """This step's (N2, nd) disturbance sequence ``d(t..t+N2-1)``, or None."""
        if self.measured_disturbance is None:
            if d is not None:
                raise ProblemDefinitionError(
                    "d (measured disturbances) needs measured_disturbance declared at "
                    "construction (a LinearModel from d to the outputs)"
                )
            return None
        nd = self.nd
        if d is None:
            raise MeasurementError(
                f"the controller has {nd} measured disturbance(s): pass d=(nd,) or a "
                f"preview (n, {nd}) to step()"
            )
        arr = np.asarray(d, dtype=float)
        if arr.ndim == 0 and nd == 1:
            arr = arr.reshape(1, 1)
        elif arr.ndim == 1 and arr.size == nd:
            arr = arr[None, :]
        elif arr.ndim == 1 and nd == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != nd or arr.shape[0] == 0:
            raise MeasurementError(
                f"d must be ({nd},) or a preview (n, {nd}) (got shape {np.shape(d)})"
            )
        if not np.isfinite(arr).all():
            raise MeasurementError(f"d must be finite (got {arr.tolist()})")
        if arr.shape[0] >= self.N2:
            return arr[: self.N2]
        return np.vstack([arr, np.repeat(arr[-1:], self.N2 - arr.shape[0], axis=0)])

    def _step_input_bounds(self, u_min: Any, u_max: Any) -> tuple[np.ndarray, np.ndarray]:
        """Set this step's per-sample input limits; returns the bounds of ``u(t|t)``."""
        if u_min is None and u_max is None:
            if self._step_limits is not None:
                self._step_limits = None
                self._step_bounds_h = None
            return self.u_min, self.u_max
        if not self._u_declared:
            raise ProblemDefinitionError(
                "per-step u_min/u_max need input bounds declared at construction "
                "(pass u_min and/or u_max to the controller, -inf/inf allowed)"
            )
        N2, nu = self.N2, self.nu
        arrs = []
        for name, b, base in (
            ("u_min", u_min, self._u_lo_h if self._u_lo_h is not None else self.u_min),
            ("u_max", u_max, self._u_hi_h if self._u_hi_h is not None else self.u_max),
        ):
            if b is None:
                arrs.append(np.broadcast_to(base, (N2, nu)))
                continue
            arr = np.asarray(b, dtype=float)
            if arr.ndim == 0 or (arr.ndim == 1 and arr.size == nu):
                arr = np.broadcast_to(arr, (N2, nu))
            elif arr.ndim == 1 and nu == 1 and arr.size == N2:
                arr = arr[:, None]
            if arr.shape != (N2, nu) or np.isnan(arr).any():
                raise ProblemDefinitionError(
                    f"{name} must be ({nu},) or ({N2}, {nu}) without NaN (got shape {np.shape(b)})"
                )
            arrs.append(arr)
        lo_h, hi_h = arrs
        bad = np.argwhere(lo_h > hi_h)
        if bad.size:
            j, i = (int(k) for k in bad[0])
            raise ProblemDefinitionError(
                f"u_min must be <= u_max at every sample (sample {j}, input {i}: "
                f"{lo_h[j, i]:g} > {hi_h[j, i]:g})"
            )
        self._step_limits = self._inrows.per_sample_limits(lo_h, hi_h)
        self._step_bounds_h = (lo_h, hi_h)
        return lo_h[0].copy(), hi_h[0].copy()

    def _step_output_bounds(self, y_min: Any, y_max: Any) -> tuple[np.ndarray, np.ndarray]:
        if y_min is None and y_max is None:
            return self._ylo_default, self._yhi_default
        if not self._y_declared:
            raise ProblemDefinitionError(
                "per-step y_min/y_max need output constraints declared at construction "
                "(pass y_min and/or y_max to the controller, -inf/inf allowed)"
            )
        lo = self._ylo_default if y_min is None else self._horizon_bound("y_min", y_min)
        hi = self._yhi_default if y_max is None else self._horizon_bound("y_max", y_max)
        ok = lo <= hi  # False where either is NaN, too
        if not ok.all():
            for name, b in (("y_min", lo), ("y_max", hi)):
                if np.isnan(b).any():
                    raise ProblemDefinitionError(
                        f"{name} must not contain NaN "
                        f"(got NaN at row {int(np.flatnonzero(np.isnan(b))[0])})"
                    )
            k = int(np.flatnonzero(~ok)[0])
            raise ProblemDefinitionError(
                f"y_min must be <= y_max at every predicted sample (row {k}: {lo[k]:g} > {hi[k]:g})"
            )
        return lo, hi

    def _horizon_bound(self, name: str, b: Any) -> np.ndarray:
        """A per-step bound as a stacked (ny*n_rows,) array, output-major (NaN is caught by
        the caller's ordering check)."""
        arr = np.asarray(b, dtype=float)
        n, ny = self.n_rows, self.ny
        if arr.shape == (n, ny):
            return arr.T.reshape(-1).copy()  # a copy: last_qp() reads it after the step
        if arr.ndim == 0:
            arr = np.full((n, ny), float(arr))
        elif arr.ndim == 1 and arr.size == ny and not (ny == 1 and n != 1 and arr.size == n):
            arr = np.repeat(arr[None, :], n, axis=0)
        elif arr.ndim == 1 and ny == 1 and arr.size == n:
            arr = arr[:, None]
        if arr.shape != (n, ny):
            raise ProblemDefinitionError(
                f"{name} must be ({ny},) or ({n}, {ny}) without NaN (got shape {np.shape(b)})"
            )
        return arr.T.reshape(-1).copy()

    # ------------------------------------------------------------------ EPSAC
    def _base_response(self, ub: np.ndarray, held: bool = False) -> np.ndarray:
        """Free response of the linear model under ``ub`` (rows N1..N2, output-major).
        ``held``: every row of ``ub`` is ``ub[0]``."""
        if held:
            return self._O @ self._xm + self._S_hold @ ub[0]
        return self._O @ self._xm + self._forced_rows(ub)

    def _forced_rows(self, ub: np.ndarray) -> np.ndarray:
        """``T vec(ub)`` on the predicted rows, reused while ``ub`` repeats (a feed-forward
        or zero base sequence is often the same from step to step)."""
        last = self._forced_last
        if last is not None and (last[0] == ub).all():
            return last[1]
        if self._forced is not None:
            out = self._forced(ub)[self._rows]
        else:
            out = self._T @ ub.T.reshape(-1)
        out.flags.writeable = False
        self.__dict__["_forced_last"] = (ub.copy(), out)  # past the write guard
        return out

    def _solve_linearised(
        self, ub, e, ybase, ylo, yhi, *, G: np.ndarray | None = None
    ) -> nepsac.LinearisedStep:
        """The linear EPSAC problem about ``ub`` for NEPSAC (``G`` about ``ub`` first)."""
        if G is not None:
            self._set_G(G)
        return nepsac.LinearisedStep(*self._solve_moves(ub, e, ybase, ylo, yhi))

    def _solve_moves(self, ub, e, ybase, ylo, yhi) -> tuple[Any, ...]:
        """``(U, slack, status, text, qp_iterations)``: least squares or the QP about ``ub``."""
        if self.mode == "clipping" or not self._constrained:
            return self._K @ e, self._no_slack, SolveStatus.UNCONSTRAINED, "least squares", 0
        sol = self._solve_qp(ub, e, ybase, ylo, yhi)
        return (
            sol.x[: self.nU],
            sol.x[self.nU : sol.x.size - self._n_in_slack],  # a softened twin has ny more
            sol.status,
            sol.status_text,
            max(sol.iterations, 0),
        )

    def _solve_linear(self, ub, R, n_pred, ylo, yhi, held=False) -> MoveSolution:
        ybase = self._base_response(ub, held) + n_pred
        e = R - ybase
        if self.mode == "clipping" or not self._constrained:  # inline: the hot case
            U, slack, status, text, qp_iters = (
                self._K @ e,
                self._no_slack,
                SolveStatus.UNCONSTRAINED,
                "least squares",
                0,
            )
        else:
            U, slack, status, text, qp_iters = self._solve_moves(ub, e, ybase, ylo, yhi)
        useq = ub
        GU = None
        if status is SolveStatus.UNCONSTRAINED or status.ok:
            U_total = U if U.base is None else U.copy()
            moves = U if self._M_identity else self._Mfull @ U
            useq = ub + moves.reshape(self.nu, self.N2).T
            checked = self._GU
            if checked is not None and U.base is checked[0]:
                GU = checked[1]  # G U of the unconstrained-first check
            self.__dict__["_GU"] = None
        else:
            U_total = np.zeros(self.nU)
        ypred = ybase + (self.G @ U_total if GU is None else GU)
        err = R - ypred
        cost = float(err @ (self._wrow * err))
        if self.input_weight:
            cost += self.input_weight * float(U_total @ U_total)
        elif self.input_weight is None:  # a weight per input or move
            cost += float(U_total @ (self._lam_vec * U_total))
        if slack.size:
            cost += float(
                self.slack_weight[0] * (slack @ slack) + self.slack_weight[1] * slack.sum()
            )
        return MoveSolution(U_total, useq, ybase, ypred, status, text, 1, qp_iters, slack, cost)

    # ------------------------------------------------------------------ the QP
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
        G = self.G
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
            GU = self.G @ U
            self.__dict__["_GU_checked"] = GU
            y = ybase + GU
            if max((ylo - y).max(), (y - yhi).max()) > tol:
                return False
        else:
            self.__dict__["_GU_checked"] = None
        return True

    def _soft_twin(self) -> Epsac:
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

    def _solve_qp_from(self, owner: Epsac, ub, e, ybase, ylo, yhi) -> QpSolution:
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

    # ------------------------------------------------------------------ inspection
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

        return build_qp(self, y, w, **step_kwargs)

    def parametric_qp(self) -> ParametricQp:
        """The condensed QP with gradient and bounds affine in the step's numbers (see
        :func:`robust_mpc.condensed_qp.parametric_qp`)."""
        from .condensed_qp import parametric_qp

        return parametric_qp(self)

    def last_qp(self) -> dict[str, np.ndarray]:
        """The full numeric QP of the last constrained step (``H, g, A, lba, uba, lbx,
        ubx`` of ``min 0.5 z'Hz + g'z``; ``z = [U, slacks]``), all output rows included."""
        data = self._qp_data()
        if not data:
            raise ProblemDefinitionError("no constrained QP has been solved yet")
        return {k: np.array(val) for k, val in data.items()}

    # ------------------------------------------------------------------ IPOPT (nonlinear)
    def _solve_ipopt(self, ub, R, n_pred, ylo, yhi) -> MoveSolution:
        assert self._ipopt is not None
        sol = self._ipopt.solve(
            self._xm,
            ub,
            R,
            n_pred,
            ylo,
            yhi,
            bounds=self._input_bounds(ub),
            z0=self._z_prev,
            warm_start=self._useq_prev,
        )
        self._last_qp = sol.data
        self._last_parts = None
        if sol.moves.status.ok:
            self._z_prev = sol.z
        self._set_G(sol.G)
        return sol.moves
