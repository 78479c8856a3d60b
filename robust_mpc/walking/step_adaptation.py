"""Step adaptation from the measured COM state (push recovery, paper section 4.2).

Linear inverted pendulum (the cart-table with the ZMP held at ``p``):
``xddot = omega^2 (x - p)``, ``omega = sqrt(g / zc)``. Its divergent component of motion
(DCM, the instantaneous capture point)

    xi = x + xdot / omega

obeys ``xi_dot = omega (xi - p)``, so with the ZMP held on the stance foot ``p_s`` for the
time ``T`` left until touch-down

    xi_td = p_s + (xi - p_s) exp(omega T).                                      (A1)

In the nominal gait the DCM at touch-down sits at an offset ``b`` from the next footstep
``f_n`` (``b = xi_td,nom - f_n``). Placing the next foot so that this offset is kept,

    f_n* = xi_td - b = f_n + exp(omega T) (xi - xi_nom),                         (A2)

makes the disturbed gait continue like the nominal one from the next step on: a push that
changes the COM velocity by ``dv`` moves the next foot by ``exp(omega T) dv / omega``, in
the direction of the push. The offset ``b`` is taken from, in order of preference,

1. ``nominal_dcm`` (the DCM of the undisturbed plan now, e.g. the preview-control COM
   on the same plan): ``b = p_s + (xi_nom - p_s) exp(omega T) - f_n``, exact for the LIPM;
2. ``dcm_offset`` given directly;
3. the periodic-gait value (ZMP on each foot for ``step_duration``, instantaneous
   transfer), in the stance heading frame, with ``(dl, dw)`` the nominal step from the
   stance foot to ``f_n``::

       b_forward = dl / (exp(omega Ts) - 1),   b_lateral = -dw / (exp(omega Ts) + 1)

   (``Ts`` here the step duration). An approximation when the ZMP moves during double
   support.

The result is clipped, in the stance foot's frame, to the kinematic limits
(:class:`StepLimits`): forward step length, lateral foot distance (no leg crossing) and an
optional maximum displacement from the nominal footstep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import ProblemDefinitionError
from . import _validate as _v
from .cart_table import GRAVITY

__all__ = [
    "StepAdaptation",
    "StepLimits",
    "adapt_next_footstep",
    "divergent_component",
    "periodic_dcm_offset",
    "predict_dcm",
]


def divergent_component(
    x: np.ndarray | float, xdot: np.ndarray | float, *, zc: float, g: float = GRAVITY
) -> np.ndarray:
    """DCM / capture point ``xi = x + xdot / omega``, ``omega = sqrt(g / zc)``.

    Parameters
    ----------
    x : float or array, COM position [m]
    xdot : float or array, COM velocity [m/s]
    zc : float, COM height [m], > 0
    g : float, gravity [m/s^2]

    Returns
    -------
    array [m]
    """
    zc = _v.positive("zc", zc, " m")
    omega = math.sqrt(_v.positive("g", g, " m/s^2") / zc)
    return _v.finite_array("x", x) + _v.finite_array("xdot", xdot) / omega


def predict_dcm(
    xi: np.ndarray | float, zmp: np.ndarray | float, dt: float, *, zc: float, g: float = GRAVITY
) -> np.ndarray:
    """DCM after ``dt`` with the ZMP held at ``zmp``: ``zmp + (xi - zmp) exp(omega dt)`` (A1)."""
    zc = _v.positive("zc", zc, " m")
    dt = _v.non_negative("dt", dt, " s")
    omega = math.sqrt(_v.positive("g", g, " m/s^2") / zc)
    p = _v.finite_array("zmp", zmp)
    return p + (_v.finite_array("xi", xi) - p) * math.exp(omega * dt)


def _frame(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])


def periodic_dcm_offset(
    step: np.ndarray, *, step_duration: float, zc: float, yaw: float = 0.0, g: float = GRAVITY
) -> np.ndarray:
    """DCM offset at touch-down, ``xi_td - f_next``, of a periodic LIPM gait.

    Parameters
    ----------
    step : (2,) array, next footstep minus stance footstep, world frame [m]
    step_duration : float, time the ZMP stays on each foot [s], > 0
    zc : float, COM height [m]
    yaw : float, heading of the stance foot [rad]

    Returns
    -------
    (2,) array [m], world frame
    """
    d = _v.finite_array("step", step, shape=(2,))
    T = _v.positive("step_duration", step_duration, " s")
    omega = math.sqrt(_v.positive("g", g, " m/s^2") / _v.positive("zc", zc, " m"))
    fwd, lat = _frame(yaw)
    e = math.exp(omega * T)
    return fwd * (d @ fwd) / (e - 1.0) - lat * (d @ lat) / (e + 1.0)


@dataclass(frozen=True)
class StepLimits:
    """Kinematic limits of the next footstep, in the stance foot's frame.

    Parameters
    ----------
    max_step_length : float, largest forward distance stance -> next foot [m]
    min_step_length : float, smallest (most backward) forward distance [m]
    min_step_width : float, smallest lateral distance between the feet, on the next
        foot's side (avoids crossing the legs) [m], >= 0
    max_step_width : float, largest lateral distance [m]
    max_adjustment : float or None, largest displacement from the nominal footstep [m]
    """

    max_step_length: float = 0.40
    min_step_length: float = -0.20
    min_step_width: float = 0.10
    max_step_width: float = 0.35
    max_adjustment: float | None = None

    def __post_init__(self) -> None:
        lo = _v.finite("min_step_length", self.min_step_length)
        hi = _v.finite("max_step_length", self.max_step_length)
        if lo > hi:
            raise ProblemDefinitionError(
                f"min_step_length must be <= max_step_length (got {lo} and {hi})"
            )
        wlo = _v.non_negative("min_step_width", self.min_step_width, " m")
        whi = _v.finite("max_step_width", self.max_step_width)
        if wlo > whi:
            raise ProblemDefinitionError(
                f"min_step_width must be <= max_step_width (got {wlo} and {whi})"
            )
        if self.max_adjustment is not None:
            object.__setattr__(
                self, "max_adjustment", _v.positive("max_adjustment", self.max_adjustment, " m")
            )


@dataclass(frozen=True)
class StepAdaptation:
    """Result of :func:`adapt_next_footstep` (read-only arrays, world frame).

    Attributes
    ----------
    footstep : (2,) array, adapted next footstep [m]
    unclipped : (2,) array, ``xi_td - b`` before the limits [m]
    nominal : (2,) array, nominal next footstep [m]
    dcm : (2,) array, measured DCM now [m]
    dcm_touchdown : (2,) array, predicted DCM at touch-down (A1) [m]
    dcm_offset : (2,) array, offset ``b`` used [m]
    clipped : bool, a limit was active
    """

    footstep: np.ndarray
    unclipped: np.ndarray
    nominal: np.ndarray
    dcm: np.ndarray
    dcm_touchdown: np.ndarray
    dcm_offset: np.ndarray
    clipped: bool


def adapt_next_footstep(
    com_position: np.ndarray,
    com_velocity: np.ndarray,
    *,
    stance: np.ndarray,
    nominal_next: np.ndarray,
    time_to_touchdown: float,
    zc: float,
    stance_yaw: float = 0.0,
    nominal_dcm: np.ndarray | None = None,
    dcm_offset: np.ndarray | None = None,
    step_duration: float = 0.6,
    limits: StepLimits | None = None,
    g: float = GRAVITY,
) -> StepAdaptation:
    """Next footstep from the measured COM state, eqs. (A1)-(A2) of the module docstring.

    Parameters
    ----------
    com_position : (2,) array, measured COM ``(x, y)`` [m]
    com_velocity : (2,) array, measured COM velocity [m/s]
    stance : (2,) array, stance-foot ZMP point (where the ZMP is held until touch-down) [m]
    nominal_next : (2,) array, planned next footstep [m]
    time_to_touchdown : float, time left before the next foot lands [s], >= 0
    zc : float, COM height [m]
    stance_yaw : float, stance-foot heading, for the limits and the periodic offset [rad]
    nominal_dcm : (2,) array or None, DCM of the undisturbed plan now [m]
    dcm_offset : (2,) array or None, DCM offset at touch-down ``b`` [m]
    step_duration : float, for the periodic offset when neither of the above is given [s]
    limits : StepLimits or None (defaults)
    g : float, gravity [m/s^2]

    Returns
    -------
    StepAdaptation
    """
    x = _v.finite_array("com_position", com_position, shape=(2,))
    v = _v.finite_array("com_velocity", com_velocity, shape=(2,))
    s = _v.finite_array("stance", stance, shape=(2,))
    fn = _v.finite_array("nominal_next", nominal_next, shape=(2,))
    T = _v.non_negative("time_to_touchdown", time_to_touchdown, " s")
    yaw = _v.finite("stance_yaw", stance_yaw)
    lim = limits if limits is not None else StepLimits()
    if not isinstance(lim, StepLimits):
        raise ProblemDefinitionError(f"limits must be a StepLimits (got {type(lim).__name__})")
    xi = divergent_component(x, v, zc=zc, g=g)
    xi_td = predict_dcm(xi, s, T, zc=zc, g=g)
    if nominal_dcm is not None:
        xin = _v.finite_array("nominal_dcm", nominal_dcm, shape=(2,))
        b = predict_dcm(xin, s, T, zc=zc, g=g) - fn
    elif dcm_offset is not None:
        b = _v.finite_array("dcm_offset", dcm_offset, shape=(2,))
    else:
        b = periodic_dcm_offset(fn - s, step_duration=step_duration, zc=zc, yaw=yaw, g=g)
    raw = xi_td - b

    fwd, lat = _frame(yaw)
    side = 1.0 if (fn - s) @ lat >= 0.0 else -1.0  # next foot to the left (+) or right (-)
    target = raw.copy()
    if lim.max_adjustment is not None:
        d = target - fn
        n = float(np.linalg.norm(d))
        if n > lim.max_adjustment:
            target = fn + d * (lim.max_adjustment / n)
    rel = target - s
    f_len = float(np.clip(rel @ fwd, lim.min_step_length, lim.max_step_length))
    f_wid = float(np.clip(side * (rel @ lat), lim.min_step_width, lim.max_step_width))
    target = s + f_len * fwd + side * f_wid * lat
    clipped = bool(np.linalg.norm(target - raw) > 1e-12)
    ro = _v.read_only
    return StepAdaptation(
        footstep=ro(target),
        unclipped=ro(raw),
        nominal=ro(fn),
        dcm=ro(xi),
        dcm_touchdown=ro(xi_td),
        dcm_offset=ro(b),
        clipped=clipped,
    )
