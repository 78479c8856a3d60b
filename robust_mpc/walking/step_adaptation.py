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

Step and timing together (:func:`adapt_step_and_timing`). With the ZMP on the stance foot
the DCM relative to it, ``r``, grows as ``r tau``, ``tau = exp(omega T)`` for the time
``T`` left; the footstep ``f`` and the DCM offset at touch-down ``b = r tau - f`` of the
nominal (model) gait are ``f_n`` and ``b_n = r_n tau_n - f_n``. The step and the timing
minimise::

    |f - f_n|^2 + w_b |b - b_n|^2 + w_T ((T - T_n) / T_ss)^2                   (A3)

with ``f`` inside the kinematic, crossing-free box, ``T`` inside the swing-time bounds and,
when it can be met, the capture bound of the real support polygon: ``b - b_n`` inside
the next sole (shrunk by a margin), for some ZMP on the stance sole at its measured pose
(a ZMP ``p`` moves the DCM at touch-down by ``-p (tau - 1)``), so that the next stance can
bring the DCM back under its ZMP; otherwise the
footstep nearest to it, with a penalty on the gap that makes the timing help. For a fixed
``T`` the problem separates per axis and is solved in closed form (a clipped weighted mean);
``T`` is searched on a grid. Undisturbed (``r = r_n``) the nominal step and timing are the
solution; pushed forward, a longer and earlier step; pushed towards the stance foot, the
narrowest crossing-free step, early, and the next step takes the rest.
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
    "StepTiming",
    "adapt_next_footstep",
    "adapt_step_and_timing",
    "crossing_free_width",
    "swing_clearance",
    "divergent_component",
    "path_correction",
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


# ============================================================================ step and timing
@dataclass(frozen=True)
class StepTiming:
    """Result of :func:`adapt_step_and_timing`, in the stance foot's frame.

    Attributes
    ----------
    step : (2,) array, next footstep relative to the stance foot (forward, left) [m]
    time_left : float, remaining swing time [s]
    dcm_offset : (2,) array, DCM at touch-down minus the footstep ``b`` [m]
    capture_gap : float, how far [m] the DCM offset lies outside the capture bound (0: the
        DCM at touch-down is brought inside the next sole's bound)
    cost : float, the value of the cost at the solution [m^2]
    """

    step: np.ndarray
    time_left: float
    dcm_offset: np.ndarray
    capture_gap: float
    cost: float


def _axis_solution(u, fn, w_b, kin, cap):
    """Per axis (arrays over the grid of times): the footstep minimising
    ``(f - fn)^2 + w_b (u - f)^2`` with ``f`` in the kinematic interval ``kin`` and, when
    possible, ``u - f`` (the offset deviation) in ``cap``; returns ``(f, gap)``."""
    f = (fn + w_b * u) / (1.0 + w_b)
    lo = np.maximum(kin[0], u - cap[1])
    hi = np.minimum(kin[1], u - cap[0])
    ok = lo <= hi
    # the capture interval misses the kinematic one: the kinematic point nearest to it
    near = np.where(u - cap[1] > kin[1], kin[1], kin[0])
    gap = np.where(ok, 0.0, np.maximum(u - cap[1] - kin[1], kin[0] - (u - cap[0])))
    f = np.where(ok, np.clip(f, lo, np.maximum(lo, hi)), near)
    return f, np.maximum(gap, 0.0)


