"""Cart-table model of a walking robot (paper section 4, eqs. 14-16).

The centre of mass (COM) is a cart at constant height ``zc`` on a mass-less table whose
foot is the support. Per horizontal axis (x and y are two decoupled cart-tables):

* state ``X = [x, xdot, xddot]`` (COM position [m], velocity [m/s], acceleration [m/s^2]),
* input ``u = xdddot``, the jerk [m/s^3],
* output ``p = x - (zc / g) xddot``, the zero moment point (ZMP) [m] (eq. 14), g = 9.81.

Continuous model (eq. 15): ``Xdot = A X + B u``, ``p = C X + D u`` with
``A = [[0,1,0],[0,0,1],[0,0,0]]``, ``B = [0,0,1]'``, ``C = [1, 0, -zc/g]``, ``D = 0``. Its
transfer function is ``P(s)/U(s) = (1 - (zc/g) s^2) / s^3 = -(zc/g)(s - w)(s + w) / s^3``
with ``w = sqrt(g / zc)``: a zero in the right half plane, so the ZMP step response first
goes the wrong way (non-minimum phase) for ``t < sqrt(6 zc / g)``.

Zero-order hold at ``Ts`` is exact in closed form for the triple integrator::

    Ad = [[1, Ts, Ts^2/2], [0, 1, Ts], [0, 0, 1]],   Bd = [Ts^3/6, Ts^2/2, Ts]',
    Cd = C, Dd = 0.

The support-polygon constraint ``p_min <= p <= p_max`` becomes, for the current ``x``,
the acceleration interval of eq. (16)::

    xddot_min = (x - p_max) g / zc,   xddot_max = (x - p_min) g / zc.

With a jerk input it bounds the acceleration the jerk produces at the next sample,
``xddot(k+1) = xddot(k) + Ts u(k)``, with ``x = x(k)`` and the bounds of sample ``k+1``
(:func:`jerk_bounds`; the reading and why: ``docs/conventions.md``, "Eq. 16").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import ProblemDefinitionError
from . import _validate as _v

if TYPE_CHECKING:
    from ..models import LinearModel

__all__ = [
    "GRAVITY",
    "CartTable",
    "CartTableTrajectory",
    "DiscreteCartTable",
    "acceleration_bounds",
    "cart_table_model",
    "dcm_reference",
    "eq16_interval",
    "jerk_bounds",
    "simulate",
]

#: gravity [m/s^2]
GRAVITY = 9.81


@dataclass(frozen=True)
class DiscreteCartTable:
    """Exact zero-order-hold cart-table model ``X(k+1) = Ad X(k) + Bd u(k)``, ``p(k) = Cd X(k)``.

    Attributes
    ----------
    zc : float, COM height [m]
    Ts : float, sampling period [s]
    g : float, gravity [m/s^2]
    Ad : (3, 3) array;  Bd : (3, 1) array;  Cd : (1, 3) array;  Dd : (1, 1) array
    """

    zc: float
    Ts: float
    g: float
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray

    def zmp(self, state: np.ndarray) -> np.ndarray:
        """ZMP ``x - (zc/g) xddot`` of states of shape ``(..., 3)`` [m]."""
        s = np.asarray(state, dtype=float)
        return s[..., 0] - (self.zc / self.g) * s[..., 2]


@dataclass(frozen=True)
class CartTable:
    """Continuous cart-table model of one horizontal axis.

    Parameters
    ----------
    zc : float, COM height above the ZMP plane [m] (paper: 0.41 model, 0.38 plant), > 0
    g : float, gravity [m/s^2], > 0
    """

    zc: float
    g: float = GRAVITY

    def __post_init__(self) -> None:
        object.__setattr__(self, "zc", _v.positive("zc", self.zc, " m"))
        object.__setattr__(self, "g", _v.positive("g", self.g, " m/s^2"))

    @property
    def omega(self) -> float:
        """Natural frequency of the inverted pendulum ``sqrt(g / zc)`` [1/s]."""
        return math.sqrt(self.g / self.zc)

    @property
    def A(self) -> np.ndarray:
        """(3, 3) continuous state matrix."""
        return _v.read_only(np.diag([1.0, 1.0], k=1))

    @property
    def B(self) -> np.ndarray:
        """(3, 1) continuous input matrix (jerk input)."""
        return _v.read_only(np.array([[0.0], [0.0], [1.0]]))

    @property
    def C(self) -> np.ndarray:
        """(1, 3) ZMP output matrix ``[1, 0, -zc/g]``."""
        return _v.read_only(np.array([[1.0, 0.0, -self.zc / self.g]]))

    @property
    def D(self) -> np.ndarray:
        """(1, 1) feed-through, zero."""
        return _v.read_only(np.zeros((1, 1)))

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """ZMP-over-jerk transfer function ``(1 - (zc/g) s^2) / s^3``.

        Returns
        -------
        num, den : polynomial coefficients in decreasing powers of s
        """
        return (
            _v.read_only(np.array([-self.zc / self.g, 0.0, 1.0])),
            _v.read_only(np.array([1.0, 0.0, 0.0, 0.0])),
        )

    def zeros_poles_gain(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Zeros ``+/- sqrt(g/zc)``, poles ``(0, 0, 0)`` and gain ``-zc/g`` of the transfer
        function (the paper: ``-0.041794 (s - 4.892)(s + 4.892) / s^3`` for zc = 0.41)."""
        w = self.omega
        return _v.read_only(np.array([w, -w])), _v.read_only(np.zeros(3)), -self.zc / self.g

    def non_minimum_phase_time(self) -> float:
        """Duration of the negative part of the ZMP response to a unit jerk step,
        ``sqrt(6 zc / g)`` [s] (``p(t) = t^3/6 - (zc/g) t`` is negative before it)."""
        return math.sqrt(6.0 * self.zc / self.g)

    def discretize(self, Ts: float) -> DiscreteCartTable:
        """Exact zero-order-hold discretisation at ``Ts``.

        Parameters
        ----------
        Ts : float, sampling period [s], > 0
        """
        Ts = _v.positive("Ts", Ts, " s")
        Ad = np.array([[1.0, Ts, Ts**2 / 2.0], [0.0, 1.0, Ts], [0.0, 0.0, 1.0]])
        Bd = np.array([[Ts**3 / 6.0], [Ts**2 / 2.0], [Ts]])
        return DiscreteCartTable(
            zc=self.zc,
            Ts=Ts,
            g=self.g,
            Ad=_v.read_only(Ad),
            Bd=_v.read_only(Bd),
            Cd=self.C,
            Dd=self.D,
        )


