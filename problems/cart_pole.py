"""The cart-pole of the peer benchmark: balance a pole on a cart, move the cart, survive a kick.

The system
----------
A cart of mass ``M`` on a horizontal rail carries a pole: a point mass ``m`` at the tip of
a massless rod of length ``l``, hinged on the cart. State ``[x, xd, th, thd]``: cart
position [m] and velocity [m/s], pole angle from the upright [rad] (positive: leaning
towards +x) and its rate [rad/s]. Input: the horizontal force ``F`` [N] on the cart.
Outputs: the whole state (it is measured). The equations of motion (Lagrange, no friction)::

    xdd  = (F + m sin(th) (l thd^2 - g cos(th))) / (M + m sin(th)^2)
    thdd = (g sin(th) - xdd cos(th)) / l

Upright (``th = 0``) is an unstable equilibrium at every cart position.

The benchmark
-------------
* Parameters :data:`NOMINAL`: ``M = 1 kg``, ``m = 0.2 kg``, ``l = 0.5 m``, ``g = 9.81 m/s^2``.
* Sampling ``Ts = 20 ms`` (:data:`TS`), horizon ``N = 50`` samples (1 s, :data:`N`).
* Limits ``|F| <= 5 N`` (:data:`F_MAX`), ``|x| <= 1 m`` (:data:`X_MAX`).
* Plant and nonlinear prediction model: the same map, :data:`SUBSTEPS` Runge-Kutta 4 steps
  per sample (:func:`nonlinear_model`). The linear prediction model is the exact
  linearisation of that map about the upright (:func:`linear_model`).
* Scenario (:data:`SCENARIO`, 250 steps = 5 s): the cart starts at rest at 0 with the pole
  upright; the cart set-point jumps to 0.5 m at step 5; at step 125 a kick adds
  ``-1.5 rad/s`` to the pole rate (the pole then leans about 0.3 rad away, where
  ``sin(th)`` and ``cos(th)`` differ from their linearisation, and the force limit is hit).
* Cost, the same for every controller's horizon and for the closed-loop score
  (:func:`stage_cost`, :func:`closed_loop_cost`)::

      l(s, F) = Q |s - s_ref|^2 + R_F F^2,    s_ref = [x_ref, 0, 0, 0]

  with ``Q = 1`` (in SI units, on every state: the form qpmpc accepts, a scalar weight on
  the whole state) and ``R_F = 0.01 N^-2``; the horizon sums the state terms over
  ``s(t+1..t+N)`` and the input terms over ``F(t..t+N-1)``. The closed-loop score sums
  ``l(s(t+1), F(t))`` over the 250 steps. In EPSAC the input term is
  ``input_weight |U|^2`` with the base input zero (``u_base = 0``), which is exactly
  ``R_F sum F^2`` (:func:`controller`, :func:`zero_base`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from robust_mpc import Epsac, LinearModel, NonlinearModel
from robust_mpc.exceptions import ProblemDefinitionError

__all__ = [
    "CartPoleParams",
    "NOMINAL",
    "TS",
    "N",
    "F_MAX",
    "X_MAX",
    "SUBSTEPS",
    "Q",
    "R_F",
    "Scenario",
    "SCENARIO",
    "ode",
    "nonlinear_model",
    "linear_model",
    "controller",
    "zero_base",
    "stage_cost",
    "closed_loop_cost",
    "ClosedLoop",
    "run_closed_loop",
    "epsac_policy",
]


@dataclass(frozen=True)
class CartPoleParams:
    """Physical parameters of the cart-pole.

    Attributes
    ----------
    M : float, cart mass [kg].
    m : float, pole tip mass [kg] (point mass on a massless rod).
    l : float, pole length, hinge to tip mass [m].
    g : float, gravity [m/s^2].
    """

    M: float = 1.0
    m: float = 0.2
    l: float = 0.5  # noqa: E741 - the usual symbol
    g: float = 9.81

    def __post_init__(self) -> None:
        for name, val in asdict(self).items():
            if not (isinstance(val, (int, float)) and np.isfinite(val) and val > 0):
                raise ProblemDefinitionError(
                    f"CartPoleParams.{name} must be a finite number > 0 (got {val!r})"
                )


NOMINAL = CartPoleParams()
#: sampling period [s]
TS = 0.02
#: prediction horizon [samples]
N = 50
#: force bound [N]
F_MAX = 5.0
#: cart position bound [m]
X_MAX = 1.0
#: RK4 steps per sample of the plant and of the nonlinear model
SUBSTEPS = 2
#: cost weights: every state (SI units), force [1/N^2]
Q = 1.0
R_F = 0.01


@dataclass(frozen=True)
class Scenario:
    """The closed-loop scenario of the benchmark.

    Attributes
    ----------
    steps : int, closed-loop samples.
    x_ref : float, cart set-point after the change [m].
    t_ref : int, sample of the set-point change.
    t_kick : int, sample at which the kick hits (before that sample's measurement).
    kick : float, change of the pole rate by the kick [rad/s].
    """

    steps: int = 250
    x_ref: float = 0.5
    t_ref: int = 5
    t_kick: int = 125
    kick: float = -1.5

    def __post_init__(self) -> None:
        if not (isinstance(self.steps, int) and self.steps >= 1):
            raise ProblemDefinitionError(f"Scenario.steps must be an int >= 1 (got {self.steps!r})")
        for name in ("t_ref", "t_kick"):
            val = getattr(self, name)
            if not (isinstance(val, int) and val >= 0):
                raise ProblemDefinitionError(f"Scenario.{name} must be an int >= 0 (got {val!r})")
        for name in ("x_ref", "kick"):
            if not np.isfinite(getattr(self, name)):
                raise ProblemDefinitionError(
                    f"Scenario.{name} must be finite (got {getattr(self, name)!r})"
                )

    def reference(self) -> np.ndarray:
        """Cart set-point per sample (steps,) [m]."""
        r = np.zeros(self.steps)
        r[self.t_ref :] = self.x_ref
        return r


SCENARIO = Scenario()


def ode(params: CartPoleParams = NOMINAL) -> ca.Function:
    """``xdot = f(x, F)`` (module docstring) as a CasADi SX Function."""
    p = params
    s = ca.SX.sym("s", 4)
    F = ca.SX.sym("F", 1)
    xd, th, thd = s[1], s[2], s[3]
    sn, cs = ca.sin(th), ca.cos(th)
    xdd = (F + p.m * sn * (p.l * thd**2 - p.g * cs)) / (p.M + p.m * sn**2)
    thdd = (p.g * sn - xdd * cs) / p.l
    return ca.Function("cart_pole", [s, F], [ca.vertcat(xd, xdd, thd, thdd)], ["x", "u"], ["xdot"])


def nonlinear_model(
    params: CartPoleParams = NOMINAL, *, Ts: float = TS, substeps: int = SUBSTEPS
) -> NonlinearModel:
    """The cart-pole as a :class:`~robust_mpc.NonlinearModel` (RK4), outputs: the state."""
    return NonlinearModel(ode(params), nx=4, nu=1, Ts=Ts, substeps=substeps, name="cart-pole")


def linear_model(params: CartPoleParams = NOMINAL, *, Ts: float = TS) -> LinearModel:
    """The exact linearisation of :func:`nonlinear_model`'s discrete map about the upright
    (``x = 0``, ``F = 0``): deviations from it are the state itself."""
    return nonlinear_model(params, Ts=Ts).linearize(np.zeros(4), np.zeros(1))


def zero_base(n: int = N) -> np.ndarray:
    """The base input sequence ``u_base = 0`` (n, 1) with which EPSAC's input weight is
    ``R_F sum F^2``."""
    return np.zeros((n, 1))


def controller(kind: str = "epsac", *, params: CartPoleParams = NOMINAL, **options: Any) -> Epsac:
    """EPSAC on the benchmark's problem.

    Parameters
    ----------
    kind : {"epsac", "nepsac", "ipopt"}
        linear EPSAC on :func:`linear_model`; NEPSAC or IPOPT on :func:`nonlinear_model`.
    params : CartPoleParams
        parameters of the prediction model.
    **options :
        overrides of the :class:`~robust_mpc.Epsac` arguments.

    The controller uses the realigned structure (the measured state resets the model every
    sample), every sample free (``Nu = N``), output weight ``Q`` on every state, input
    weight ``R_F``, ``|F| <= F_MAX`` and the soft bound ``|x| <= X_MAX``. Call its ``step`` with
    ``u_base=zero_base()`` (as :func:`epsac_policy` does) to score the benchmark's cost.
    """
    kinds = ("epsac", "nepsac", "ipopt")
    if kind not in kinds:
        raise ProblemDefinitionError(
            f"kind must be one of {', '.join(map(repr, kinds))} (got {kind!r})"
        )
    common: dict[str, Any] = dict(
        output_weights=(Q, Q, Q, Q),
        input_weight=R_F,
        u_min=-F_MAX,
        u_max=F_MAX,
        y_min=[-X_MAX, -np.inf, -np.inf, -np.inf],
        y_max=[X_MAX, np.inf, np.inf, np.inf],
        structure="realigned",
        x0=np.zeros(4),
    )
    if kind == "ipopt":
        common["solver"] = "ipopt"
    common.update(options)
    model: LinearModel | NonlinearModel = (
        linear_model(params) if kind == "epsac" else nonlinear_model(params)
    )
    return Epsac(model, N, N, **common)


def stage_cost(x: np.ndarray, F: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """``Q |s - [x_ref, 0, 0, 0]|^2 + R_F F^2`` per sample, for states (n, 4), forces (n,)
    and cart set-points (n,)."""
    X = np.array(x, dtype=float).reshape(-1, 4)
    u = np.asarray(F, dtype=float).reshape(-1)
    X[:, 0] -= np.asarray(x_ref, dtype=float).reshape(-1)
    return Q * (X**2).sum(axis=1) + R_F * u**2


def closed_loop_cost(X: np.ndarray, U: np.ndarray, scenario: Scenario = SCENARIO) -> float:
    """The benchmark's score: ``sum_t l(x(t+1), F(t))`` with the set-point of sample ``t``,
    for states ``X`` (steps+1, 4) and forces ``U`` (steps,)."""
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float).reshape(-1)
    if X.shape != (U.size + 1, 4) or U.size != scenario.steps:
        raise ProblemDefinitionError(
            f"closed_loop_cost needs X of shape ({scenario.steps + 1}, 4) and U of "
            f"({scenario.steps},) (got {X.shape} and {U.shape})"
        )
    return float(stage_cost(X[1:], U, scenario.reference()).sum())


@dataclass(frozen=True)
class ClosedLoop:
    """One closed-loop run of the scenario.

    Attributes
    ----------
    X : (steps+1, 4) plant states (after the kick where it hits).
    U : (steps,) applied forces [N].
    times : (steps,) wall time of each policy call [s].
    cost : float, :func:`closed_loop_cost`.
    info : list of whatever the policy returned besides the force, per step.
    """

    X: np.ndarray
    U: np.ndarray
    times: np.ndarray
    cost: float
    info: list[Any]


Policy = Callable[[np.ndarray, float], tuple[float, Any]]


def run_closed_loop(
    policy: Policy,
    *,
    scenario: Scenario = SCENARIO,
    plant: NonlinearModel | None = None,
) -> ClosedLoop:
    """Run ``policy(x, x_ref) -> (F, info)`` on the RK4 plant through the scenario.

    The state is measured exactly every sample; the applied force is clipped to
    ``|F| <= F_MAX`` (a controller that keeps its bounds is not changed by it); the kick
    changes the plant's pole rate just before the measurement of sample ``t_kick``.
    """
    plant = nonlinear_model() if plant is None else plant
    ref = scenario.reference()
    X = np.zeros((scenario.steps + 1, 4))
    U = np.zeros(scenario.steps)
    times = np.zeros(scenario.steps)
    info: list[Any] = []
    for t in range(scenario.steps):
        if t == scenario.t_kick:
            X[t, 3] += scenario.kick
        t0 = time.perf_counter()
        F, extra = policy(X[t].copy(), float(ref[t]))
        times[t] = time.perf_counter() - t0
        U[t] = float(np.clip(F, -F_MAX, F_MAX))
        info.append(extra)
        X[t + 1] = plant.step(X[t], [U[t]])
    return ClosedLoop(X, U, times, closed_loop_cost(X, U, scenario), info)


def epsac_policy(ctrl: Epsac) -> Policy:
    """A :func:`run_closed_loop` policy from an EPSAC controller of :func:`controller`:
    the step with the measured state, the set-point ``[x_ref, 0, 0, 0]`` and ``u_base = 0``;
    the info is the :class:`~robust_mpc.results.StepResult`."""
    base = zero_base(ctrl.N2)

    def policy(x: np.ndarray, x_ref: float) -> tuple[float, Any]:
        res = ctrl.step(x, [x_ref, 0.0, 0.0, 0.0], x=x, u_base=base)
        return float(res.u[0]), res

    return policy
