"""An exothermic continuous stirred-tank reactor (the Seborg / Henson-Seborg CSTR).

A first-order irreversible reaction ``A -> B`` in a cooled, perfectly mixed tank of
constant volume. State and outputs ``[C_A, T]``: concentration of A [mol/L] and reactor
temperature [K]. Input: the coolant temperature ``T_c`` [K]. Time in minutes::

    dC_A/dt = q/V (C_Af - C_A) - k0 exp(-E/(R T)) C_A
    dT/dt   = q/V (T_f - T) + (-dH)/(rho C_p) k0 exp(-E/(R T)) C_A + UA/(V rho C_p) (T_c - T)

Parameters (:class:`CstrParams`, Seborg, Edgar, Mellichamp, Doyle, *Process Dynamics and
Control*, and Henson & Seborg, *Nonlinear Process Control*): ``q = 100 L/min``,
``V = 100 L``, ``C_Af = 1 mol/L``, ``T_f = 350 K``, ``rho = 1000 g/L``,
``C_p = 0.239 J/(g K)``, ``dH = -5e4 J/mol``, ``E/R = 8750 K``, ``k0 = 7.2e10 1/min``,
``UA = 5e4 J/(min K)``. With ``T_c = 300 K`` the reactor has a steady state at
``C_A = 0.5 mol/L``, ``T = 350 K`` (:data:`STEADY_STATE`) that is open-loop unstable: held
at ``T_c = 300 K`` it drifts to the cold branch (0.88 mol/L, 324 K, in 20 min); at
``T_c = 305 K`` it settles hot (0.28 mol/L, 363 K).

The heat released grows exponentially with ``T``. The scenario of
:func:`scenario_setpoint` asks for more conversion, ``C_A`` from 0.5 to 0.2 mol/L (the
steady state at about 370.5 K, :func:`steady_temperature`): a controller must first raise
``T_c`` and then cut it back before the reaction runs away. A NEPSAC step that stops far
from its optimum (e.g. one linearisation about the held input) lets the temperature run
away to about 430-440 K before it recovers.

Controller set-up (:func:`controller`): NEPSAC on :func:`nonlinear_model` (RK4,
``Ts = 0.05 min`` = 3 s), ``N2 = 40`` (2 min), ``Nu = 5``, output weights ``(1, 1e-4)``
on ``[C_A, T]`` (``C_A`` is the controlled output; the small temperature weight damps the
move), input weight 0 by default, ``250 K <= T_c <= 350 K`` and ``|dT_c| <= 5 K`` per
sample, realigned structure (the measured state resets the model).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from robust_mpc import Epsac, NonlinearModel
from robust_mpc.exceptions import ProblemDefinitionError

__all__ = [
    "CstrParams",
    "NOMINAL",
    "TS",
    "STEADY_STATE",
    "U_STEADY",
    "TC_MIN",
    "TC_MAX",
    "DTC_MAX",
    "N2",
    "NU",
    "ode",
    "nonlinear_model",
    "controller",
    "scenario_setpoint",
]


@dataclass(frozen=True)
class CstrParams:
    """Physical parameters of the CSTR (module docstring), units L, mol, g, J, K, min."""

    q: float = 100.0
    V: float = 100.0
    CAf: float = 1.0
    Tf: float = 350.0
    rho: float = 1000.0
    Cp: float = 0.239
    dH: float = -5.0e4
    E_R: float = 8750.0
    k0: float = 7.2e10
    UA: float = 5.0e4

    def __post_init__(self) -> None:
        for name, val in asdict(self).items():
            ok = isinstance(val, (int, float)) and np.isfinite(val)
            if name != "dH":
                ok = ok and val > 0
            if not ok:
                raise ProblemDefinitionError(
                    f"CstrParams.{name} must be a finite number{'' if name == 'dH' else ' > 0'} "
                    f"(got {val!r})"
                )


NOMINAL = CstrParams()
#: sampling period [min] (3 s)
TS = 0.05
#: steady state ``[C_A, T]`` at ``T_c = 300 K``
STEADY_STATE = (0.5, 350.0)
#: coolant temperature of the steady state [K]
U_STEADY = 300.0
#: coolant temperature bounds [K] and slew bound per sample [K]
TC_MIN = 250.0
TC_MAX = 350.0
DTC_MAX = 5.0
#: horizon and moves
N2 = 40
NU = 5


def ode(params: CstrParams = NOMINAL) -> ca.Function:
    """``xdot = f(x, T_c)`` (module docstring) as a CasADi SX Function [per minute]."""
    p = params
    s = ca.SX.sym("s", 2)
    Tc = ca.SX.sym("Tc", 1)
    CA, T = s[0], s[1]
    rate = p.k0 * ca.exp(-p.E_R / T) * CA
    dCA = p.q / p.V * (p.CAf - CA) - rate
    dT = (
        p.q / p.V * (p.Tf - T)
        + (-p.dH) / (p.rho * p.Cp) * rate
        + p.UA / (p.V * p.rho * p.Cp) * (Tc - T)
    )
    return ca.Function("cstr", [s, Tc], [ca.vertcat(dCA, dT)], ["x", "u"], ["xdot"])


def nonlinear_model(
    params: CstrParams = NOMINAL, *, Ts: float = TS, substeps: int = 4
) -> NonlinearModel:
    """The CSTR as a :class:`~robust_mpc.NonlinearModel` (RK4), outputs ``[C_A, T]``."""
    return NonlinearModel(ode(params), nx=2, nu=1, Ts=Ts, substeps=substeps, name="cstr")


def controller(*, params: CstrParams = NOMINAL, **options: Any) -> Epsac:
    """NEPSAC on the CSTR with the set-up of the module docstring (``**options`` override
    the :class:`~robust_mpc.Epsac` arguments, e.g. ``base="hold"``)."""
    common: dict[str, Any] = dict(
        output_weights=(1.0, 1e-4),
        u_min=TC_MIN,
        u_max=TC_MAX,
        du_min=-DTC_MAX,
        du_max=DTC_MAX,
        structure="realigned",
        x0=np.array(STEADY_STATE),
        u0=U_STEADY,
    )
    common.update(options)
    return Epsac(nonlinear_model(params), N2, NU, **common)


def scenario_setpoint(steps: int, *, t_step: int = 5, ca_final: float = 0.2) -> np.ndarray:
    """Set-points ``[C_A, T]`` (steps, 2): ``C_A`` from 0.5 to ``ca_final`` at ``t_step``;
    the temperature set-point follows the steady state of the new concentration."""
    if not (isinstance(steps, int) and steps >= 1):
        raise ProblemDefinitionError(f"steps must be an int >= 1 (got {steps!r})")
    W = np.tile(np.array(STEADY_STATE), (steps, 1))
    W[t_step:, 0] = ca_final
    W[t_step:, 1] = steady_temperature(ca_final)
    return W


def steady_temperature(ca: float, params: CstrParams = NOMINAL) -> float:
    """The reactor temperature [K] of the steady state with concentration ``ca``: the
    concentration balance ``q/V (C_Af - C_A) = k0 exp(-E/(R T)) C_A`` solved for ``T``."""
    p = params
    if not 0.0 < ca < p.CAf:
        raise ProblemDefinitionError(f"ca must lie in (0, {p.CAf}) mol/L (got {ca!r})")
    k = p.q / p.V * (p.CAf - ca) / ca
    return float(-p.E_R / np.log(k / p.k0))