def acceleration_bounds(
    x: np.ndarray | float,
    zmp_min: np.ndarray | float,
    zmp_max: np.ndarray | float,
    *,
    zc: float,
    g: float = GRAVITY,
) -> tuple[np.ndarray, np.ndarray]:
    """Admissible COM acceleration for the ZMP to stay in ``[zmp_min, zmp_max]`` (eq. 16).

    From ``p = x - (zc/g) xddot``: ``xddot_min = (x - zmp_max) g / zc`` and
    ``xddot_max = (x - zmp_min) g / zc``. With the paper's notation ``zmp_max = x_foot +
    Delta+`` and ``zmp_min = x_foot - Delta-``.

    Parameters
    ----------
    x : float or array, COM position [m]
    zmp_min, zmp_max : float or array, support bounds on the ZMP along this axis [m]
    zc : float, COM height [m], > 0
    g : float, gravity [m/s^2]

    Returns
    -------
    xddot_min, xddot_max : arrays [m/s^2]
    """
    zc = _v.positive("zc", zc, " m")
    g = _v.positive("g", g, " m/s^2")
    xx = _v.finite_array("x", x)
    lo = _v.finite_array("zmp_min", zmp_min)
    hi = _v.finite_array("zmp_max", zmp_max)
    if np.any(lo > hi):
        raise ProblemDefinitionError(f"zmp_min must be <= zmp_max (got zmp_min={lo}, zmp_max={hi})")
    return (xx - hi) * g / zc, (xx - lo) * g / zc


