"""The cart-pendulum of the paper (section 3.3, eq. 13, Table 1) as an EPSAC problem.

Equations (13), with ``theta`` the pendulum angle from the downward vertical::

    (M + m) xdd + b xd + m l thdd cos(th) - m l thd^2 sin(th) = F
    (I + m l^2) thdd + m g l sin(th) = -m l xdd cos(th)

Conventions of this module
--------------------------
* State ``[x, xdot, phi, phidot]`` with ``phi = theta - pi`` [rad]: ``phi = 0`` is the upright
  position at which the paper linearises ("theta = pi"). The nonlinear ODE is written in
  ``theta = pi + phi`` literally, so eq. (13) holds as printed. A positive force makes
  ``phi`` grow at first (``phi/F`` has the positive gain ``m l / q`` below).
* Input: the horizontal force ``F`` [N] on the cart.
* Outputs: ``y = [x, phi]`` (cart position [m], pendulum angle [rad]). The cart position
  tracks the set-point ``w = [x_ref, 0]``; the angle is regulated to upright. Both enter the
  cost, stacked with the weights ``output_weights`` (:data:`OUTPUT_WEIGHTS`).
* Prediction model: the linearisation about the upright equilibrium (``x`` does not enter
  the dynamics, so the linear model holds about any cart position), discretised by ZOH at
  ``Ts = 10 ms``. The plant is the nonlinear model (RK4 with ``PLANT_SUBSTEPS`` steps per
  sample).
* Prediction structure: ``"realigned"`` (state feedback: the model state is reset from the
  measured plant state every sample). The independent (parallel) model cannot hold an
  open-loop unstable plant under any mismatch; :func:`controller` accepts
  ``structure="independent"`` to show it.
* Limits: ``|F| <= 20 N`` and ``|F(t) - F(t-1)| <= 5 N`` per sample (0.5 N/ms at 10 ms),
  hard bounds over the horizon.

Linearised (``q = (M + m)(I + m l^2) - (m l)^2``)::

    xdd   = [(I + m l^2)(F - b xd) + m^2 g l^2 phi] / q
    phidd = [m l (F - b xd) + (M + m) m g l phi] / q
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from robust_mpc import Epsac, LinearModel, NonlinearModel
from robust_mpc.conditioning import model_set, parameter_box
from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.robust_epsac import RobustEpsac

__all__ = [
    "PendulumParams",
    "NOMINAL",
    "MISMATCH",
    "TS",
    "N2",
    "U_MAX",
    "DU_MAX",
    "OUTPUT_WEIGHTS",
    "ALPHA",
    "PLANT_SUBSTEPS",
    "UPRIGHT_LIMIT",
    "StudyScenario",
    "ode",
    "nonlinear_model",
    "continuous_linearisation",
    "linear_model",
    "transfer_functions",
    "plant",
    "uncertainty_set",
    "controller",
    "reference",
]


@dataclass(frozen=True)
class PendulumParams:
    """Physical parameters (Table 1 of the paper).

    Attributes
    ----------
    M : float, cart mass [kg].
    m : float, pendulum mass [kg].
    b : float, cart friction coefficient [N/(m/s)].
    l : float, distance from the pivot to the pendulum's centre of mass [m].
    I : float, pendulum moment of inertia about its centre of mass [kg m^2].
    g : float, gravity [m/s^2].
    """

    M: float = 0.5
    m: float = 0.2
    b: float = 0.1
    l: float = 0.3  # noqa: E741 - the paper's symbol
    I: float = 0.006  # noqa: E741 - the paper's symbol
    g: float = 9.81

    def __post_init__(self) -> None:
        for name, val in asdict(self).items():
            if name == "b":
                ok = np.isfinite(val) and val >= 0
            else:
                ok = np.isfinite(val) and val > 0
            if not ok:
                raise ProblemDefinitionError(
                    f"PendulumParams.{name} must be a finite number "
                    f"{'>= 0' if name == 'b' else '> 0'} (got {val!r})"
                )

    @property
    def q(self) -> float:
        """``(M + m)(I + m l^2) - (m l)^2`` [kg^2 m^2], the mass matrix's determinant upright."""
        return (self.M + self.m) * (self.I + self.m * self.l**2) - (self.m * self.l) ** 2

    def replace(self, **changes: float) -> PendulumParams:
        return replace(self, **changes)


