"""EPSAC, NEPSAC and Robust EPSAC controllers.

The tuning is an :class:`~robust_mpc.EpsacSpec` (frozen, validated): ``Epsac(model, N2,
Nu, **options)`` builds one from its keyword arguments, :meth:`Epsac.from_spec` takes one,
:attr:`Epsac.spec` returns it. A built controller refuses attribute writes;
:meth:`Epsac.retune` changes the tuning (rebuilding what depends on it, keeping the state)
or says why a field cannot change. The condensed QP of a step is available as data from
:mod:`robust_mpc.condensed_qp` (:meth:`Epsac.build_qp`, :meth:`Epsac.parametric_qp`); the
NEPSAC iteration and IPOPT live in :mod:`robust_mpc.nepsac`.

The class is assembled from parts in their own modules (:mod:`robust_mpc._epsac_state`):
:class:`~robust_mpc.epsac_structure.EpsacStructure` (what is fixed between steps, and the
cost about ``G``), :class:`~robust_mpc.step_inputs.StepInputs` (a step's measurements,
disturbance prediction, reference, base sequence and bounds) and
:class:`~robust_mpc.step_qp.StepQp` (the constrained QP of a step); this module keeps
construction, tuning (:meth:`Epsac.retune`), state and the step itself.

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
from typing import Any, TypeVar

import numpy as np

from . import _validation as v
from . import nepsac
from ._solution import MoveSolution
from .blas import single_threaded
from .disturbance import DisturbanceModel
from .epsac_spec import FIXED_AFTER_CONSTRUCTION, EpsacSpec
from .epsac_structure import EpsacStructure
from .exceptions import InfeasibleProblemError, ProblemDefinitionError, SolverError
from .models import LinearModel, NonlinearModel
from .prediction import InputParameterization
from .qp import SolveStatus
from .results import StepResult
from .step_cost import StepCost
from .step_inputs import StepInputs
from .step_qp import StepQp

__all__ = ["Epsac"]

_E = TypeVar("_E", bound="Epsac")

_SOFT_DEFAULT = (1e6, 1e4)  # (quadratic, linear) slack weights


class Epsac(EpsacStructure, StepInputs, StepQp):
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
        base_response: Any = None,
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
        base_response : (ny*(N2-N1+1),) optional, the model's forced response to ``u_base``
            over the predicted rows, output-major: ``T vec(u_base)`` from a zero state,
            without the free response of the state and without the disturbance. A caller
            that has it already (the walking generator filters both of its axes in one
            pass) saves its computation; the step is the same as without it. Needs
            ``u_base`` and a linear model.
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
        forced = None if base_response is None else self._given_response(base_response, u_base)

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
            res = self._solve_linear(ub, R, n_pred, ylo, yhi, held, forced)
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

    def _given_response(self, base_response: Any, u_base: Any) -> np.ndarray:
        """The checked ``base_response`` of :meth:`step`."""
        if u_base is None or self.nonlinear:
            raise ProblemDefinitionError(
                "base_response needs u_base and a linear model (got "
                f"{'no u_base' if u_base is None else 'a nonlinear model'})"
            )
        n = self.ny * self.n_rows
        arr = base_response
        if type(arr) is not np.ndarray or arr.dtype != np.float64:
            arr = np.asarray(arr, dtype=float)
        if arr.shape != (n,) or not np.isfinite(arr).all():
            raise ProblemDefinitionError(
                f"base_response must be a finite array of shape ({n},) "
                f"(got {'a non-finite array' if arr.shape == (n,) else np.shape(base_response)})"
            )
        return arr

    def _solve_linear(self, ub, R, n_pred, ylo, yhi, held=False, forced=None) -> MoveSolution:
        if forced is None:
            ybase = self._base_response(ub, held) + n_pred
        else:  # the caller's T vec(ub)
            ybase = (self._O @ self._xm + forced) + n_pred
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