def jerk_bounds(
    state: np.ndarray,
    zmp_min: np.ndarray | float,
    zmp_max: np.ndarray | float,
    *,
    zc: float,
    Ts: float,
    g: float = GRAVITY,
) -> tuple[np.ndarray, np.ndarray]:
    """Jerk interval of eq. (16), the "dynamically adjusted input constraint".

    The applied jerk ``u(k)`` sets the next COM acceleration ``xddot(k+1) = xddot(k) + Ts u(k)``;
    eq. (16) bounds that acceleration with the *current* COM position ``x(k)`` and the support
    bounds of the next sample: ``xddot(k+1)`` in :func:`acceleration_bounds` ``(x(k),
    zmp_min, zmp_max)``. Hence ``u`` in ``[(xddot_min - xddot) / Ts, (xddot_max - xddot) / Ts]``
    (the reading of ``docs/conventions.md``, "Eq. 16").

    Parameters
    ----------
    state : (..., 3) array, ``[x, xdot, xddot]`` now (one row per axis)
    zmp_min, zmp_max : float or (...) array, ZMP bounds at the next sample [m]
    zc : float, model COM height [m], > 0
    Ts : float, sampling period [s], > 0
    g : float, gravity [m/s^2]

    Returns
    -------
    (u_min, u_max) : arrays of shape ``state.shape[:-1]`` [m/s^3]
    """
    X = _v.finite_array("state", state)
    if X.ndim < 1 or X.shape[-1] != 3:
        raise ProblemDefinitionError(f"state must have shape (..., 3) (got {X.shape})")
    Ts = _v.positive("Ts", Ts, " s")
    acc_lo, acc_hi = acceleration_bounds(X[..., 0], zmp_min, zmp_max, zc=zc, g=g)
    return eq16_interval(X, acc_lo, acc_hi, Ts)


def eq16_interval(
    state: np.ndarray, acc_lo: np.ndarray, acc_hi: np.ndarray, Ts: float
) -> tuple[np.ndarray, np.ndarray]:
    """``((acc_lo - xddot) / Ts, (acc_hi - xddot) / Ts)`` (no checks: the generators' inner
    loop; see :func:`jerk_bounds`)."""
    return (acc_lo - state[..., 2]) / Ts, (acc_hi - state[..., 2]) / Ts


def cart_table_model(
    zc: float, Ts: float, *, g: float = GRAVITY, dcm_output: bool = False
) -> LinearModel:
    """Exact ZOH cart-table model as a :class:`~robust_mpc.LinearModel`.

    Parameters
    ----------
    zc : float, COM height [m], > 0
    Ts : float, sampling period [s], > 0
    g : float, gravity [m/s^2]
    dcm_output : bool, add the DCM ``x + xdot / omega`` (``omega = sqrt(g/zc)``) as a second output

    Returns
    -------
    LinearModel with state ``[x, xdot, xddot]``, jerk input, outputs ``[ZMP]`` or ``[ZMP, DCM]`` [m]
    """
    from ..models import LinearModel

    d = CartTable(zc, g).discretize(Ts)
    C = np.array(d.Cd, dtype=float)
    name = f"cart-table zc={d.zc:g}"
    if dcm_output:
        C = np.vstack([C, [1.0, 1.0 / math.sqrt(d.g / d.zc), 0.0]])
        name += " [zmp, dcm]"
    return LinearModel(d.Ad, d.Bd, C, np.zeros((C.shape[0], 1)), Ts=d.Ts, name=name)


