"""The cart-table gait generator: two decoupled cart-table axes (x, y), jerk input, ZMP output.

:class:`CartTableGenerator` is the one walking generator of the toolbox, used by the
cart-table study (``problems/cart_table.py``), the scenario runner's cart-table level and
the physics walk. Its ``kind`` is

* ``"epsac"`` / ``"robust-epsac"``: one :class:`~robust_mpc.Epsac` (or
  :class:`~robust_mpc.robust_epsac.RobustEpsac`, the eq. 12 map) per axis tracking the ZMP
  reference, with what walking adds around the two controllers:

  - the **base input** ``u_base`` (N2 jerks) computed here every step: the last *applied*
    jerk held (``base="hold"``, the paper), the previous optimal sequence shifted by one
    sample with its first jerk replaced by the applied one (``"shifted"``), or the roll-out
    of Kajita's preview controller on the design model (``"preview"``: the moves become
    corrections of a feed-forward; :class:`~robust_mpc.walking.preview.PreviewRollout`);
  - **ZMP bounds over the horizon** in the QP: ``zmp_bounds="support"`` (the support
    bounds window), ``"reference"`` (the reference +/- ``bound_margin``, the paper's
    +/-0.03 m) or ``"none"``; soft (slack weights ``slack_weight``) or hard
    (``bound_constraints``); only the first ``bound_rows`` predicted samples if given;
  - a **terminal DCM term** (``terminal="dcm"``): the model's outputs become ``[ZMP, DCM]``
    (DCM ``xi = x + xdot/omega``) and the last ``terminal_rows`` predicted DCM samples are
    bounded to ``xi_ref +/- terminal_tolerance`` (soft rows: their slack *is* a terminal
    cost); the DCM weight over the horizon is 1e-9;

* ``"preview"``: Kajita's preview control (:class:`~robust_mpc.walking.preview.PreviewController`);
  the EPSAC options are validated and not used.

Every kind can apply the **eq. (16) saturation** (``saturation="eq16"``): the applied jerk
is clipped to :func:`~robust_mpc.walking.cart_table.jerk_bounds` (the next COM acceleration
inside the eq. 16 interval of the current COM position and the next sample's bounds; see
``docs/conventions.md``, "Eq. 16").

Windows: at sample ``k`` the generator receives ``p_ref(k) .. p_ref(k + horizon)`` (and the
bounds at the same samples), padded past the end of the plan with the last value; the
EPSAC set-points are rows ``1 .. N2``. The measured ZMP (``zmp=``, default: the model ZMP of
the state) feeds the EPSAC disturbance and the preview integral.

:func:`nominal_com_trajectory` is the preview-control COM of a nominal plan.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..blas import single_threaded
from ..exceptions import MeasurementError, ProblemDefinitionError
from . import _validate as _v
from .cart_table import GRAVITY, CartTable, cart_table_model, dcm_reference
from .gait import GaitPlan
from .preview import (
    PreviewController,
    PreviewGains,
    PreviewRollout,
    design_preview_controller,
    start_offset,
)

__all__ = [
    "BASES",
    "BOUND_CONSTRAINTS",
    "KINDS",
    "OUTPUTS",
    "PARAMETERIZATIONS",
    "SATURATIONS",
    "STRUCTURES",
    "TERMINALS",
    "ZMP_BOUNDS",
    "CartTableGenerator",
    "PreviewRollout",
    "nominal_com_trajectory",
]

#: generator kinds
KINDS = ("epsac", "robust-epsac", "preview")
#: base input sequences of the EPSAC kinds
BASES = ("hold", "shifted", "preview")
#: the applied-jerk saturation
SATURATIONS = ("none", "eq16")
#: ZMP rows over the horizon in the QP
ZMP_BOUNDS = ("none", "support", "reference")
#: soft (slack) or hard ZMP rows
BOUND_CONSTRAINTS = ("soft", "hard")
#: terminal term
TERMINALS = ("none", "dcm")
#: input parameterisations (``InputParameterization`` instances are accepted too)
PARAMETERIZATIONS = ("epsac", "blocking", "laguerre")
#: EPSAC model structures
STRUCTURES = ("realigned", "independent")
#: the output y the generator closes on: the measured ZMP passed to :meth:`jerk`, or the
#: model ZMP of the (measured) state
OUTPUTS = ("measured", "model-zmp")


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in options:
        raise ProblemDefinitionError(
            f"{name} must be one of {', '.join(map(repr, options))} (got {value!r})"
        )
    return value


_F64 = np.dtype(float)


def _window(name: str, arr: Any, rows: int, cols: int) -> np.ndarray:
    """``arr`` as a float array of shape (n >= rows, cols) (cheap: the generator's inner loop;
    the loop's references are checked once, by :class:`~robust_mpc.walking.gait.ZmpReference`)."""
    a = arr if type(arr) is np.ndarray and arr.dtype is _F64 else np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != cols or a.shape[0] < rows:
        raise ProblemDefinitionError(
            f"{name} must have shape (n, {cols}) with n >= {rows} (got {a.shape})"
        )
    return a


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ProblemDefinitionError(f"{name} must be a bool (got {value!r})")
    return bool(value)


def _bad_state(X: np.ndarray) -> None:
    raise ProblemDefinitionError(
        f"state must be a finite array of shape (2, 3) (got {np.array2string(X)})"
    )


def _unit_interval(name: str, value: Any) -> float:
    v = _v.finite(name, value)
    if not 0.0 <= v < 1.0:
        raise ProblemDefinitionError(f"{name} must lie in [0, 1) (got {v})")
    return v


def _check_numbers(
    preview_time: Any, Qe: Any, R: Any, blocking_growth: Any, laguerre_pole: Any
) -> None:
    """Checked even where unused (the preview design, the other parameterisations)."""
    _v.positive("preview_time", preview_time, " s")
    _v.positive("Qe", Qe)
    _v.positive("R", R)
    _v.positive("blocking_growth", blocking_growth)
    _unit_interval("laguerre_pole", laguerre_pole)


def _disturbance(pole: Any, period: Any) -> tuple[float, int]:
    """The disturbance model's pole in [0, 1] and period >= 1 [samples]."""
    a = _v.finite("disturbance_pole", pole)
    if not 0.0 <= a <= 1.0:
        raise ProblemDefinitionError(f"disturbance_pole must lie in [0, 1] (got {a})")
    return a, _v.integer_at_least("disturbance_period", period, 1)


def _horizons(N2: Any, Nu: Any, bound_rows: Any, terminal_rows: Any) -> tuple[int, int, int, int]:
    n2 = _v.integer_at_least("N2", N2, 1)
    nu = _v.integer_at_least("Nu", Nu, 1)
    if nu > n2:
        raise ProblemDefinitionError(f"Nu must satisfy 1 <= Nu <= N2 (got Nu={nu}, N2={n2})")
    rows = n2 if bound_rows is None else _v.integer_at_least("bound_rows", bound_rows, 1)
    term = _v.integer_at_least("terminal_rows", terminal_rows, 1)
    for nm, val in (("bound_rows", rows), ("terminal_rows", term)):
        if val > n2:
            raise ProblemDefinitionError(f"{nm} must be <= N2 (got {val}, N2={n2})")
    return n2, nu, rows, term


class CartTableGenerator:
    """Two-axis cart-table gait generator (EPSAC, Robust EPSAC or preview control).

    Parameters
    ----------
    zc : float, model COM height [m], > 0
    Ts : float, sampling period [s], > 0
    kind : {"epsac", "robust-epsac", "preview"}
    base : {"hold", "shifted", "preview"}, EPSAC base input (module docstring)
    zmp_bounds : {"none", "support", "reference"}, ZMP rows over the horizon in the QP
    bound_constraints : {"soft", "hard"}, how those rows (and the terminal rows) enter the QP
    bound_margin : float, half-width of the ``"reference"`` bounds [m] (paper: 0.03)
    bound_rows : int or None, bound only the first ``bound_rows`` predicted ZMP samples
        (None: all N2)
    saturation : {"none", "eq16"}, clip the applied jerk to the eq. (16) interval
    terminal : {"none", "dcm"}; terminal_rows : int >= 1; terminal_tolerance : float [m]
    N2, Nu : int, prediction horizon and number of moves (paper: 400, 10)
    parameterization : {"epsac", "blocking", "laguerre"} or InputParameterization: the
        paper's moves (``EpsacMoves(Nu)``), ``MoveBlocking.spread(Nu, N2,
        growth=blocking_growth)`` or ``Laguerre(Nu, laguerre_pole)``
    alpha : float, reference filter in [0, 1)
    structure : {"realigned", "independent"}, EPSAC model structure
    disturbance_pole, disturbance_period : float in [0, 1] and int >= 1, ``a`` and ``P``
        of the EPSAC disturbance model ``n = 1/(1 - a q^-P) e`` of the ZMP channel:
        ``n(t+k|t) = a n(t+k-P|t)``. ``P = 1``: ``n(t+k|t) = a^k n(t)``, with ``a = 1``
        (default) the integrated white noise (an offset that persists), ``a = 0`` white
        noise (nothing predicted); ``P`` = the samples of a stride, ``a = 1``: a
        disturbance that repeats every stride (a model error of a periodic gait)
    output : {"measured", "model-zmp"}, the output ``y`` of EPSAC (and of the preview
        integral): the ``zmp`` passed to :meth:`jerk` or, ignoring it, the model ZMP
        ``x - zc/g xddot`` of the state passed (no model error enters the disturbance)
    solver : str, QP back-end of :class:`~robust_mpc.Epsac`
    unconstrained_first : bool, skip the back-end when the unconstrained optimum is feasible
    precompute_base : bool, filter the base sequences of both axes in one pass and hand
        each controller its base response (``Epsac.step(base_response=...)``; the same
        numbers as each controller computing its own, in less time); False: the plain
        path (each controller filters its own)
    slack_weight : (quadratic, linear) weights of the soft rows per metre of violation
    preview_time, Qe, R, Qx : Kajita's preview controller (kind ``"preview"`` and base
        ``"preview"``; :func:`~robust_mpc.walking.preview.design_preview_controller`)
    g : float, gravity [m/s^2]
    epsac_options : mapping or None, extra keyword arguments of the two Epsac controllers

    Attributes
    ----------
    name : str, the kind
    model : DiscreteCartTable (``Ad``, ``Bd``, ``g``)
    horizon : int, the windows hold ``horizon + 1`` samples
    controllers : tuple of the two Epsac controllers (empty for ``"preview"``)
    saturated, fallbacks : int, per-axis counts since :meth:`reset`
    last_results : tuple of the two StepResults of the last :meth:`jerk` (EPSAC kinds)
    last_unsaturated : (2,) array, the last jerk before the saturation [m/s^3]
    """

    #: the forced-response filter shared by the axes (EPSAC kinds; None: the plain path)
    _forced: Any = None
    precompute_base: bool = True

    def __init__(
        self,
        zc: float,
        Ts: float,
        *,
        kind: str = "robust-epsac",
        base: str = "preview",
        zmp_bounds: str = "support",
        bound_constraints: str = "soft",
        bound_margin: float = 0.03,
        bound_rows: int | None = None,
        saturation: str = "eq16",
        terminal: str = "none",
        terminal_rows: int = 1,
        terminal_tolerance: float = 0.0,
        N2: int = 400,
        Nu: int = 10,
        parameterization: Any = "epsac",
        blocking_growth: float = 1.7,
        laguerre_pole: float = 0.98,
        alpha: float = 0.0,
        structure: str = "realigned",
        disturbance_pole: float = 1.0,
        disturbance_period: int = 1,
        output: str = "measured",
        solver: str = "qpoases",
        unconstrained_first: bool = True,
        precompute_base: bool = True,
        slack_weight: tuple[float, float] = (1e6, 1e4),
        preview_time: float = 1.6,
        Qe: float = 1.0,
        R: float = 1e-6,
        Qx: np.ndarray | None = None,
        g: float = GRAVITY,
        epsac_options: Mapping[str, Any] | None = None,
    ) -> None:
        self._set_model(zc, Ts, g)
        self.kind = self.name = _choice("kind", kind, KINDS)
        self.base = _choice("base", base, BASES)
        self.zmp_bounds = _choice("zmp_bounds", zmp_bounds, ZMP_BOUNDS)
        self.bound_constraints = _choice("bound_constraints", bound_constraints, BOUND_CONSTRAINTS)
        self.bound_margin = _v.positive("bound_margin", bound_margin, " m")
        self.saturation = _choice("saturation", saturation, SATURATIONS)
        self.terminal = _choice("terminal", terminal, TERMINALS)
        self.terminal_tolerance = _v.non_negative("terminal_tolerance", terminal_tolerance, " m")
        self.structure = _choice("structure", structure, STRUCTURES)
        self.alpha = _unit_interval("alpha", alpha)
        self.disturbance_pole, self.disturbance_period = _disturbance(
            disturbance_pole, disturbance_period
        )
        self.output = _choice("output", output, OUTPUTS)
        self.N2, self.Nu, self.bound_rows, self.terminal_rows = _horizons(
            N2, Nu, bound_rows, terminal_rows
        )
        _check_numbers(preview_time, Qe, R, blocking_growth, laguerre_pole)
        self.preview_gains: PreviewGains | None = None
        if self.kind == "preview" or self.base == "preview":
            self.preview_gains = design_preview_controller(
                self.zc, self.Ts, Qe=Qe, R=R, Qx=Qx, preview_time=preview_time, g=self.g
            )
        self.controllers: tuple[Any, ...] = ()
        self._rollout: PreviewRollout | None = None
        self._preview: PreviewController | None = None
        self.dcm_output = self._bounded = False
        if self.kind == "preview":
            self._build_preview()
        else:
            self._build_epsac(
                parameterization,
                blocking_growth=blocking_growth,
                laguerre_pole=laguerre_pole,
                solver=solver,
                unconstrained_first=unconstrained_first,
                precompute_base=precompute_base,
                slack_weight=slack_weight,
                epsac_options=epsac_options,
            )
        self._bound_rows_used = self._used_bound_rows()
        self.reset()

    # ------------------------------------------------------------------ construction
    def _used_bound_rows(self) -> int:
        """Rows of the bounds window that are used (checked in :meth:`jerk`): the support
        rows, the next sample's for eq. 16, or none."""
        support = self._bounded and self.zmp_bounds == "support"
        return self.N2 + 1 if support else 2 * (self.saturation == "eq16")

    def _build_preview(self) -> None:
        pg = self.preview_gains
        assert pg is not None
        self._preview = PreviewController(pg, n_axes=2)
        self._preview_law, self.horizon = (pg.Gi, pg.Gx, pg.Gd, pg.NL), pg.NL

    def _set_model(self, zc: float, Ts: float, g: float) -> None:
        self.zc = _v.positive("zc", zc, " m")
        self.Ts = _v.positive("Ts", Ts, " s")
        self.g = _v.positive("g", g, " m/s^2")
        self.model = CartTable(self.zc, self.g).discretize(self.Ts)
        self.omega = math.sqrt(self.g / self.zc)

    def _parameterization(self, par: Any, growth: float, pole: float) -> Any:
        from ..prediction import EpsacMoves, InputParameterization, Laguerre, MoveBlocking

        if isinstance(par, InputParameterization):
            return par
        par = _choice("parameterization", par, PARAMETERIZATIONS)
        if self.kind == "robust-epsac" and par != "epsac":
            raise ProblemDefinitionError(
                f"kind='robust-epsac' (the eq. 12 map) needs parameterization='epsac' (got {par!r})"
            )
        if par == "blocking":
            return MoveBlocking.spread(self.Nu, self.N2, growth=growth)
        if par == "laguerre":
            return Laguerre(self.Nu, pole)
        return EpsacMoves(self.Nu)

    def _build_epsac(
        self,
        parameterization: Any,
        *,
        blocking_growth: float,
        laguerre_pole: float,
        solver: str,
        unconstrained_first: bool,
        precompute_base: bool,
        slack_weight: tuple[float, float],
        epsac_options: Mapping[str, Any] | None,
    ) -> None:
        from ..controllers import Epsac
        from ..robust_epsac import RobustEpsac

        _flag("unconstrained_first", unconstrained_first)
        self.precompute_base = _flag("precompute_base", precompute_base)
        if epsac_options is not None and not isinstance(epsac_options, Mapping):
            raise ProblemDefinitionError(
                f"epsac_options must be a mapping or None (got {type(epsac_options).__name__})"
            )
        dcm = self.terminal == "dcm"
        self.dcm_output = dcm
        self._bounded = self.zmp_bounds != "none" or dcm
        from ..disturbance import DisturbanceModel

        kw: dict[str, Any] = {
            "parameterization": self._parameterization(
                parameterization, blocking_growth, laguerre_pole
            ),
            "disturbance": DisturbanceModel(
                (1.0,), (1.0, *([0.0] * (self.disturbance_period - 1)), -self.disturbance_pole)
            ),
            "structure": self.structure,
            "solver": solver,
            "slack_weight": slack_weight,
            "alpha": [self.alpha, 0.0] if dcm else self.alpha,
            "on_failure": "fallback",
            "on_infeasible": "fallback",
        }
        if dcm:
            kw["output_weights"] = [1.0, 1e-9]  # the DCM counts at the terminal rows only
        if self._bounded:
            kw.update(y_min=-np.inf, y_max=np.inf, output_constraints=self.bound_constraints)
        clash = sorted(set(epsac_options or {}) & {*kw, "unconstrained_first", "y_min", "y_max"})
        if clash:
            raise ProblemDefinitionError(
                f"epsac_options must not set what the generator sets itself: {clash} "
                "(use the generator's own arguments)"
            )
        kw.update(epsac_options or {})
        kw["unconstrained_first"] = bool(unconstrained_first)
        m = cart_table_model(self.zc, self.Ts, g=self.g, dcm_output=dcm)
        cls: type[Epsac] = Epsac
        if self.kind == "robust-epsac":
            cls = RobustEpsac
            # the construction-time check models the held and shifted bases; the preview
            # roll-out feeds the controller a sequence outside that analysis
            kw.setdefault("stability_check", "off" if self.base == "preview" else "warn")
        self.controllers = tuple(cls(m, self.N2, **kw) for _ in range(2))
        self.horizon = self.N2
        if self.base == "preview":
            assert self.preview_gains is not None
            self._rollout = PreviewRollout(self.preview_gains, self.N2)
            self.horizon = self.N2 + self.preview_gains.NL
        self._forced = self._shared_forced_response()

    def _shared_forced_response(self) -> Any:
        """The forced-response filter of the (identical) axis models when each controller
        predicts one output from one input over rows 1..N2 (else None: the plain path)."""
        if not self.controllers:
            return None
        c = self.controllers[0]
        fr = getattr(c, "_forced", None)
        if fr is None or (c.ny, c.nu, c.N1) != (1, 1, 1):
            return None
        return fr

    # ------------------------------------------------------------------ running
    def reset(self, state: np.ndarray | None = None, zmp_reference: Any = None) -> None:
        """Forget the past (controllers, applied jerks, preview integral, counters).

        Parameters
        ----------
        state : (2, 3) array or None, ``[x, xdot, xddot]`` per axis now (the initial model
            state of independent-structure controllers; default zeros)
        zmp_reference : (n, 2) array or None, ``p_ref(k), p_ref(k+1), ...``: with it the
            preview constant (:func:`~robust_mpc.walking.preview.start_offset`) is set now,
            else at the first :meth:`jerk` from its state and window
        """
        X0 = np.zeros((2, 3)) if state is None else _v.finite_array("state", state, shape=(2, 3))
        ref = None
        if zmp_reference is not None:
            ref = _v.finite_array("zmp_reference", zmp_reference, shape=(None, 2))
        for a, c in enumerate(self.controllers):
            c.reset(u0=0.0, x0=X0[a])
        self._u_applied = np.zeros(2)
        self._useq_prev: np.ndarray | None = None
        self._esum = np.zeros(2)
        self._offset: np.ndarray | None = None
        if self._preview is not None:
            self._preview.reset(X0 if ref is not None else None, ref)
        elif ref is not None and self.preview_gains is not None:
            self._offset = start_offset(self.preview_gains, X0, ref)
        self.saturated = 0
        self.fallbacks = 0
        self.last_results: tuple[Any, ...] = ()
        self.last_unsaturated = np.zeros(2)

    def zmp(self, state: np.ndarray) -> np.ndarray:
        """Model ZMP (2,) of a state (2, 3) [m]."""
        return state[:, 0] - (self.zc / self.model.g) * state[:, 2]

    @single_threaded  # one BLAS thread for the roll-out and both axes (robust_mpc.blas)
    def jerk(
        self,
        state: np.ndarray,
        zmp_reference: np.ndarray,
        bounds: np.ndarray,
        *,
        zmp: np.ndarray | None = None,
        dcm_reference: np.ndarray | None = None,
    ) -> np.ndarray:
        """Jerk (2,) to apply now [m/s^3].

        Parameters
        ----------
        state : (2, 3) ``[x, xdot, xddot]`` per axis (measured, or the model after feedback)
        zmp_reference : (horizon + 1, 2) ``p_ref(k) .. p_ref(k + horizon)`` [m]
        bounds : (horizon + 1, 4) ZMP bounds ``[x_min, x_max, y_min, y_max]`` at the same
            samples [m]
        zmp : (2,) measured ZMP [m]; None: the model ZMP of ``state``
        dcm_reference : (N2 + 1, 2) DCM reference at the same samples (terminal ``"dcm"``;
            None: :func:`~robust_mpc.walking.cart_table.dcm_reference` of the window)
        """
        X = _window("state", state, 2, 3)
        if X.shape != (2, 3) or (self._preview is None and not math.isfinite(X.sum())):
            _bad_state(X)
        ref = _window("zmp_reference", zmp_reference, self.horizon + 1, 2)
        bnd = (
            _window("bounds", bounds, self._bound_rows_used, 4) if self._bound_rows_used else bounds
        )
        if zmp is None or self.output == "model-zmp":
            zmp = None
            y = self.zmp(X)
        elif type(zmp) is np.ndarray and zmp.shape == (2,):
            y = zmp
        else:
            y = np.asarray(zmp, dtype=float).reshape(2)
        if zmp is not None and not math.isfinite(y[0] + y[1]):
            raise MeasurementError(f"zmp must be 2 finite numbers [m] (got {np.array2string(y)})")
        if self._preview is not None:
            u = self._preview_jerk(X, y, ref)
            if not math.isfinite(sum(u.tolist())):  # a NaN state gives a NaN jerk: checked here
                _bad_state(X)
        else:
            u = self._epsac_jerk(X, ref, bnd, y, dcm_reference)
        self.last_unsaturated = u
        if self.saturation == "eq16":
            u = u.copy()
            b = bnd[1]
            if not math.isfinite(b.sum()):
                raise ProblemDefinitionError(
                    f"bounds of the next sample must be finite for eq. 16 (got {b.tolist()})"
                )
            for a in range(2):
                acc_lo = (X[a, 0] - b[2 * a + 1]) * self.g / self.zc
                acc_hi = (X[a, 0] - b[2 * a]) * self.g / self.zc
                lo, hi = (acc_lo - X[a, 2]) / self.Ts, (acc_hi - X[a, 2]) / self.Ts
                if u[a] < lo or u[a] > hi:
                    self.saturated += 1
                    u[a] = min(max(u[a], lo), hi)
        if self._preview is None:
            self._u_applied = u.copy()
            if self._useq_prev is not None:
                self._useq_prev[0] = u
        return u

    def _preview_jerk(self, X: np.ndarray, zmp: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """:meth:`PreviewController.step` without its argument checks (done in :meth:`jerk`)."""
        p = self._preview
        assert p is not None
        Gi, Gx, Gd, NL = self._preview_law
        if p.offset is None:
            p.offset = start_offset(p.gains, X, ref)
        p.integral = p.integral + (zmp - ref[0])
        return p.offset - Gi * p.integral - X @ Gx - Gd @ ref[1 : NL + 1]

    def _base_sequence(self, X: np.ndarray, zmp: np.ndarray, ref: np.ndarray) -> np.ndarray:
        if self._rollout is not None:
            assert self.preview_gains is not None
            window = ref[: self._rollout.n_reference]
            if self._offset is None:
                self._offset = start_offset(self.preview_gains, X, window)
            seq = self._rollout.sequence(X, window, error_integral=self._esum, offset=self._offset)
            # the running preview controller's integral, on the measured ZMP
            self._esum = self._esum + (zmp - window[0])
            return seq
        if self.base == "shifted" and self._useq_prev is not None:
            return np.vstack([self._useq_prev[1:], self._useq_prev[-1:]])
        return np.repeat(self._u_applied[None, :], self.N2, axis=0)

    def _bounds_rows(
        self, a: int, ny: int, w_zmp: np.ndarray, bnd: np.ndarray, w_dcm: np.ndarray | None
    ) -> dict[str, Any]:
        N2 = self.N2
        if self.zmp_bounds == "support" and ny == 1 and self.bound_rows == N2:
            # the support window's columns as they are (the controller copies them)
            return {
                "y_min": bnd[1 : N2 + 1, 2 * a : 2 * a + 1],
                "y_max": bnd[1 : N2 + 1, 2 * a + 1 : 2 * a + 2],
            }
        lo = np.full((N2, ny), -np.inf)
        hi = np.full((N2, ny), np.inf)
        if self.zmp_bounds == "support":
            lo[:, 0], hi[:, 0] = bnd[1 : N2 + 1, 2 * a], bnd[1 : N2 + 1, 2 * a + 1]
        elif self.zmp_bounds == "reference":
            lo[:, 0] = w_zmp[:, a] - self.bound_margin
            hi[:, 0] = w_zmp[:, a] + self.bound_margin
        if self.bound_rows < N2:
            lo[self.bound_rows :, 0], hi[self.bound_rows :, 0] = -np.inf, np.inf
        if w_dcm is not None:
            n = self.terminal_rows
            lo[-n:, 1] = w_dcm[-n:, a] - self.terminal_tolerance
            hi[-n:, 1] = w_dcm[-n:, a] + self.terminal_tolerance
        return {"y_min": lo, "y_max": hi}

    def _epsac_jerk(
        self,
        X: np.ndarray,
        ref: np.ndarray,
        bnd: np.ndarray,
        zmp: np.ndarray,
        dcm: np.ndarray | None,
    ) -> np.ndarray:
        N2 = self.N2
        ub = self._base_sequence(X, zmp, ref)
        w_zmp = ref[1 : N2 + 1]
        w_dcm = None
        if self.dcm_output:
            if dcm is None:
                dcm = dcm_reference(ref[: N2 + 1], self.Ts, zc=self.zc, g=self.g)
            w_dcm = _window("dcm_reference", dcm, N2 + 1, 2)[1 : N2 + 1]
        results = []
        u = np.empty(2)
        # the base responses T u_base of both axes in one filter pass
        fr = self._forced if self.precompute_base else None
        forced = None if fr is None else fr.columns(ub)
        for a, c in enumerate(self.controllers):
            Xa = X[a]
            if w_dcm is not None:
                y = np.array([zmp[a], Xa[0] + Xa[1] / self.omega])
                w = np.column_stack([w_zmp[:, a], w_dcm[:, a]])
            else:
                y = np.array([zmp[a]])
                w = w_zmp[:, a : a + 1]
            kw = self._bounds_rows(a, c.ny, w_zmp, bnd, w_dcm) if self._bounded else {}
            if self.structure == "realigned":
                kw["x"] = Xa
            if forced is not None:
                kw["base_response"] = forced[a]
            r = c.step(y, w, u_base=ub[:, a : a + 1], **kw)
            if r.fallback:
                self.fallbacks += 1
            results.append(r)
            u[a] = r.u[0]
        self.last_results = tuple(results)
        if self.base == "shifted":  # the only base that reads it
            self._useq_prev = np.column_stack([r.u_sequence[:, 0] for r in results])
        return u


def nominal_com_trajectory(plan: GaitPlan, *, zc: float, Ts: float, com0) -> np.ndarray:
    """Preview-control COM state (K, 2, 3) on the nominal plan from ``com0`` (2,) at rest."""
    gains = design_preview_controller(zc, Ts)
    ctl = PreviewController(gains, n_axes=2)
    traj = plan.sample(Ts)
    K = traj.n_samples
    NL = gains.NL
    ref = np.vstack([traj.zmp_reference, np.repeat(traj.zmp_reference[-1:], NL + 1, axis=0)])
    X = np.zeros((2, 3))
    X[:, 0] = com0
    out = np.empty((K, 2, 3))
    m = gains.model
    c = zc / m.g
    for k in range(K):
        out[k] = X
        u = ctl.step(X, X[:, 0] - c * X[:, 2], ref[k : k + NL + 1])
        X = X @ m.Ad.T + u[:, None] * m.Bd[:, 0]
    return out