def _step_timing_cost(T, *, r, bn, fn, Tn, omega, boxes, w):
    """Cost of :func:`adapt_step_and_timing` on the times ``T`` (array) with the best
    footstep of each, and the footstep and capture gap per axis."""
    (step_box, capture_box, stance_box), (w_t, w_b, rho, Tss) = boxes, w
    tau = np.exp(omega * T)
    out = w_t * ((T - Tn) / Tss) ** 2
    fs = []
    for a in range(2):
        u = r[a] * tau - bn[a]
        # the ZMP anywhere on the stance sole moves the DCM at touch-down by -p (tau - 1)
        cap = (
            capture_box[2 * a] + stance_box[2 * a] * (tau - 1.0),
            capture_box[2 * a + 1] + stance_box[2 * a + 1] * (tau - 1.0),
        )
        f, gap = _axis_solution(u, fn[a], w_b, step_box[2 * a : 2 * a + 2], cap)
        out = out + (f - fn[a]) ** 2 + w_b * (u - f) ** 2 + rho * gap**2
        fs.append((f, gap))
    return out, fs


def _fixed_time_solution(T, *, r, bn, fn, Tn, omega, boxes, w) -> StepTiming:
    """:func:`adapt_step_and_timing` at the one time ``T`` [s], in scalars (the common case
    of a small error: no timing search)."""
    (step_box, capture_box, stance_box), (w_t, w_b, rho, Tss) = boxes, w
    tau = math.exp(omega * T)
    f, gaps, J = [0.0, 0.0], [0.0, 0.0], w_t * ((T - Tn) / Tss) ** 2
    for a in range(2):
        u = float(r[a]) * tau - float(bn[a])
        c0 = capture_box[2 * a] + stance_box[2 * a] * (tau - 1.0)
        c1 = capture_box[2 * a + 1] + stance_box[2 * a + 1] * (tau - 1.0)
        k0, k1 = step_box[2 * a], step_box[2 * a + 1]
        lo, hi = max(k0, u - c1), min(k1, u - c0)
        fa = (float(fn[a]) + w_b * u) / (1.0 + w_b)
        if lo <= hi:
            fa, gap = min(max(fa, lo), hi), 0.0
        elif u - c1 > k1:
            fa, gap = k1, u - c1 - k1
        else:
            fa, gap = k0, k0 - (u - c0)
        f[a], gaps[a] = fa, gap
        J += (fa - float(fn[a])) ** 2 + w_b * (u - fa) ** 2 + rho * gap**2
    ro = _v.read_only
    fv = np.array(f)
    return StepTiming(
        step=ro(fv),
        time_left=float(T),
        dcm_offset=ro(r * tau - fv),
        capture_gap=math.hypot(*gaps),
        cost=J,
    )