def dcm_reference(
    zmp_reference: np.ndarray, Ts: float, *, zc: float, g: float = GRAVITY
) -> np.ndarray:
    """The bounded DCM trajectory of a ZMP reference (exact for a piecewise-linear ZMP).

    ``xi' = omega (xi - p)`` is unstable forward in time; its only bounded solution is
    ``xi(t) = omega int_t^inf exp(-omega (s - t)) p(s) ds``, integrated backward from the
    end of the reference (where the ZMP is held, so ``xi = p``). With ``a = exp(-omega Ts)``
    and the ZMP linear between samples::

        xi_k = a xi_(k+1) + (1 - a) p_k + (p_(k+1) - p_k) (1 - a - omega Ts a) / (omega Ts)

    Parameters
    ----------
    zmp_reference : (K,) or (K, n_axes) array [m]
    Ts : float, sampling period [s]
    zc : float, COM height [m]
    g : float, gravity [m/s^2]

    Returns
    -------
    array of the shape of ``zmp_reference`` [m]
    """
    p = _v.finite_array("zmp_reference", zmp_reference)
    if p.ndim not in (1, 2) or p.shape[0] < 1:
        raise ProblemDefinitionError(
            f"zmp_reference must have shape (K,) or (K, n_axes) with K >= 1 (got {p.shape})"
        )
    Ts = _v.positive("Ts", Ts, " s")
    w = math.sqrt(_v.positive("g", g, " m/s^2") / _v.positive("zc", zc, " m"))
    a = math.exp(-w * Ts)
    b = (1.0 - a - w * Ts * a) / (w * Ts)
    xi = np.empty_like(p)
    xi[-1] = p[-1]
    for k in range(p.shape[0] - 2, -1, -1):
        xi[k] = a * xi[k + 1] + (1.0 - a) * p[k] + b * (p[k + 1] - p[k])
    return xi


@dataclass(frozen=True)
class CartTableTrajectory:
    """Result of :func:`simulate` (read-only arrays).

    Attributes
    ----------
    t : (K+1,) array, sample times [s]
    state : (K+1, 3) or (K+1, n_axes, 3) array, ``[x, xdot, xddot]``
    zmp : (K+1,) or (K+1, n_axes) array [m]
    jerk : (K,) or (K, n_axes) array, applied input [m/s^3]
    """

    t: np.ndarray
    state: np.ndarray
    zmp: np.ndarray
    jerk: np.ndarray


def simulate(model: DiscreteCartTable, x0: np.ndarray, jerk: np.ndarray) -> CartTableTrajectory:
    """Simulate the discrete cart-table from ``x0`` under a jerk sequence.

    Parameters
    ----------
    model : DiscreteCartTable
    x0 : (3,) or (n_axes, 3) array, initial state(s)
    jerk : (K,) or (K, n_axes) array, input [m/s^3], held over each sample

    Returns
    -------
    CartTableTrajectory
    """
    X0 = _v.finite_array("x0", x0)
    u = _v.finite_array("jerk", jerk)
    single = X0.ndim == 1
    if single:
        if X0.shape != (3,):
            raise ProblemDefinitionError(f"x0 must have shape (3,) or (n_axes, 3) (got {X0.shape})")
        X0 = X0[None, :]
        if u.ndim != 1:
            raise ProblemDefinitionError(
                f"jerk must have shape (K,) for x0 of shape (3,) (got {u.shape})"
            )
        u = u[:, None]
    elif X0.ndim != 2 or X0.shape[1] != 3 or u.ndim != 2 or u.shape[1] != X0.shape[0]:
        raise ProblemDefinitionError(
            f"x0 must have shape (n_axes, 3) and jerk (K, n_axes) (got {X0.shape} and {u.shape})"
        )
    K = u.shape[0]
    X = np.empty((K + 1,) + X0.shape)
    X[0] = X0
    AdT = model.Ad.T
    b = model.Bd[:, 0]
    for k in range(K):
        X[k + 1] = X[k] @ AdT + u[k][:, None] * b
    zmp = model.zmp(X)
    if single:
        X, zmp, u = X[:, 0], zmp[:, 0], u[:, 0]
    return CartTableTrajectory(
        t=_v.read_only(np.arange(K + 1) * model.Ts),
        state=_v.read_only(X),
        zmp=_v.read_only(zmp),
        jerk=_v.read_only(u),
    )
