"""ZMP tracking with EPSAC on the two decoupled cart-table axes (paper section 4).

One :class:`~robust_mpc.Epsac` (or :class:`~robust_mpc.robust_epsac.RobustEpsac`) per
horizontal axis tracks the ZMP reference of a sampled gait plan; :class:`ZmpEpsac`
wraps the two controllers with what walking adds around them:

* the **base input** ``u_base`` (N2 jerks) computed here every step: the last *applied*
  jerk held (``"hold"``, the paper), the previous optimal sequence shifted by one sample
  (``"shifted"``), or the roll-out of Kajita's preview controller on the design model
  (``"preview"``: the ``Nu`` moves become corrections of a feed-forward);
* the **eq. (16) saturation** (``saturation="eq16"``): the applied jerk is clipped so that
  the next COM acceleration stays in ``[(x - p_max) g / zc, (x - p_min) g / zc]``, the
  support bounds of the next sample and the model's ``zc`` (the paper's "dynamically
  adjusted input constraint");
* **ZMP bounds over the horizon** in the QP (``zmp_bounds="support"``: the plan's support
  bounds, or ``"reference"``: the reference +/- ``bound_margin``, the paper's +/-0.03 m),
  as rows of ``Ybar + G U`` (soft or hard as the controller was built);
* a **terminal DCM term**: with a model whose outputs are ``[ZMP, DCM]``
  (:func:`cart_table_model` ``dcm_output=True``; DCM ``xi = x + xdot/omega``) the DCM is
  given the reference :func:`dcm_reference` (the bounded DCM of the ZMP reference). With
  ``terminal="dcm"`` the last ``terminal_rows`` predicted DCM samples are bounded to
  ``xi_ref +/- terminal_tolerance`` (soft rows: their slack, weighted by the controller's
  ``slack_weight``, *is* a terminal cost); the DCM output weight of the controller weights
  the DCM over the whole horizon (make it tiny for a purely terminal term).

The study's controllers use the realigned structure (the model state is reset from the
measured ``[x, xdot, xddot]`` every step); see ``docs/walking_epsac.md``. Because the
cart-table's ``A`` and ``B`` do not depend on ``zc``, an independent model holds the
plant's state exactly as long as the applied jerk is the controller's own; the eq. (16)
saturation breaks that (the model runs on the unsaturated jerk).

:func:`simulate_walking` closes the loop on two cart-table plants (their own ``zc``) and
:func:`walking_metrics` measures a run against the plan's support polygons.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import Epsac
from ..exceptions import ProblemDefinitionError
from ..models import LinearModel
from . import _validate as _v
from .cart_table import GRAVITY, CartTable
from .gait import GaitPlan, GaitTrajectory
from .preview import PreviewGains, ZmpTrace, preview_jerk_sequence, start_offset

__all__ = [
    "BASES",
    "PreviewFeedForward",
    "WalkingResult",
    "ZmpEpsac",
    "cart_table_model",
    "dcm_reference",
    "simulate_walking",
    "walking_metrics",
]

#: base input choices of :class:`ZmpEpsac`
BASES = ("hold", "shifted", "preview")
_SATURATIONS = ("none", "eq16")
_ZMP_BOUNDS = ("none", "support", "reference")
_TERMINALS = ("none", "dcm")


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


class PreviewFeedForward:
    """Preview-control roll-out as one matrix product (a fast :func:`preview_jerk_sequence`).

    The roll-out of the preview law on its design model is linear in the state ``X``, the
    error integral, the constant ``c`` and the reference window, so its matrices are built
    once (one batched call of :func:`~robust_mpc.walking.preview.preview_jerk_sequence` on
    unit inputs) and each step is a product with a ``(n_samples, n_samples + NL)`` matrix.

    Parameters
    ----------
    gains : PreviewGains
    n_samples : int, window length (the EPSAC ``N2``), >= 1
    """

    def __init__(self, gains: PreviewGains, n_samples: int) -> None:
        self.gains = gains
        self.n_samples = _v.integer_at_least("n_samples", n_samples, 1)
        n_ref = self.n_samples + gains.NL
        self.n_reference = n_ref
        m = 3 + 1 + 1 + n_ref  # columns: X, error integral, offset, reference
        X = np.zeros((m, 3))
        X[:3] = np.eye(3)
        esum = np.zeros(m)
        esum[3] = 1.0
        offset = np.zeros(m)
        offset[4] = 1.0
        ref = np.zeros((n_ref, m))
        ref[:, 5:] = np.eye(n_ref)
        F = preview_jerk_sequence(
            gains, X, ref, n_samples=self.n_samples, error_integral=esum, offset=offset
        )
        self._Fx = np.ascontiguousarray(F[:, :3])
        self._Fe = F[:, 3].copy()
        self._Fc = F[:, 4].copy()
        self._Fr = np.ascontiguousarray(F[:, 5:])

    def sequence(
        self,
        state: np.ndarray,
        zmp_reference: np.ndarray,
        *,
        error_integral: np.ndarray,
        offset: np.ndarray,
    ) -> np.ndarray:
        """Jerks ``u(k .. k+n_samples-1)`` of the roll-out.

        Parameters
        ----------
        state : (n_axes, 3) array, ``X(k)``
        zmp_reference : (n_samples + NL, n_axes) array, ``p_ref(k), p_ref(k+1), ...`` [m]
        error_integral : (n_axes,) array, ``sum_{i<k} e(i)``
        offset : (n_axes,) array, the controller's constant (:func:`start_offset`)

        Returns
        -------
        (n_samples, n_axes) array [m/s^3]
        """
        return (
            self._Fx @ state.T
            + np.outer(self._Fe, error_integral)
            + np.outer(self._Fc, offset)
            + self._Fr @ zmp_reference
        )


class ZmpEpsac:
    """EPSAC ZMP tracking on the x and y cart-table axes (one controller per axis).

    Parameters
    ----------
    controllers : sequence of 2 Epsac
        x-axis and y-axis controllers, single input (jerk), outputs ``[ZMP]`` or
        ``[ZMP, DCM]``, realigned (the study) or independent structure; output bounds declared (``y_min=-inf,
        y_max=inf``) when ``zmp_bounds`` or ``terminal`` need them.
    zc : float, model COM height [m] (eq. 16 and the DCM)
    base : {"hold", "shifted", "preview"}, base input sequence (see the module docstring)
    saturation : {"none", "eq16"}, per-sample acceleration saturation of the applied jerk
    zmp_bounds : {"none", "support", "reference"}, ZMP rows over the horizon in the QP
    bound_margin : float, half-width of the ``"reference"`` bounds [m] (paper: 0.03)
    bound_rows : int or None, bound only the first ``bound_rows`` predicted ZMP samples
        (None: all ``N2``)
    terminal : {"none", "dcm"}, bound the last predicted DCM samples to the DCM reference
    terminal_rows : int, number of last predicted samples bounded by the terminal term
    terminal_tolerance : float, half-width of the terminal DCM interval [m]
    preview : PreviewGains, required by ``base="preview"`` (designed on the same ``zc``, ``Ts``)
    g : float, gravity [m/s^2]
    """

    def __init__(
        self,
        controllers: Sequence[Epsac],
        *,
        zc: float,
        base: str = "hold",
        saturation: str = "none",
        zmp_bounds: str = "none",
        bound_margin: float = 0.03,
        bound_rows: int | None = None,
        terminal: str = "none",
        terminal_rows: int = 1,
        terminal_tolerance: float = 0.0,
        preview: PreviewGains | None = None,
        g: float = GRAVITY,
    ) -> None:
        ctrls = tuple(controllers)
        if len(ctrls) != 2 or not all(isinstance(c, Epsac) for c in ctrls):
            raise ProblemDefinitionError(
                f"controllers must be two Epsac controllers, x then y (got {controllers!r})"
            )
        self.zc = _v.positive("zc", zc, " m")
        self.g = _v.positive("g", g, " m/s^2")
        self.omega = math.sqrt(self.g / self.zc)
        self.base = _choice("base", base, BASES)
        self.saturation = _choice("saturation", saturation, _SATURATIONS)
        self.zmp_bounds = _choice("zmp_bounds", zmp_bounds, _ZMP_BOUNDS)
        self.bound_margin = _v.positive("bound_margin", bound_margin, " m")
        self.terminal = _choice("terminal", terminal, _TERMINALS)
        self.terminal_tolerance = _v.non_negative("terminal_tolerance", terminal_tolerance, " m")
        N2 = ctrls[0].N2
        Ts = ctrls[0].model.Ts
        for i, c in enumerate(ctrls):
            if c.nu != 1 or c.ny not in (1, 2):
                raise ProblemDefinitionError(
                    f"controllers[{i}] must have one input (jerk) and outputs [ZMP] or [ZMP, DCM] (got nu={c.nu}, ny={c.ny})"
                )
            if c.N2 != N2 or c.N1 != 1 or abs(c.model.Ts - Ts) > 1e-12:
                raise ProblemDefinitionError(
                    f"controllers must share N2, N1 = 1 and Ts (got N2={c.N2}, N1={c.N1}, Ts={c.model.Ts} "
                    f"for controllers[{i}], N2={N2}, Ts={Ts} for controllers[0])"
                )
            if c.ny != ctrls[0].ny:
                raise ProblemDefinitionError("both controllers must have the same outputs")
        self.controllers = ctrls
        self.N2, self.Ts = N2, Ts
        self.dcm_output = ctrls[0].ny == 2
        self.bound_rows = (
            N2 if bound_rows is None else _v.integer_at_least("bound_rows", bound_rows, 1)
        )
        if self.bound_rows > N2:
            raise ProblemDefinitionError(f"bound_rows must be <= N2 (got {bound_rows}, N2={N2})")
        self.terminal_rows = _v.integer_at_least("terminal_rows", terminal_rows, 1)
        if self.terminal_rows > N2:
            raise ProblemDefinitionError(
                f"terminal_rows must be <= N2 (got {terminal_rows}, N2={N2})"
            )
        if self.terminal == "dcm" and not self.dcm_output:
            raise ProblemDefinitionError(
                "terminal='dcm' needs controllers on a [ZMP, DCM] model (cart_table_model(..., dcm_output=True))"
            )
        self._bounded = self.zmp_bounds != "none" or self.terminal != "none"
        if self._bounded and not all(c._y_declared and c.mode == "constrained" for c in ctrls):
            raise ProblemDefinitionError(
                "zmp_bounds / terminal need constrained controllers with output bounds declared "
                "(mode='constrained', y_min=-np.inf, y_max=np.inf)"
            )
        if self.base == "preview":
            if not isinstance(preview, PreviewGains):
                raise ProblemDefinitionError(
                    f"base='preview' needs preview=PreviewGains (got {preview!r})"
                )
            if abs(preview.Ts - Ts) > 1e-12:
                raise ProblemDefinitionError(f"preview gains must have Ts={Ts} (got {preview.Ts})")
            self._ff: PreviewFeedForward | None = PreviewFeedForward(preview, N2)
        else:
            self._ff = None
        self.preview = preview
        self.reset()

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Forget the past (controllers, applied jerks, preview integral); ``x0`` (2, 3) is
        the initial model state of independent-structure controllers (default zeros)."""
        X0 = np.zeros((2, 3)) if x0 is None else _v.finite_array("x0", x0, shape=(2, 3))
        for a, c in enumerate(self.controllers):
            c.reset(u0=0.0, x0=X0[a])
        self._u_applied = np.zeros(2)
        self._useq_prev: np.ndarray | None = None
        self._esum = np.zeros(2)
        self._offset: np.ndarray | None = None

    # ------------------------------------------------------------------ one step
    def _base_sequence(
        self, k: int, state: np.ndarray, zmp: np.ndarray, traj: GaitTrajectory
    ) -> np.ndarray:
        N2 = self.N2
        if self.base == "preview":
            ff = self._ff
            assert ff is not None and self.preview is not None
            idx = np.minimum(np.arange(k, k + ff.n_reference), traj.n_samples - 1)
            ref = traj.zmp_reference[idx]
            if self._offset is None:
                self._offset = start_offset(self.preview, state, ref)
            seq = ff.sequence(state, ref, error_integral=self._esum, offset=self._offset)
            # the running preview controller's integral, on the measured ZMP
            self._esum = self._esum + (zmp - ref[0])
            return seq
        if self.base == "shifted" and self._useq_prev is not None:
            return np.vstack([self._useq_prev[1:], self._useq_prev[-1:]])
        return np.repeat(self._u_applied[None, :], N2, axis=0)

    def step(
        self,
        k: int,
        state: np.ndarray,
        zmp: np.ndarray,
        traj: GaitTrajectory,
        dcm_ref: np.ndarray | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Jerk to apply at sample ``k``.

        Parameters
        ----------
        k : int, current sample of ``traj``
        state : (2, 3) array, measured ``[x, xdot, xddot]`` of the x and y axes
        zmp : (2,) array, measured ZMP [m]
        traj : GaitTrajectory, the sampled plan (reference, bounds)
        dcm_ref : (K, 2) array, :func:`dcm_reference` of the plan (needed with DCM outputs)

        Returns
        -------
        jerk : (2,) array [m/s^3]
        info : dict with ``results`` (the two StepResults), ``saturated`` (2,) bool and
            ``u_unsaturated`` (2,)
        """
        N2 = self.N2
        ub = self._base_sequence(k, state, zmp, traj)
        w_zmp = traj.zmp_window(k, N2)
        bounds = traj.bounds_window(k, N2) if self.zmp_bounds == "support" else None
        if self.dcm_output:
            if dcm_ref is None:
                raise ProblemDefinitionError("dcm_ref is required with [ZMP, DCM] controllers")
            idx = np.minimum(np.arange(k + 1, k + N2 + 1), traj.n_samples - 1)
            w_dcm = dcm_ref[idx]
        results = []
        u = np.empty(2)
        for a, c in enumerate(self.controllers):
            X = state[a]
            if self.dcm_output:
                y = np.array([zmp[a], X[0] + X[1] / self.omega])
                w = np.column_stack([w_zmp[:, a], w_dcm[:, a]])
            else:
                y = np.array([zmp[a]])
                w = w_zmp[:, a : a + 1]
            kw: dict[str, Any] = {}
            if self._bounded:
                lo = np.full((N2, c.ny), -np.inf)
                hi = np.full((N2, c.ny), np.inf)
                if self.zmp_bounds == "support":
                    assert bounds is not None
                    lo[:, 0], hi[:, 0] = bounds[:, 2 * a], bounds[:, 2 * a + 1]
                elif self.zmp_bounds == "reference":
                    lo[:, 0] = w_zmp[:, a] - self.bound_margin
                    hi[:, 0] = w_zmp[:, a] + self.bound_margin
                if self.bound_rows < N2:
                    lo[self.bound_rows :, 0], hi[self.bound_rows :, 0] = -np.inf, np.inf
                if self.terminal == "dcm":
                    n = self.terminal_rows
                    lo[-n:, 1] = w_dcm[-n:, a] - self.terminal_tolerance
                    hi[-n:, 1] = w_dcm[-n:, a] + self.terminal_tolerance
                kw = {"y_min": lo, "y_max": hi}
            if c.structure == "realigned":
                kw["x"] = X
            r = c.step(y, w, u_base=ub[:, a : a + 1], **kw)
            results.append(r)
            u[a] = r.u[0]
        u_raw = u.copy()
        if self.saturation == "eq16":
            kn = min(k + 1, traj.n_samples - 1)
            b = traj.zmp_bounds[kn]
            for a in range(2):
                acc_lo = (state[a, 0] - b[2 * a + 1]) * self.g / self.zc
                acc_hi = (state[a, 0] - b[2 * a]) * self.g / self.zc
                u[a] = min(
                    max(u[a], (acc_lo - state[a, 2]) / self.Ts), (acc_hi - state[a, 2]) / self.Ts
                )
        self._u_applied = u.copy()
        useq = np.column_stack([r.u_sequence[:, 0] for r in results])
        useq[0] = u
        self._useq_prev = useq
        return u, {"results": results, "saturated": u != u_raw, "u_unsaturated": u_raw}


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if value not in options:
        raise ProblemDefinitionError(
            f"{name} must be one of {', '.join(map(repr, options))} (got {value!r})"
        )
    return str(value)


@dataclass(frozen=True)
class WalkingResult(ZmpTrace):
    """Closed-loop walking run (read-only arrays; K samples, leading axis time).

    Attributes
    ----------
    t : (K,) array [s]
    state : (K, 2, 3) array, plant ``[x, xdot, xddot]`` per axis at each sample
    zmp : (K, 2) array, plant ZMP [m]
    zmp_reference : (K, 2) array [m]
    zmp_bounds : (K, 4) array, ``[x_min, x_max, y_min, y_max]`` [m]
    jerk : (K, 2) array, applied jerk [m/s^3]
    jerk_unsaturated : (K, 2) array, the controllers' jerk before the eq. (16) saturation
    step_time : (K,) array, wall time of the controller step (both axes) [s]
    axis_step_time : (K, 2) array, wall time of each axis' EPSAC step [s]
    slack : (K, 2) array, largest soft-constraint slack per axis [m] (0 without soft rows)
    saturated : (K, 2) bool array
    status_counts : dict, SolveStatus value -> count over the run (both axes)
    plant_zc : float [m]
    diverged : bool, the run stopped because the COM left the divergence box
    """

    t: np.ndarray
    state: np.ndarray
    zmp: np.ndarray
    zmp_reference: np.ndarray
    zmp_bounds: np.ndarray
    jerk: np.ndarray
    jerk_unsaturated: np.ndarray
    step_time: np.ndarray
    axis_step_time: np.ndarray
    slack: np.ndarray
    saturated: np.ndarray
    status_counts: dict[str, int]
    plant_zc: float
    diverged: bool


def simulate_walking(
    controller: ZmpEpsac,
    trajectory: GaitTrajectory,
    *,
    plant_zc: float,
    x0: np.ndarray | None = None,
    n_samples: int | None = None,
    divergence: float = 1.0,
    velocity_kicks: Mapping[int, Any] | None = None,
    measurement_noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> WalkingResult:
    """Run ``controller`` on two cart-table plants of height ``plant_zc``.

    Parameters
    ----------
    controller : ZmpEpsac (reset here)
    trajectory : GaitTrajectory, the sampled plan (its ``Ts`` must be the controller's)
    plant_zc : float, plant COM height [m]
    x0 : (2, 3) array or None, initial plant state; None: at rest on the first reference
    n_samples : int or None, number of samples to run (None: the whole plan)
    divergence : float, the run stops (``diverged=True``) when the ZMP error exceeds it [m]
    velocity_kicks : mapping ``{sample: (2,) velocity change}`` or None: pushes, added to the
        plant's COM velocity (x, y) before that sample [m/s]
    measurement_noise : float, standard deviation of the Gaussian noise on the COM position
        the controller sees (and its ZMP from it); the plant is not affected [m]
    rng : numpy Generator for the noise (None: ``default_rng()``)

    Returns
    -------
    WalkingResult
    """
    if not isinstance(controller, ZmpEpsac):
        raise ProblemDefinitionError(
            f"controller must be a ZmpEpsac (got {type(controller).__name__})"
        )
    if abs(trajectory.Ts - controller.Ts) > 1e-12:
        raise ProblemDefinitionError(
            f"trajectory.Ts must equal the controller's Ts={controller.Ts} (got {trajectory.Ts})"
        )
    zc_p = _v.positive("plant_zc", plant_zc, " m")
    divergence = _v.positive("divergence", divergence, " m")
    K = (
        trajectory.n_samples
        if n_samples is None
        else min(_v.integer_at_least("n_samples", n_samples, 1), trajectory.n_samples)
    )
    noise = float(measurement_noise)
    if not (math.isfinite(noise) and noise >= 0.0):
        raise ProblemDefinitionError(
            f"measurement_noise must be a finite value >= 0 m (got {measurement_noise!r})"
        )
    kicks = {
        int(k): _v.finite_array("velocity_kicks", v, shape=(2,))
        for k, v in (velocity_kicks or {}).items()
    }
    if noise > 0.0 and rng is None:
        rng = np.random.default_rng()
    ref_all = trajectory.zmp_reference
    if x0 is None:
        X = np.zeros((2, 3))
        X[:, 0] = ref_all[0]
    else:
        X = _v.finite_array("x0", x0, shape=(2, 3)).copy()
    controller.reset(X)
    dcm_ref = (
        dcm_reference(ref_all, trajectory.Ts, zc=controller.zc, g=controller.g)
        if controller.dcm_output
        else None
    )
    Ts, g = trajectory.Ts, controller.g
    Ad = np.array([[1.0, Ts, Ts**2 / 2], [0.0, 1.0, Ts], [0.0, 0.0, 1.0]])
    bd = np.array([Ts**3 / 6, Ts**2 / 2, Ts])
    c_p = zc_p / g
    states = np.zeros((K, 2, 3))
    jerks = np.zeros((K, 2))
    raw = np.zeros((K, 2))
    times = np.zeros(K)
    axis_times = np.zeros((K, 2))
    slack = np.zeros((K, 2))
    sat = np.zeros((K, 2), dtype=bool)
    counts: dict[str, int] = {}
    diverged = False
    n = K
    for k in range(K):
        if k in kicks:
            X = X.copy()
            X[:, 1] += kicks[k]
        states[k] = X
        zmp = X[:, 0] - c_p * X[:, 2]
        if np.any(np.abs(zmp - ref_all[k]) > divergence) or not np.all(np.isfinite(X)):
            diverged, n = True, k
            break
        Xm = X
        if noise > 0.0:
            Xm = X.copy()
            Xm[:, 0] += noise * rng.standard_normal(2)
            zmp = Xm[:, 0] - c_p * Xm[:, 2]
        t0 = time.perf_counter()
        u, info = controller.step(k, Xm, zmp, trajectory, dcm_ref)
        times[k] = time.perf_counter() - t0
        for a, r in enumerate(info["results"]):
            axis_times[k, a] = r.solve_time
            slack[k, a] = float(np.max(r.slack, initial=0.0))
            counts[r.status.value] = counts.get(r.status.value, 0) + 1
        jerks[k], raw[k], sat[k] = u, info["u_unsaturated"], info["saturated"]
        X = X @ Ad.T + u[:, None] * bd
    st = states[:n]
    zmp_all = st[..., 0] - c_p * st[..., 2]
    ro = _v.read_only
    sat_ro = np.array(sat[:n])
    sat_ro.setflags(write=False)
    return WalkingResult(
        t=ro(trajectory.t[:n]),
        state=ro(st),
        zmp=ro(zmp_all),
        zmp_reference=ro(ref_all[:n]),
        zmp_bounds=ro(trajectory.zmp_bounds[:n]),
        jerk=ro(jerks[:n]),
        jerk_unsaturated=ro(raw[:n]),
        step_time=ro(times[:n]),
        axis_step_time=ro(axis_times[:n]),
        slack=ro(slack[:n]),
        saturated=sat_ro,
        status_counts=counts,
        plant_zc=zc_p,
        diverged=diverged,
    )


def walking_metrics(result: Any, plan: GaitPlan) -> dict[str, Any]:
    """Tracking, support and effort figures of a run (a WalkingResult or a PreviewResult).

    Returns
    -------
    dict with ``zmp_rms_m`` / ``zmp_max_error_m`` (both axes together, Euclidean norm of
    the 2-D error) and per axis (``*_x``, ``*_y``), ``support_violation_max_m`` (largest
    distance of the ZMP outside the support polygon, 0 when always inside),
    ``support_margin_min_m``, ``jerk_peak`` [m/s^3], ``com_final_x_m``, ``samples``,
    and, for a WalkingResult, ``diverged``, ``step_median_ms`` / ``step_p99_ms`` (both
    axes) and ``axis_step_median_ms`` / ``axis_step_p99_ms`` (one EPSAC step),
    ``saturated_samples``, ``slack_max_m``, ``status_counts``.
    """
    e = np.asarray(result.zmp) - np.asarray(result.zmp_reference)
    n = e.shape[0]
    if n == 0:
        raise ProblemDefinitionError("the run has no samples")
    en = np.linalg.norm(e, axis=1)
    viol = plan.support_violation(np.asarray(result.t), np.asarray(result.zmp))
    out: dict[str, Any] = {
        "samples": int(n),
        "zmp_rms_m": float(np.sqrt(np.mean(en**2))),
        "zmp_rms_x_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "zmp_rms_y_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "zmp_max_error_m": float(en.max()),
        "zmp_max_error_x_m": float(np.abs(e[:, 0]).max()),
        "zmp_max_error_y_m": float(np.abs(e[:, 1]).max()),
        "support_violation_max_m": float(max(viol.max(), 0.0)),
        "support_margin_min_m": float(-viol.max()),
        "support_violation_samples": int(np.sum(viol > 0.0)),
        "jerk_peak": float(np.abs(result.jerk).max()),
        "com_final_x_m": float(result.state[-1, 0, 0]),
    }
    if isinstance(result, WalkingResult):
        out.update(
            {
                "diverged": bool(result.diverged),
                "step_median_ms": float(np.median(result.step_time) * 1e3),
                "step_p99_ms": float(np.percentile(result.step_time, 99) * 1e3),
                "axis_step_median_ms": float(np.median(result.axis_step_time) * 1e3),
                "axis_step_p99_ms": float(np.percentile(result.axis_step_time, 99) * 1e3),
                "saturated_samples": int(result.saturated.any(axis=1).sum()),
                "slack_max_m": float(result.slack.max(initial=0.0)),
                "status_counts": dict(result.status_counts),
            }
        )
    return out
