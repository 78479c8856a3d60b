"""The validated, frozen tuning of an EPSAC controller: :class:`EpsacSpec`.

``EpsacSpec(N2=20, Nu=2, u_min=-1, u_max=1)`` checks every value on its own at
construction (ranges, choices, types, shapes that do not depend on the model);
:meth:`robust_mpc.Epsac.from_spec` then checks the sizes against the model (``ny``,
``nu``, ``nx``) and builds the controller. :meth:`robust_mpc.Epsac.retune` derives a new
spec with :func:`dataclasses.replace`, so that a retuned controller is validated exactly
like a new one.

Array-valued fields are stored as read-only NumPy arrays; a scalar stays a 0-d array and
is broadcast to every output or input by the controller.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _validation as v
from .disturbance import DisturbanceModel
from .exceptions import ProblemDefinitionError
from .models import LinearModel
from .prediction import InputParameterization
from .qp import BACKENDS, get_backend

__all__ = ["EpsacSpec", "FIXED_AFTER_CONSTRUCTION"]

#: the spec fields that :meth:`robust_mpc.Epsac.retune` refuses to change (with the reason)
FIXED_AFTER_CONSTRUCTION: dict[str, str] = {
    "N1": "the prediction window sizes G, the rows and the QP",
    "N2": "the prediction window sizes G, the rows and the QP",
    "Nu": "the number of moves sizes the QP",
    "parameterization": "the move basis sizes G and the QP",
    "structure": "the model state is kept or realigned from the first step",
    "disturbance": "the disturbance predictors hold the past; build a new controller",
    "measured_disturbance": "its state holds the past; build a new controller",
    "u0": "the initial input acts at reset: use reset(u0=...)",
    "x0": "the initial state acts at reset: use reset(x0=...)",
}


def _frozen_array(
    name: str, value: Any, *, allow_inf: bool = False, max_ndim: int = 1
) -> np.ndarray:
    """A read-only float array of at most ``max_ndim`` dimensions (no NaN; inf if allowed)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(f"{name} must be numeric (got {v._short(value)})") from exc
    if arr.ndim > max_ndim:
        want = "a scalar or a vector" if max_ndim == 1 else f"at most {max_ndim}-D"
        raise ProblemDefinitionError(f"{name} must be {want} (got an array of shape {arr.shape})")
    if arr.size == 0:
        raise ProblemDefinitionError(f"{name} must not be empty (got shape {arr.shape})")
    if np.isnan(arr).any() or (not allow_inf and not np.isfinite(arr).all()):
        what = "must not contain NaN" if allow_inf else "must contain only finite numbers"
        raise ProblemDefinitionError(f"{name} {what} (got {v._short(value)})")
    arr.flags.writeable = False
    return arr


def _optional_bound(name: str, value: Any) -> np.ndarray | None:
    return None if value is None else _frozen_array(name, value, allow_inf=True, max_ndim=2)


def _weight_pair(name: str, value: Any) -> tuple[float, float]:
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        raise ProblemDefinitionError(f"{name} must be a pair (quadratic, linear) (got {value!r})")
    return (v.positive_float(f"{name}[0]", value[0]), v.nonneg_float(f"{name}[1]", value[1]))