#: Table 1
NOMINAL = PendulumParams()
#: the plant of the robustness test (Fig. 4); I, b, g keep their Table 1 values (the paper
#: does not change them)
MISMATCH = PendulumParams(M=0.9, m=0.6, l=0.4)
#: sampling period [s]
TS = 0.01
#: prediction horizon [samples]
N2 = 10
#: input bound [N]
U_MAX = 20.0
#: slew bound per sample [N] (0.5 N/ms * 10 ms)
DU_MAX = 5.0
#: cost weights of (cart position, angle); chosen once for EPSAC Nu = 1 (see docs/robust_epsac.md)
OUTPUT_WEIGHTS = (1.0, 0.01)
#: reference filter constants of (cart position, angle)
ALPHA = (0.9, 0.0)
#: output readings (see :func:`output_matrix`)
OUTPUTS = ("centre", "cart")
#: RK4 steps per sample of the nonlinear plant
PLANT_SUBSTEPS = 10
#: |phi| above this [rad] (about 34 degrees) counts as "fallen"
UPRIGHT_LIMIT = 0.6


@dataclass(frozen=True)
class StudyScenario:
    """The set-point change of the study.

    Attributes
    ----------
    x_final : float, cart set-point after the step [m].
    t_step : float, time of the step [s].
    duration : float, simulated time [s].
    """

    x_final: float = 0.2
    t_step: float = 0.1
    duration: float = 10.0

    @property
    def steps(self) -> int:
        return int(round(self.duration / TS))


def ode(params: PendulumParams = NOMINAL) -> ca.Function:
    """``xdot = f(x, F)`` of eq. (13) as a CasADi Function, state ``[x, xd, phi, phid]``."""
    p = params
    s = ca.SX.sym("s", 4)
    F = ca.SX.sym("F", 1)
    xd, phi, phid = s[1], s[2], s[3]
    th = ca.pi + phi
    c, sn = ca.cos(th), ca.sin(th)
    Mm = ca.vertcat(
        ca.horzcat(p.M + p.m, p.m * p.l * c), ca.horzcat(p.m * p.l * c, p.I + p.m * p.l**2)
    )
    rhs = ca.vertcat(F - p.b * xd + p.m * p.l * phid**2 * sn, -p.m * p.g * p.l * sn)
    acc = ca.solve(Mm, rhs)
    return ca.Function(
        "pendulum", [s, F], [ca.vertcat(xd, acc[0], phid, acc[1])], ["x", "u"], ["xdot"]
    )


def oscillation_radius(params: PendulumParams = NOMINAL) -> float:
    """``r_o = (I + m l^2) / (m l)`` [m]: distance from the pivot to the pendulum's centre of
    oscillation (0.4 m for Table 1)."""
    return (params.I + params.m * params.l**2) / (params.m * params.l)


def output_matrix(outputs: str = "centre", r_o: float | None = None) -> np.ndarray:
    """``C`` of the outputs: ``"centre"`` gives ``[x - r_o phi, phi]``, ``"cart"`` gives
    ``[x, phi]`` (``r_o`` defaults to :func:`oscillation_radius` of Table 1)."""
    if outputs not in OUTPUTS:
        raise ProblemDefinitionError(
            f"outputs must be one of {', '.join(map(repr, OUTPUTS))} (got {outputs!r})"
        )
    r = oscillation_radius(NOMINAL) if r_o is None else float(r_o)
    if outputs == "cart":
        r = 0.0
    return np.array([[1.0, 0.0, -r, 0.0], [0.0, 0.0, 1.0, 0.0]])


def _output(outputs: str, r_o: float | None) -> ca.Function:
    C = output_matrix(outputs, r_o)
    s = ca.SX.sym("s", 4)
    F = ca.SX.sym("F", 1)
    return ca.Function("y", [s, F], [ca.mtimes(ca.DM(C), s)], ["x", "u"], ["y"])


def nonlinear_model(
    params: PendulumParams = NOMINAL,
    *,
    Ts: float = TS,
    substeps: int = PLANT_SUBSTEPS,
    integrator: str = "rk4",
    outputs: str = "centre",
    r_o: float | None = None,
) -> NonlinearModel:
    """The nonlinear cart-pendulum with the outputs of :func:`output_matrix`."""
    return NonlinearModel(
        ode(params),
        _output(outputs, r_o),
        nx=4,
        nu=1,
        Ts=Ts,
        integrator=integrator,
        substeps=substeps,
        name="cart-pendulum",
    )


