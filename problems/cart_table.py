"""The cart-table walking problem of the paper (section 4) and the study's configurations.

Per horizontal axis: state ``[x, xdot, xddot]``, jerk input, ZMP output
``p = x - (zc/g) xddot`` (eqs. 14-15), exact ZOH at ``Ts = 5 ms``; ``N2 = 400`` (2 s),
``Nu = 10``. The model's ``zc`` is 0.41 m; the robustness plant's is 0.38 m
(:class:`CartTableParams`). The footstep plan is the paper's walk (10 steps of 0.25 m,
0.6 s cycle, 25 % double support) with COMAN's step width 0.145 m.

Configurations (:data:`CONFIGURATIONS`, one :class:`Configuration` each; the names are the
keys of the study's ``metrics.json``):

* ``paper/...``: exactly as published: last applied input held as ``u_base``, the paper's
  moves (``EpsacMoves(10)``: 9 pulses, the last move held), ``alpha = 0``, no terminal
  term, no QP bounds; "constrained" is the per-sample eq. (16) saturation only. The
  ``.../soft-0.03`` variant adds the paper's +/-0.03 m soft ZMP bound around the
  reference over the horizon.
* ``add/...``: the paper's EPSAC with **one** addition each (shifted base, move blocking,
  Laguerre functions, terminal DCM, reference filter, preview feed-forward, support bounds
  in the QP).
* ``combo/...``: the configurations that track: preview feed-forward + support bounds
  + eq. (16), EPSAC and Robust EPSAC; move blocking + support bounds over the first 0.5 s
  + eq. (16), without feed-forward.

Every controller uses the realigned structure on the measured ``[x, xdot, xddot]`` and the
default disturbance model ``1/(1 - q^-1)``; soft ZMP rows carry the slack weights
``(1e6, 1e4)`` (quadratic, linear) per metre of violation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.cart_table import cart_table_model
from robust_mpc.walking.gait import GaitPlan, GaitTiming, GaitTrajectory, walking_plan
from robust_mpc.walking.generator import CartTableGenerator
from robust_mpc.walking.loop import WalkingResult, simulate, walking_metrics
from robust_mpc.walking.preview import PreviewGains, design_preview_controller

__all__ = [
    "CONFIGURATIONS",
    "PARAMS",
    "CartTableParams",
    "Configuration",
    "build_controller",
    "build_preview",
    "configuration",
    "gait_plan",
    "model",
    "plant_zc",
    "preview_gains",
    "run_configuration",
    "run_preview",
    "trajectory",
]


@dataclass(frozen=True)
class CartTableParams:
    """The walking problem's numbers (paper section 4 unless noted).

    Attributes
    ----------
    model_zc, plant_zc : float, COM heights of the prediction model and the robustness plant [m]
    g : float [m/s^2]
    Ts : float, sampling period [s]
    N2, Nu : int, prediction horizon and number of moves [samples]
    n_steps, step_length, step_width, step_cycle, double_support_fraction : the gait
        (step width: COMAN's hips at +/-0.0726 m, not in the paper)
    soft_bound : float, the paper's soft ZMP bound around the reference [m]
    slack_weight : (quadratic, linear) weights of the soft output rows (ours)
    preview_time, Qe, R : Kajita's preview controller (baseline and feed-forward)
    blocking_growth : float, ``MoveBlocking.spread(Nu, N2, growth=...)`` (ours, see the docs)
    laguerre_pole : float, ``Laguerre(Nu, a)`` (ours, see the docs)
    alpha : float, reference filter of the ``add/alpha`` configuration (the paper gives none)
    solver : str, QP back-end
    """

    model_zc: float = 0.41
    plant_zc: float = 0.38
    g: float = 9.81
    Ts: float = 0.005
    N2: int = 400
    Nu: int = 10
    n_steps: int = 10
    step_length: float = 0.25
    step_width: float = 0.145
    step_cycle: float = 0.6
    double_support_fraction: float = 0.25
    soft_bound: float = 0.03
    slack_weight: tuple[float, float] = (1e6, 1e4)
    preview_time: float = 1.6
    Qe: float = 1.0
    R: float = 1e-6
    blocking_growth: float = 1.7
    laguerre_pole: float = 0.98
    alpha: float = 0.9
    solver: str = "qpoases"

    def __post_init__(self) -> None:
        for name in ("model_zc", "plant_zc", "g", "Ts", "step_cycle", "soft_bound", "preview_time"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and val > 0):
                raise ProblemDefinitionError(f"{name} must be > 0 (got {val!r})")
        if not (isinstance(self.N2, int) and isinstance(self.Nu, int) and 1 <= self.Nu <= self.N2):
            raise ProblemDefinitionError(
                "N2 and Nu must be integers with 1 <= Nu <= N2 "
                f"(got Nu={self.Nu!r}, N2={self.N2!r})"
            )

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


#: the paper's values
PARAMS = CartTableParams()


def model(params: CartTableParams = PARAMS, *, zc: float | None = None, dcm_output: bool = False):
    """Prediction model (``zc = params.model_zc`` by default) as a LinearModel."""
    return cart_table_model(
        params.model_zc if zc is None else zc, params.Ts, g=params.g, dcm_output=dcm_output
    )


def plant_zc(kind: str, params: CartTableParams = PARAMS) -> float:
    """COM height of the plant: ``"nominal"`` (the model's) or ``"mismatch"`` (0.38 m)."""
    if kind == "nominal":
        return params.model_zc
    if kind == "mismatch":
        return params.plant_zc
    raise ProblemDefinitionError(f"plant must be 'nominal' or 'mismatch' (got {kind!r})")


def gait_plan(params: CartTableParams = PARAMS) -> GaitPlan:
    """The straight walk of the study."""
    timing = GaitTiming(
        step_cycle=params.step_cycle, double_support_fraction=params.double_support_fraction
    )
    return walking_plan(
        params.n_steps, step_length=params.step_length, step_width=params.step_width, timing=timing
    )


def trajectory(params: CartTableParams = PARAMS) -> GaitTrajectory:
    """The plan sampled at ``Ts``."""
    return gait_plan(params).sample(params.Ts)


def preview_gains(params: CartTableParams = PARAMS) -> PreviewGains:
    """Kajita's preview controller on the model's ``zc``."""
    return design_preview_controller(
        params.model_zc,
        params.Ts,
        Qe=params.Qe,
        R=params.R,
        preview_time=params.preview_time,
        g=params.g,
    )


@dataclass(frozen=True)
class Configuration:
    """One EPSAC walking configuration.

    Attributes
    ----------
    name : key in the study's metrics
    kind : ``"epsac"`` or ``"robust-epsac"`` (affine eq. 12 map; needs the paper's moves), as
        ``generator.kind`` of the walk spec
    parameterization : ``"epsac"`` (the paper's moves), ``"blocking"`` or ``"laguerre"``
    base, saturation, zmp_bounds, terminal : as
        :class:`~robust_mpc.walking.generator.CartTableGenerator`
    alpha : reference filter (0 = the reference itself)
    bound_rows : bound only the first predicted ZMP samples (None: all N2)
    structure : ``"realigned"`` or ``"independent"``
    description : one line for the docs
    """

    name: str
    kind: str = "epsac"
    parameterization: str = "epsac"
    base: str = "hold"
    saturation: str = "none"
    zmp_bounds: str = "none"
    terminal: str = "none"
    alpha: float = 0.0
    bound_rows: int | None = None
    structure: str = "realigned"
    description: str = ""
    tags: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.kind not in ("epsac", "robust-epsac"):
            raise ProblemDefinitionError(
                f"kind must be 'epsac' or 'robust-epsac' (got {self.kind!r})"
            )
        if self.parameterization not in ("epsac", "blocking", "laguerre"):
            raise ProblemDefinitionError(
                "parameterization must be 'epsac', 'blocking' or 'laguerre' "
                f"(got {self.parameterization!r})"
            )
        if self.kind == "robust-epsac" and self.parameterization != "epsac":
            raise ProblemDefinitionError(
                "kind='robust-epsac' (the eq. 12 map) needs parameterization='epsac' "
                f"(got parameterization={self.parameterization!r})"
            )


_P = Configuration
#: the study's configurations (metrics.json keys = names)
CONFIGURATIONS: tuple[Configuration, ...] = (
    _P(
        "paper/epsac/unconstrained",
        description="paper: EPSAC, hold base, 10 moves, no constraint",
        tags=("paper",),
    ),
    _P(
        "paper/epsac/constrained",
        saturation="eq16",
        description="paper: EPSAC + eq. (16) saturation",
        tags=("paper",),
    ),
    _P(
        "paper/robust/unconstrained",
        kind="robust-epsac",
        description="paper: Robust EPSAC, no constraint",
        tags=("paper",),
    ),
    _P(
        "paper/robust/constrained",
        kind="robust-epsac",
        saturation="eq16",
        description="paper: Robust EPSAC + eq. (16) saturation",
        tags=("paper",),
    ),
    _P(
        "paper/epsac/constrained/soft-0.03",
        saturation="eq16",
        zmp_bounds="reference",
        description=(
            "paper EPSAC + eq. (16) + soft +/-0.03 m ZMP bound around the reference in the QP"
        ),
        tags=("paper",),
    ),
    _P(
        "paper/robust/constrained/soft-0.03",
        kind="robust-epsac",
        saturation="eq16",
        zmp_bounds="reference",
        description="paper Robust EPSAC + eq. (16) + soft +/-0.03 m bound in the QP",
        tags=("paper",),
    ),
    _P(
        "add/shifted-base",
        base="shifted",
        description="paper EPSAC + shifted previous optimal sequence as u_base",
    ),
    _P(
        "add/move-blocking",
        parameterization="blocking",
        description="paper EPSAC + 10 blocks spread over the horizon",
    ),
    _P(
        "add/laguerre",
        parameterization="laguerre",
        description="paper EPSAC + 10 Laguerre functions",
    ),
    _P(
        "add/terminal-dcm", terminal="dcm", description="paper EPSAC + terminal DCM row (soft, 1e6)"
    ),
    _P("add/alpha", alpha=0.9, description="paper EPSAC + reference filter alpha = 0.9"),
    _P(
        "add/preview-feedforward",
        base="preview",
        description="paper EPSAC + preview-control roll-out as u_base",
    ),
    _P(
        "add/support-bounds",
        zmp_bounds="support",
        description="paper EPSAC + soft support bounds over the horizon",
    ),
    _P(
        "add/move-blocking+terminal-dcm",
        parameterization="blocking",
        terminal="dcm",
        description="move blocking + terminal DCM row",
    ),
    _P(
        "add/support-bounds-0.5s",
        zmp_bounds="support",
        bound_rows=100,
        description="paper EPSAC + soft support bounds over the first 0.5 s",
    ),
    _P(
        "combo/blocking+bounds",
        parameterization="blocking",
        zmp_bounds="support",
        description="move blocking + soft support bounds over the whole horizon",
        tags=("combo",),
    ),
    _P(
        "combo/blocking+bounds-0.5s+eq16",
        parameterization="blocking",
        zmp_bounds="support",
        bound_rows=100,
        saturation="eq16",
        description=(
            "move blocking + soft support bounds over the first 0.5 s + eq. (16), no feed-forward"
        ),
        tags=("combo", "best"),
    ),
    _P(
        "combo/feedforward+bounds+eq16",
        base="preview",
        zmp_bounds="support",
        saturation="eq16",
        description="preview u_base + paper moves + support bounds + eq. (16)",
        tags=("combo", "best"),
    ),
    _P(
        "combo/robust/feedforward+bounds+eq16",
        kind="robust-epsac",
        base="preview",
        zmp_bounds="support",
        saturation="eq16",
        description="Robust EPSAC + preview u_base + support bounds + eq. (16)",
        tags=("combo", "best"),
    ),
    _P(
        "combo/feedforward+bounds+eq16/independent",
        base="preview",
        zmp_bounds="support",
        saturation="eq16",
        structure="independent",
        description="as combo/feedforward+bounds+eq16 with the independent model",
        tags=("combo",),
    ),
)


def configuration(name: str) -> Configuration:
    """The configuration called ``name``."""
    for c in CONFIGURATIONS:
        if c.name == name:
            return c
    raise ProblemDefinitionError(
        f"unknown configuration {name!r}; known: {', '.join(c.name for c in CONFIGURATIONS)}"
    )


def build_controller(
    cfg: Configuration,
    params: CartTableParams = PARAMS,
    *,
    solver: str | None = None,
    unconstrained_first: bool = True,
    **epsac_kw: Any,
) -> CartTableGenerator:
    """The two-axis generator of a configuration.

    Parameters
    ----------
    cfg : Configuration
    params : CartTableParams
    solver : QP back-end (default ``params.solver``)
    unconstrained_first : skip the back-end when the unconstrained optimum is feasible (exact)
    **epsac_kw : extra keyword arguments of the two Epsac controllers
    """
    return CartTableGenerator(
        params.model_zc,
        params.Ts,
        kind=cfg.kind,
        base=cfg.base,
        zmp_bounds=cfg.zmp_bounds,
        bound_constraints="soft",
        bound_margin=params.soft_bound,
        bound_rows=cfg.bound_rows,
        saturation=cfg.saturation,
        terminal=cfg.terminal,
        N2=params.N2,
        Nu=params.Nu,
        parameterization=cfg.parameterization,
        blocking_growth=params.blocking_growth,
        laguerre_pole=params.laguerre_pole,
        alpha=cfg.alpha,
        structure=cfg.structure,
        solver=solver or params.solver,
        unconstrained_first=unconstrained_first,
        slack_weight=params.slack_weight,
        preview_time=params.preview_time,
        Qe=params.Qe,
        R=params.R,
        g=params.g,
        epsac_options=epsac_kw,
    )


def build_preview(params: CartTableParams = PARAMS) -> CartTableGenerator:
    """Kajita's preview control on the model's ``zc`` as a generator (the baseline)."""
    return CartTableGenerator(
        params.model_zc,
        params.Ts,
        kind="preview",
        saturation="none",
        preview_time=params.preview_time,
        Qe=params.Qe,
        R=params.R,
        g=params.g,
    )


def run_configuration(
    cfg: Configuration,
    plant: str = "nominal",
    params: CartTableParams = PARAMS,
    *,
    n_samples: int | None = None,
    controller: CartTableGenerator | None = None,
    **build_kw: Any,
) -> tuple[WalkingResult, dict[str, Any], CartTableGenerator]:
    """Closed loop of one configuration on the ``"nominal"`` or ``"mismatch"`` plant
    (``controller``: a prebuilt :func:`build_controller` of ``cfg`` to reuse; it is reset).

    Returns
    -------
    (WalkingResult, metrics dict, the generator)
    """
    zc_p = plant_zc(plant, params)
    ctrl = build_controller(cfg, params, **build_kw) if controller is None else controller
    plan = gait_plan(params)
    ref = plan.reference(params.Ts)
    res = simulate(ctrl, ref, plant_zc=zc_p, n_samples=n_samples)
    met = walking_metrics(res, plan)
    met.update(
        {
            "configuration": cfg.name,
            "plant": plant,
            "plant_zc_m": zc_p,
            "model_zc_m": params.model_zc,
            "description": cfg.description,
            "kind": cfg.kind,
            "parameterization": cfg.parameterization,
            "base": cfg.base,
            "saturation": cfg.saturation,
            "zmp_bounds": cfg.zmp_bounds,
            "terminal": cfg.terminal,
            "alpha": cfg.alpha,
            "structure": cfg.structure,
            "bound_rows": cfg.bound_rows,
            "fallback_steps": res.status_counts.get("failed", 0)
            + res.status_counts.get("infeasible", 0)
            + res.status_counts.get("max_iterations", 0),
            "completed": res.t.shape[0] == (n_samples or ref.n_samples),
        }
    )
    return res, met, ctrl


def run_preview(
    plant: str = "nominal", params: CartTableParams = PARAMS, *, n_samples: int | None = None
) -> tuple[WalkingResult, dict[str, Any]]:
    """Kajita's preview control on the same plan and plant (the baseline)."""
    plan = gait_plan(params)
    res = simulate(
        build_preview(params),
        plan.reference(params.Ts),
        plant_zc=plant_zc(plant, params),
        n_samples=n_samples,
    )
    met = walking_metrics(res, plan)
    met.update(
        {
            "configuration": "preview",
            "plant": plant,
            "plant_zc_m": plant_zc(plant, params),
            "model_zc_m": params.model_zc,
            "description": "Kajita 2003 preview control (Qe 1, R 1e-6, 1.6 s preview)",
        }
    )
    return res, met


def with_params(**changes: Any) -> CartTableParams:
    """``PARAMS`` with some fields changed."""
    return replace(PARAMS, **changes)


__all__.append("with_params")