@dataclass(frozen=True, eq=False)
class EpsacSpec:
    """Everything that defines an EPSAC controller except its model.

    Units: outputs, inputs and disturbances are in the model's units; horizons in samples
    of the model's sampling period ``Ts``; weights multiply squared errors in those units.

    Attributes
    ----------
    N2 : int
        last predicted sample, the prediction horizon [samples], ``N2 >= N1``.
    Nu : int
        number of optimised moves per input, the control horizon [samples],
        ``1 <= Nu <= N2 - N1 + 1``; ignored when ``parameterization`` is given.
    N1 : int
        first predicted sample [samples], ``>= 1``.
    alpha : float or (ny,)
        reference filter constant(s) in [0, 1) [-].
    output_weights : (ny,), optional
        weight of each output's squared tracking error, > 0 [1/output unit^2]; default 1.
    input_weight : float, (nu,) or (Nu, nu)
        weight of the squared moves ``U`` [1/input unit^2], >= 0: one number, one per
        input, or a profile per move and input.
    terminal_weight : float or (ny,)
        extra weight on the squared error of the last predicted sample ``y(t+N2|t)``,
        >= 0 [1/output unit^2] (0: none). EPSAC predicts outputs, not the plant state, so
        the terminal cost is on the output error.
    u_min, u_max : float, (nu,) or (N2, nu), optional
        input bounds [input unit]; a (N2, nu) array varies over the horizon
        (row ``j`` bounds ``u(t+j|t)``); ``-inf``/``inf`` allowed.
    du_min, du_max : float or (nu,), optional
        bounds on ``u(t+j) - u(t+j-1)`` [input unit per sample].
    input_constraints : {"hard", "soft"}
        ``"soft"`` relaxes ``u_min``/``u_max`` with one slack per input weighted by
        ``input_slack_weight``; rate bounds stay hard.
    input_slack_weight : (float, float)
        (quadratic, linear) weights of the input slacks [1/input unit^2, 1/input unit].
    y_min, y_max : float or (ny,), optional
        output bounds over the horizon [output unit]; per-step bounds can be given to
        :meth:`~robust_mpc.Epsac.step` when they are declared here.
    output_constraints : {"soft", "hard"}
        soft output bounds add one slack per output, weighted by ``slack_weight``.
    slack_weight : (float, float)
        (quadratic, linear) weights of the output slacks.
    mode : {"constrained", "clipping"}
        constrained QP, or the unconstrained law with the applied input saturated.
    solver : str
        QP back-end (a name of :data:`robust_mpc.qp.BACKENDS`) or ``"ipopt"``
        (nonlinear models only).
    solver_options : dict
        extra back-end options.
    base : {"hold", "shifted"}
        base input sequence: last input held, or the previous optimum shifted.
    disturbance : DisturbanceModel or sequence of ny, optional
        ``C/D`` noise model per output (default ``1/(1 - q^-1)``).
    structure : {"independent", "realigned"}
        parallel model, or realigned on the measured plant state.
    parameterization : InputParameterization, optional
        move basis (default the paper's moves with ``Nu``).
    measured_disturbance : LinearModel, optional
        the channel from the measured disturbances ``d`` (``nu`` of this model) to the
        outputs (same ``ny`` and ``Ts`` as the controller's model); ``step(..., d=...)``
        then takes the measured values and an optional preview (feed-forward).
    nepsac_tol : float
        NEPSAC stops when ``max |U| <= nepsac_tol`` [input unit], > 0.
    nepsac_max_iter : int
        NEPSAC iteration limit, >= 1.
    on_infeasible : {"raise", "soften", "fallback"}
        what an infeasible hard-constrained step does.
    on_failure : {"raise", "fallback"}
        what another solver failure does.
    nan_policy : {"raise", "predict"}
        what a non-finite measurement does.
    screening : bool
        row generation for the output rows (exact).
    unconstrained_first : bool
        try the least-squares optimum before calling the back-end (exact).
    u0 : float or (nu,)
        input assumed applied before the first step [input unit].
    x0 : (nx,), optional
        initial model state (default zeros).
    """

    N2: int
    Nu: int = 1
    N1: int = 1
    alpha: Any = 0.0
    output_weights: Any = None
    input_weight: Any = 0.0
    terminal_weight: Any = 0.0
    u_min: Any = None
    u_max: Any = None
    du_min: Any = None
    du_max: Any = None
    input_constraints: str = "hard"
    input_slack_weight: tuple[float, float] = (1e6, 1e4)
    y_min: Any = None
    y_max: Any = None
    output_constraints: str = "soft"
    slack_weight: tuple[float, float] = (1e6, 1e4)
    mode: str = "constrained"
    solver: str = "qpoases"
    solver_options: dict[str, Any] = field(default_factory=dict)
    base: str = "hold"
    disturbance: DisturbanceModel | Sequence[DisturbanceModel] | None = None
    structure: str = "independent"
    parameterization: InputParameterization | None = None
    measured_disturbance: LinearModel | None = None
    nepsac_tol: float = 1e-8
    nepsac_max_iter: int = 20
    on_infeasible: str = "raise"
    on_failure: str = "raise"
    nan_policy: str = "raise"
    screening: bool = True
    unconstrained_first: bool = True
    u0: Any = 0.0
    x0: Any = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        N1 = v.integer("N1", self.N1, minimum=1)
        N2 = v.integer("N2", self.N2, minimum=N1)
        put(self, "N1", N1)
        put(self, "N2", N2)
        par = self.parameterization
        if par is None:
            n_free = N2 - N1 + 1
            Nu = self.Nu
            if (
                isinstance(Nu, bool)
                or not isinstance(Nu, (int, np.integer))
                or not 1 <= Nu <= n_free
            ):
                raise ProblemDefinitionError(
                    "control horizon must satisfy 1 <= Nu <= N2 - N1 + 1 "
                    f"(got Nu={Nu!r}, N1={N1}, N2={N2})"
                )
            put(self, "Nu", int(Nu))
        elif not isinstance(par, InputParameterization):
            raise ProblemDefinitionError(
                f"parameterization must be an InputParameterization (got {type(par).__name__})"
            )
        else:
            put(self, "Nu", int(par.Nu))
        alpha = _frozen_array("alpha", self.alpha)
        if np.any(alpha < 0) or np.any(alpha >= 1):
            raise ProblemDefinitionError(f"alpha must lie in [0, 1) (got {alpha.tolist()})")
        put(self, "alpha", alpha)
        if self.output_weights is not None:
            q = _frozen_array("output_weights", self.output_weights)
            if np.any(q <= 0):
                raise ProblemDefinitionError(f"output_weights must be > 0 (got {q.tolist()})")
            put(self, "output_weights", q)
        lam = _frozen_array("input_weight", self.input_weight, max_ndim=2)
        if np.any(lam < 0):
            raise ProblemDefinitionError(
                f"input_weight must be a finite number >= 0 per entry (got {lam.tolist()})"
            )
        if lam.ndim == 2 and lam.shape[0] != self.Nu:
            raise ProblemDefinitionError(
                f"input_weight as a profile must have shape (Nu, nu) = ({self.Nu}, nu) "
                f"(got shape {lam.shape})"
            )
        put(self, "input_weight", lam)
        tw = _frozen_array("terminal_weight", self.terminal_weight)
        if np.any(tw < 0):
            raise ProblemDefinitionError(
                f"terminal_weight must be a finite number >= 0 per output (got {tw.tolist()})"
            )
        put(self, "terminal_weight", tw)
        for name in ("u_min", "u_max"):
            b = _optional_bound(name, getattr(self, name))
            if b is not None and b.ndim == 2 and b.shape[0] != N2:
                raise ProblemDefinitionError(
                    f"{name} over the horizon must have shape (N2, nu) = ({N2}, nu) "
                    f"(got shape {b.shape})"
                )
            put(self, name, b)
        for name in ("du_min", "du_max", "y_min", "y_max"):
            b = _optional_bound(name, getattr(self, name))
            if b is not None and b.ndim > 1:
                raise ProblemDefinitionError(
                    f"{name} must be a scalar or a vector (got an array of shape {b.shape})"
                )
            put(self, name, b)
        put(
            self,
            "input_constraints",
            v.choice("input_constraints", self.input_constraints, ("hard", "soft")),
        )
        put(self, "input_slack_weight", _weight_pair("input_slack_weight", self.input_slack_weight))
        put(
            self,
            "output_constraints",
            v.choice("output_constraints", self.output_constraints, ("soft", "hard")),
        )
        put(self, "slack_weight", _weight_pair("slack_weight", self.slack_weight))
        put(self, "mode", v.choice("mode", self.mode, ("constrained", "clipping")))
        if not isinstance(self.solver, str):
            raise ProblemDefinitionError(f"solver must be a name (got {self.solver!r})")
        if self.solver != "ipopt" and self.solver not in BACKENDS:
            get_backend(self.solver)  # raises SolverNotAvailableError naming the back-ends
        put(self, "solver", str(self.solver))
        if not isinstance(self.solver_options, dict):
            raise ProblemDefinitionError(
                f"solver_options must be a dict (got {type(self.solver_options).__name__})"
            )
        put(self, "solver_options", dict(self.solver_options))
        put(self, "base", v.choice("base", self.base, ("hold", "shifted")))
        put(self, "structure", v.choice("structure", self.structure, ("independent", "realigned")))
        dist = self.disturbance
        if dist is not None and not isinstance(dist, DisturbanceModel):
            dist = tuple(dist) if isinstance(dist, (list, tuple)) else dist
            if not (isinstance(dist, tuple) and all(isinstance(d, DisturbanceModel) for d in dist)):
                raise ProblemDefinitionError(
                    "disturbance must be a DisturbanceModel or a sequence of them "
                    f"(got {self.disturbance!r})"
                )
            put(self, "disturbance", dist)
        md = self.measured_disturbance
        if md is not None and not isinstance(md, LinearModel):
            raise ProblemDefinitionError(
                f"measured_disturbance must be a LinearModel (got {type(md).__name__})"
            )
        put(self, "nepsac_tol", v.positive_float("nepsac_tol", self.nepsac_tol))
        put(self, "nepsac_max_iter", v.integer("nepsac_max_iter", self.nepsac_max_iter, minimum=1))
        put(
            self,
            "on_infeasible",
            v.choice("on_infeasible", self.on_infeasible, ("raise", "soften", "fallback")),
        )
        put(self, "on_failure", v.choice("on_failure", self.on_failure, ("raise", "fallback")))
        put(self, "nan_policy", v.choice("nan_policy", self.nan_policy, ("raise", "predict")))
        for name in ("screening", "unconstrained_first"):
            val = getattr(self, name)
            if not isinstance(val, (bool, np.bool_)):
                raise ProblemDefinitionError(f"{name} must be a bool (got {val!r})")
            put(self, name, bool(val))
        put(self, "u0", _frozen_array("u0", self.u0))
        if self.x0 is not None:
            put(self, "x0", _frozen_array("x0", self.x0))

    def replace(self, **changes: Any) -> EpsacSpec:
        """A new spec with ``changes`` (validated like a new one)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ProblemDefinitionError(
                f"unknown EpsacSpec field(s) {', '.join(map(repr, unknown))}; "
                f"the fields are {', '.join(f.name for f in dataclasses.fields(self))}"
            )
        return dataclasses.replace(self, **changes)

    def options(self) -> dict[str, Any]:
        """The keyword arguments of :class:`~robust_mpc.Epsac` after ``model, N2, Nu, N1``."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("N1", "N2", "Nu")
        }