def continuous_linearisation(
    params: PendulumParams = NOMINAL,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Analytic ``(A, B, C, D)`` of the linearisation about upright (module docstring)."""
    p = params
    q = p.q
    J = p.I + p.m * p.l**2
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, -J * p.b / q, p.m**2 * p.g * p.l**2 / q, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, -p.m * p.l * p.b / q, (p.M + p.m) * p.m * p.g * p.l / q, 0.0],
        ]
    )
    B = np.array([[0.0], [J / q], [0.0], [p.m * p.l / q]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return A, B, C, np.zeros((2, 1))


def linear_model(
    params: PendulumParams = NOMINAL,
    *,
    Ts: float = TS,
    outputs: str = "centre",
    r_o: float | None = None,
) -> LinearModel:
    """The prediction model: the CasADi linearisation of :func:`nonlinear_model` about
    upright (``x = 0``, ``F = 0``), discretised by ZOH at ``Ts``."""
    A, B, _, D = _jacobians(params)
    C = output_matrix(outputs, r_o)
    return LinearModel.from_continuous(A, B, C, D, Ts=Ts, name="cart-pendulum linearised")


def _jacobians(params: PendulumParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    f = ode(params)
    s = ca.SX.sym("s", 4)
    F = ca.SX.sym("F", 1)
    jac = ca.Function(
        "pendulum_jacobian", [s, F], [ca.jacobian(f(s, F), s), ca.jacobian(f(s, F), F)]
    )
    A, B = (np.asarray(M, dtype=float) for M in jac(np.zeros(4), 0.0))
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return A, B, C, np.zeros((2, 1))


def transfer_functions(
    params: PendulumParams = NOMINAL,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Textbook transfer functions of the linearised cart-pendulum (``num, den`` in ``s``,
    highest power first): ``"x"`` cart position / force, ``"phi"`` angle / force."""
    p = params
    q = p.q
    J = p.I + p.m * p.l**2
    den_phi = np.array(
        [1.0, p.b * J / q, -(p.M + p.m) * p.m * p.g * p.l / q, -p.b * p.m * p.g * p.l / q]
    )
    num_phi = np.array([p.m * p.l / q, 0.0])
    den_x = np.concatenate([den_phi, [0.0]])
    num_x = np.array([J / q, 0.0, -p.m * p.g * p.l / q])
    return {"x": (num_x, den_x), "phi": (num_phi, den_phi)}


def plant(kind: str = "nominal", *, outputs: str = "centre") -> NonlinearModel:
    """The simulated plant: ``"nominal"`` (Table 1) or ``"mismatch"`` (M 0.9, m 0.6, l 0.4).
    Its outputs use the nominal ``r_o`` (they are a fixed combination of the measured
    cart position and angle)."""
    if kind == "nominal":
        return nonlinear_model(NOMINAL, outputs=outputs)
    if kind == "mismatch":
        return nonlinear_model(MISMATCH, outputs=outputs)
    raise ProblemDefinitionError(f"plant kind must be one of 'nominal', 'mismatch' (got {kind!r})")


def uncertainty_set(
    nominal: PendulumParams = NOMINAL,
    extreme: PendulumParams = MISMATCH,
    names: tuple[str, ...] = ("M", "m", "l"),
    *,
    outputs: str = "centre",
) -> list[LinearModel]:
    """Linearised models at the ``2^len(names)`` vertices of the box spanned by the
    nominal and the extreme parameter values."""
    nom = asdict(nominal)
    ext = asdict(extreme)
    bounds = {n: (min(nom[n], ext[n]), max(nom[n], ext[n])) for n in names}
    return model_set(
        lambda **p: linear_model(PendulumParams(**p), outputs=outputs), parameter_box(nom, bounds)
    )


def controller(
    kind: str = "epsac",
    Nu: int = 1,
    *,
    params: PendulumParams = NOMINAL,
    N2: int = N2,
    structure: str = "realigned",
    mode: str = "constrained",
    solver: str = "qpoases",
    output_weights: tuple[float, float] = OUTPUT_WEIGHTS,
    alpha: tuple[float, float] = ALPHA,
    uncertainty: list[LinearModel] | None = None,
    outputs: str = "centre",
    **options: Any,
) -> Epsac:
    """An EPSAC (``kind="epsac"``) or Robust EPSAC (``kind="robust"``) controller of the
    pendulum with the paper's limits, on the linearised nominal model."""
    if kind not in ("epsac", "robust"):
        raise ProblemDefinitionError(f"kind must be one of 'epsac', 'robust' (got {kind!r})")
    common: dict[str, Any] = dict(
        alpha=alpha,
        output_weights=output_weights,
        u_min=-U_MAX,
        u_max=U_MAX,
        du_min=-DU_MAX,
        du_max=DU_MAX,
        structure=structure,
        mode=mode,
        solver=solver,
        x0=np.zeros(4),
    )
    common.update(options)
    model = linear_model(params, outputs=outputs)
    if kind == "epsac":
        return Epsac(model, N2, Nu, **common)
    return RobustEpsac(model, N2, Nu, uncertainty=uncertainty, **common)


def reference(scenario: StudyScenario = StudyScenario()) -> np.ndarray:
    """Set-points ``w(t)`` (steps + N2, 2): the cart steps to ``x_final`` at ``t_step``; the
    angle set-point stays 0 (upright)."""
    n = scenario.steps + N2 + 1
    t = np.arange(n) * TS
    W = np.zeros((n, 2))
    W[t >= scenario.t_step - 1e-12, 0] = scenario.x_final
    return W


# ---------------------------------------------------------------------------- the study

#: (label, controller kind, Nu, uses the uncertainty box) of the study's controllers
STUDY_CONTROLLERS = (
    ("epsac", "epsac", 1, False),
    ("epsac", "epsac", 5, False),
    ("robust", "robust", 5, False),
    ("robust-box", "robust", 5, True),
)


def settling_time(
    t: np.ndarray, y: np.ndarray, w: float, y0: float, t_step: float, band: float = 0.02
) -> float:
    """First time after ``t_step`` from which ``|y - w| <= band |w - y0|`` for good [s]
    (``nan`` if it never settles within the run)."""
    after = t >= t_step - 1e-12
    out = np.abs(y - w) > band * abs(w - y0)
    out &= after
    if not np.any(after) or out[-1]:
        return float("nan")
    idx = np.nonzero(out)[0]
    first = np.nonzero(after)[0][0] if idx.size == 0 else idx[-1] + 1
    return float(t[first] - t_step)


def run_metrics(result: Any, scenario: StudyScenario, controller_: Epsac) -> dict[str, Any]:
    """The study's metrics of one closed-loop run (cart position = plant state 0)."""
    t = np.asarray(result.t)
    X = np.asarray(result.x)
    cart = X[1:, 0]  # cart position after each applied input, at t + Ts
    tt = t + TS
    u = np.asarray(result.u)[:, 0]
    du = np.diff(np.concatenate([[0.0], u]))
    w = scenario.x_final
    after = tt >= scenario.t_step
    err = np.where(tt >= scenario.t_step, w, 0.0) - cart
    finite = bool(np.all(np.isfinite(X)))
    upright = finite and bool(np.max(np.abs(X[:, 2])) < UPRIGHT_LIMIT)
    overshoot = (
        float(max(0.0, np.max(cart[after]) - w) / abs(w) * 100.0) if finite else float("nan")
    )
    undershoot = float(max(0.0, -np.min(cart[after])) / abs(w) * 100.0) if finite else float("nan")
    out: dict[str, Any] = {
        "settling_time_s": settling_time(tt, cart, w, 0.0, scenario.t_step)
        if upright
        else float("nan"),
        "overshoot_pct": overshoot,
        "undershoot_pct": undershoot,
        "iae_cart_m_s": float(np.sum(np.abs(err)) * TS) if finite else float("nan"),
        "final_cart_m": float(cart[-1]),
        "peak_abs_u_N": float(np.max(np.abs(u))),
        "peak_abs_du_N": float(np.max(np.abs(du))),
        "total_variation_u_N": float(np.sum(np.abs(du))),
        "u_violations": int(np.sum(np.abs(u) > U_MAX + 1e-6)),
        "du_violations": int(np.sum(np.abs(du) > DU_MAX + 1e-6)),
        "max_abs_phi_rad": float(np.max(np.abs(X[:, 2]))),
        "upright": upright,
        "fallback_steps": int(np.sum(result.flags["fallback"])),
        "structure": controller_.structure,
    }
    sqrt_w = np.repeat(np.sqrt(controller_.output_weights), controller_.n_rows)
    G = controller_.G * sqrt_w[:, None]  # the decomposed (weighted) G
    s = np.linalg.svd(G, compute_uv=False)
    out["singular_values"] = s.tolist()
    out["condition_number"] = float(s[0] / s[-1])
    if isinstance(controller_, RobustEpsac):
        out["robust_singular_values"] = controller_.robust_singular_values.tolist()
        out["robust_condition_number"] = controller_.robust_condition_number
    else:
        out["robust_singular_values"] = None
        out["robust_condition_number"] = None
    return out
