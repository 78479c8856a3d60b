"""The attributes of a built EPSAC controller (internal).

:class:`~robust_mpc.Epsac` is assembled from parts that each own one job and live in
their own module: :class:`~robust_mpc.epsac_structure.EpsacStructure` (what is fixed
between steps: sizes, weights, bounds, the prediction matrices, the QP's structure and
the cost about ``G``), :class:`~robust_mpc.step_inputs.StepInputs` (a step's
measurements, disturbance prediction, reference, base sequence and per-step bounds) and
:class:`~robust_mpc.step_qp.StepQp` (the condensed QP of a step: its numbers, the
unconstrained-first shortcut, screening, the softened twin, inspection), while
:class:`~robust_mpc.Epsac` itself keeps construction, tuning, state and the step. They
share the attributes declared here (annotations only: the values are set by
:meth:`EpsacStructure._build` and :meth:`Epsac.reset`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from . import nepsac
    from .disturbance import DisturbanceModel, DisturbancePredictor
    from .epsac_spec import EpsacSpec
    from .input_rows import InputRows
    from .models import LinearModel, NonlinearModel
    from .prediction import ForcedResponse, InputParameterization
    from .screened_qp import ScreenedQp
    from .step_cost import StepCost

__all__ = ["EpsacState"]


class EpsacState:
    """Annotations of the controller's attributes (see the module docstring)."""

    # ------------------------------------------------------------ tuning (from the spec)
    _spec: EpsacSpec
    model: LinearModel | NonlinearModel
    nonlinear: bool
    nu: int
    ny: int
    nd: int
    N1: int
    N2: int
    Nu: int
    nU: int
    n_rows: int
    M: np.ndarray
    parameterization: InputParameterization
    alpha: np.ndarray
    output_weights: np.ndarray
    input_weight: float | None
    terminal_weight: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    du_min: np.ndarray
    du_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray
    input_constraints: str
    input_slack_weight: tuple[float, float]
    output_constraints: str
    slack_weight: tuple[float, float]
    mode: str
    base: str
    structure: str
    on_infeasible: str
    on_failure: str
    nan_policy: str
    nepsac_tol: float
    nepsac_max_iter: int
    on_not_converged: str
    screening: bool
    unconstrained_first: bool
    disturbance: tuple[DisturbanceModel, ...]
    solver: str
    solver_options: dict[str, Any]
    measured_disturbance: LinearModel | None

    # ------------------------------------------------------------ derived structure
    _lam_vec: np.ndarray
    _alpha_zero: bool
    _u_declared: bool
    _u_lo_h: np.ndarray | None
    _u_hi_h: np.ndarray | None
    _y_declared: bool
    _ylo_default: np.ndarray
    _yhi_default: np.ndarray
    _feas_tol: float
    _u0: np.ndarray
    _x0: np.ndarray
    _Od: np.ndarray
    _Td: np.ndarray
    _Mfull: np.ndarray
    _M_identity: bool
    _rows: np.ndarray
    _wrow: np.ndarray
    _sqrt_w: np.ndarray
    _O: np.ndarray
    _T: np.ndarray
    _S_hold: np.ndarray
    _forced: ForcedResponse | None
    _pred_fun: Any
    _inrows: InputRows
    _n_in_slack: int
    _has_out_rows: bool
    _constrained: bool
    _n_slack: int
    _nz: int
    _n_out_rows: int
    _no_slack: np.ndarray
    _qps: ScreenedQp
    _nepsac: nepsac.NepsacProblem | None
    _ipopt: nepsac.IpoptNepsac | None

    # ------------------------------------------------------------ the cost about G
    _G: np.ndarray | None
    _Gc: np.ndarray
    _cost: StepCost
    _K: Any
    _GcTw: np.ndarray
    _Hqp: np.ndarray | None
    _A_s: np.ndarray | None
    _Ac_cache: tuple[Any, np.ndarray] | None

    # ------------------------------------------------------------ state between steps
    _xm: np.ndarray
    _u_prev: np.ndarray
    _useq_prev: np.ndarray | None
    _n_prev: np.ndarray
    _predictors: list[DisturbancePredictor]
    _constant_disturbance: bool
    _z_prev: np.ndarray
    _xd: np.ndarray
    _d_prev: np.ndarray
    _step_limits: tuple[np.ndarray, np.ndarray] | None
    _step_bounds_h: tuple[np.ndarray, np.ndarray] | None
    _forced_last: tuple[np.ndarray, np.ndarray] | None
    _GU: tuple[np.ndarray, np.ndarray | None] | None
    _GU_checked: np.ndarray | None
    _qp_soft: Any
    _last_qp: dict[str, Any] | None
    _last_parts: tuple[Any, ...] | None