def adapt_step_and_timing(
    dcm: np.ndarray,
    dcm_nominal: np.ndarray,
    step_nominal: np.ndarray,
    *,
    time_left: float,
    time_bounds: tuple[float, float],
    omega: float,
    step_box: tuple[float, float, float, float],
    capture_box: tuple[float, float, float, float],
    timing_weight: float,
    offset_weight: float,
    swing_duration: float,
    time_reference: float | None = None,
    stance_box: tuple[float, float, float, float] | None = None,
    grid: int = 15,
) -> StepTiming:
    """Next footstep and remaining swing time chosen together, in the stance foot's frame
    (eq. A3 of the module docstring): a grid over the time, the footstep of each time in
    closed form per axis, then a finer grid around the best time.

    Parameters
    ----------
    dcm : (2,) array, measured DCM relative to the stance foot, stance frame [m]
    dcm_nominal : (2,) array, the same of the nominal (model) gait [m]
    step_nominal : (2,) array, nominal footstep relative to the stance foot [m]
    time_left : float, remaining swing time of the current plan [s], >= 0: the nominal
        offset ``b_n`` is the model's with it
    time_bounds : (float, float), allowed remaining swing time [s]
    omega : float, LIPM eigenfrequency [1/s]
    step_box : (fx_min, fx_max, fy_min, fy_max), limits of ``f`` [m]
    capture_box : (bx_min, bx_max, by_min, by_max), bound of ``b - b_n`` [m]
    timing_weight : float, ``w_T`` [m^2]
    offset_weight : float, ``w_b`` [-]
    swing_duration : float, ``T_ss`` the nominal single-support duration [s]
    time_reference : float or None, ``T_n`` of the timing cost, the remaining time of the
        nominal timing [s] (None: ``time_left``)
    stance_box : (px_min, px_max, py_min, py_max) or None, where the ZMP can be on the
        stance sole at its measured pose, relative to the stance point [m]: the capture bound
        holds for some ZMP in it (None: the ZMP on the stance point)
    grid : int, points of each of the two grids over the time

    Returns
    -------
    StepTiming
    """
    r = np.asarray(dcm, dtype=float)
    rn = np.asarray(dcm_nominal, dtype=float)
    fn = np.asarray(step_nominal, dtype=float)
    Tc = max(float(time_left), 0.0)
    Tn = Tc if time_reference is None else float(time_reference)
    lo, hi = float(min(time_bounds)), float(max(time_bounds))
    bn = rn * math.exp(omega * Tc) - fn
    boxes = (step_box, capture_box, (0.0, 0.0, 0.0, 0.0) if stance_box is None else stance_box)
    weights = (timing_weight, offset_weight, 1e4 * (1.0 + offset_weight), swing_duration)

    def cost(T: np.ndarray):
        return _step_timing_cost(T, r=r, bn=bn, fn=fn, Tn=Tn, omega=omega, boxes=boxes, w=weights)

    if hi - lo < 1e-6:
        return _fixed_time_solution(
            lo, r=r, bn=bn, fn=fn, Tn=Tn, omega=omega, boxes=boxes, w=weights
        )
    else:
        T = np.linspace(lo, hi, grid)
        J, _ = cost(T)
        i = int(np.argmin(J))
        step = (hi - lo) / (grid - 1)
        T = np.linspace(max(lo, T[i] - step), min(hi, T[i] + step), grid)
        # the current and the nominal time exactly, when allowed
        T = np.append(T, [min(max(Tc, lo), hi), min(max(Tn, lo), hi)])
    J, fs = cost(T)
    i = int(np.argmin(J))
    f = np.array([fs[0][0][i], fs[1][0][i]])
    b = r * math.exp(omega * T[i]) - f
    gap = float(math.hypot(fs[0][1][i], fs[1][1][i]))
    ro = _v.read_only
    return StepTiming(
        step=ro(f), time_left=float(T[i]), dcm_offset=ro(b), capture_gap=gap, cost=float(J[i])
    )


def crossing_free_width(min_step_width: float, *, sole_width: float, clearance: float) -> float:
    """Smallest lateral distance [m] between the feet (on the swing foot's side of the
    stance foot) that keeps the parallel soles ``clearance`` apart: the swing foot then never
    reaches or crosses the stance sole."""
    return max(float(min_step_width), float(sole_width) + float(clearance))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def path_correction(
    footsteps: np.ndarray,
    nominal: np.ndarray,
    j: int,
    *,
    stance_measured: tuple[float, float, float],
    gain: float,
    max_shift: float,
    max_turn: float,
) -> np.ndarray:
    """Footsteps ``j ..`` of the plan moved towards where the nominal ones must be commanded
    for the robot to land on them (heading and lateral feedback).

    The commanded feet are realised relative to the measured stance foot: the robot's
    drift is the rigid transform ``D = M P^-1`` from the planned stance pose ``P``
    (``footsteps[j - 1]``) to the measured one ``M``. The nominal footstep ``N_j`` is reached
    by commanding ``D^-1 N_j``; the remaining plan is turned about footstep ``j`` and
    translated (a rigid motion, so the step lengths stay) by ``gain`` of the way there, at
    most ``max_shift`` [m] and ``max_turn`` [rad].

    Parameters
    ----------
    footsteps : (n, 3) array, plan ``(x, y, yaw)`` [m, m, rad]
    nominal : (n, 3) array, nominal plan
    j : int, first footstep to move (the one in swing), >= 1
    stance_measured : (x, y, yaw) of the stance sole ``j - 1`` as measured

    Returns
    -------
    (n, 3) array, the corrected footsteps (rows before ``j`` unchanged)
    """
    fs = np.array(footsteps, dtype=float)
    P, N = fs[j - 1], np.asarray(nominal, dtype=float)[j]
    dpsi = _wrap(float(stance_measured[2]) - P[2])
    c, s_ = math.cos(dpsi), math.sin(dpsi)
    t = np.array(stance_measured[:2], dtype=float) - np.array(
        [c * P[0] - s_ * P[1], s_ * P[0] + c * P[1]]
    )
    d = N[:2] - t
    want = np.array([c * d[0] + s_ * d[1], -s_ * d[0] + c * d[1], N[2] - dpsi])
    turn = float(np.clip(gain * _wrap(want[2] - fs[j, 2]), -max_turn, max_turn))
    shift = gain * (want[:2] - fs[j, :2])
    n = float(np.linalg.norm(shift))
    if n > max_shift:
        shift *= max_shift / n
    c, s_ = math.cos(turn), math.sin(turn)
    rel = fs[j:, :2] - fs[j, :2]
    fs[j:, :2] = fs[j, :2] + shift + rel @ np.array([[c, s_], [-s_, c]])
    fs[j:, 2] += turn
    return fs


def _box_distance(p: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """Signed distance of points ``p`` (..., 2) to the axis-aligned box ``(x0, x1, y0, y1)``
    (negative inside)."""
    dx = np.maximum(box[0] - p[..., 0], p[..., 0] - box[1])
    dy = np.maximum(box[2] - p[..., 1], p[..., 1] - box[3])
    out = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    return np.where((dx <= 0.0) & (dy <= 0.0), np.maximum(dx, dy), out)


def swing_clearance(
    lift: tuple[float, float, float],
    stance: tuple[float, float, float],
    target: tuple[float, float, float],
    *,
    sole_box: tuple[float, float, float, float],
    samples: int = 11,
) -> float:
    """Smallest gap [m] between the stance sole and the swing sole moving in a straight line
    from ``lift`` to ``target`` (poses ``(x, y, yaw)``, the yaw blended along it; the swing
    of :class:`~robust_mpc.walking.gait.GaitPlan`), vectorised over ``samples`` points.

    The gap of two separated rectangles is reached at a corner of one of them, so the
    corners of each against the other's box give it (negative: they overlap, by about the
    depth). ``sole_box`` is the sole ``(x_min, x_max, y_min, y_max)`` in the foot frame.
    """
    u = np.linspace(0.0, 1.0, samples)[:, None]
    a, t = np.asarray(lift, dtype=float), np.asarray(target, dtype=float)
    dyaw = _wrap(float(t[2] - a[2]))
    xy = a[:2] + u * (t[:2] - a[:2])
    yaw = (a[2] + u[:, 0] * dyaw) - float(stance[2])
    corners = np.array([[sole_box[i], sole_box[k]] for i, k in ((0, 2), (1, 2), (1, 3), (0, 3))])
    cs, sn = math.cos(float(stance[2])), math.sin(float(stance[2]))
    rel = xy - np.asarray(stance[:2], dtype=float)
    rel = np.stack([cs * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + cs * rel[:, 1]], axis=1)
    c, s_ = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    # the swing sole's corners in the stance frame, against the stance box
    sw = np.stack(
        [
            rel[:, :1] + c * corners[:, 0] - s_ * corners[:, 1],
            rel[:, 1:] + s_ * corners[:, 0] + c * corners[:, 1],
        ],
        axis=-1,
    )
    gap = float(np.min(_box_distance(sw, sole_box)))
    # the stance sole's corners in each swing frame, against the swing box
    d = corners[None, :, :] - rel[:, None, :]
    st = np.stack([c * d[..., 0] + s_ * d[..., 1], -s_ * d[..., 0] + c * d[..., 1]], axis=-1)
    return min(gap, float(np.min(_box_distance(st, sole_box))))
