"""Cart-table gait generators: two decoupled cart-table axes (x, y), jerk input, ZMP output.

:class:`PreviewGenerator` is Kajita's preview control; :class:`EpsacGenerator` is (Robust)
EPSAC on each axis with the ZMP bounds soft in the QP and the eq. (16) saturation;
:class:`PreviewRollout` rolls the preview-control closed loop out over a window (the
EPSAC base input ``u_base``); :func:`nominal_com_trajectory` is the preview-control COM of a
nominal plan.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from .cart_table import CartTable, jerk_bounds
from .gait import GaitPlan
from .preview import PreviewController, design_preview_controller

__all__ = [
    "CartTableGenerator",
    "EpsacGenerator",
    "PreviewGenerator",
    "PreviewRollout",
    "nominal_com_trajectory",
]


# ============================================================================ generators
class CartTableGenerator:
    """Base class: two decoupled cart-table axes (x, y), jerk input, ZMP output.

    Subclasses implement :meth:`jerk`. ``zc`` [m] and ``Ts`` [s] define the model.
    """

    name = "base"

    def __init__(self, zc: float, Ts: float) -> None:
        self.zc = float(zc)
        self.Ts = float(Ts)
        self.model = CartTable(self.zc).discretize(self.Ts)
        self.horizon = 1

    def reset(self, state: np.ndarray, zmp_reference: np.ndarray) -> None:
        """Start from ``state`` (2, 3) with the window ``zmp_reference`` (n, 2)."""

    def jerk(self, state: np.ndarray, zmp_reference: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """Jerk (2,) to apply now.

        Parameters
        ----------
        state : (2, 3) model state ``[x, xdot, xddot]`` per axis (after feedback)
        zmp_reference : (horizon + 1, 2) ``p_ref(k) .. p_ref(k + horizon)`` [m]
        bounds : (horizon + 1, 4) ZMP bounds ``[x_min, x_max, y_min, y_max]`` at the same
            samples [m]
        """
        raise NotImplementedError

    def zmp(self, state: np.ndarray) -> np.ndarray:
        """Model ZMP (2,) of a state (2, 3)."""
        return state[:, 0] - (self.zc / self.model.g) * state[:, 2]


class PreviewGenerator(CartTableGenerator):
    """Kajita's preview control (:mod:`robust_mpc.walking.preview`), the fallback generator.

    The integral of the ZMP error uses the model ZMP of the (fed-back) state.
    """

    name = "preview"

    def __init__(self, zc: float, Ts: float, *, preview_time: float = 1.6, R: float = 1e-6) -> None:
        super().__init__(zc, Ts)
        self.gains = design_preview_controller(zc, Ts, preview_time=preview_time, R=R)
        self.controller = PreviewController(self.gains, n_axes=2)
        self.horizon = self.gains.NL

    def reset(self, state, zmp_reference) -> None:
        self.controller.reset(state, zmp_reference)

    def jerk(self, state, zmp_reference, bounds) -> np.ndarray:
        return self.controller.step(state, self.zmp(state), zmp_reference)


class PreviewRollout:
    """Fast roll-out of the preview-control closed loop: the same jerks as
    :func:`~robust_mpc.walking.preview.preview_jerk_sequence`, by superposition.

    With ``s_k = [sum_{i<k} e(i), X_k]`` the loop is linear:
    ``u_k = -K s_k + f_k``, ``s_(k+1) = M s_k + N f_k + E r_k`` where
    ``f_k = c + Gi r_k - Gd . r(k+1 .. k+NL)``, ``K = [Gi, Gi C + Gx]``. The responses of
    ``u`` to ``s_0``, to ``f`` and to ``r`` are computed once (``Phi``, ``Psi_f``,
    ``Psi_r``); a roll-out is then three products instead of a Python loop of ``n`` steps.
    """

    def __init__(self, gains, n_samples: int) -> None:
        m = gains.model
        C = np.asarray(m.Cd, dtype=float).reshape(3)
        A = np.asarray(m.Ad, dtype=float)
        B = np.asarray(m.Bd, dtype=float).reshape(3)
        Gi, Gx = float(gains.Gi), np.asarray(gains.Gx, dtype=float).reshape(3)
        K = np.concatenate([[Gi], Gi * C + Gx])
        M = np.zeros((4, 4))
        M[0, 0], M[0, 1:] = 1.0, C
        M[1:, 1:] = A
        M[1:, :] -= np.outer(B, K)
        Nv = np.concatenate([[0.0], B])
        E = np.array([-1.0, 0.0, 0.0, 0.0])
        n = int(n_samples)
        Phi = np.empty((n, 4))
        S = np.eye(4)
        h_f = np.empty(n)  # u response to a unit f at time 0
        h_r = np.empty(n)
        sf, sr = np.zeros(4), np.zeros(4)
        for k in range(n):
            Phi[k] = -K @ S
            S = M @ S
            h_f[k] = (1.0 if k == 0 else 0.0) - K @ sf
            h_r[k] = -K @ sr
            sf = M @ sf + (Nv if k == 0 else 0.0)
            sr = M @ sr + (E if k == 0 else 0.0)
        idx = np.subtract.outer(np.arange(n), np.arange(n))
        low = idx >= 0
        self.Phi = Phi
        self.Psi_f = np.where(low, h_f[np.clip(idx, 0, n - 1)], 0.0)
        self.Psi_r = np.where(low, h_r[np.clip(idx, 0, n - 1)], 0.0)
        self.gains = gains
        self.n = n
        self.Gi = Gi

    def __call__(
        self, state: np.ndarray, zmp_reference: np.ndarray, *, error_integral, offset
    ) -> np.ndarray:
        """Jerks (n, n_axes) like ``preview_jerk_sequence`` (same arguments)."""
        from numpy.lib.stride_tricks import sliding_window_view

        g = self.gains
        X = np.asarray(state, dtype=float).reshape(-1, 3)
        na = X.shape[0]
        ref = np.asarray(zmp_reference, dtype=float).reshape(-1, na)
        need = self.n + g.NL
        if len(ref) < need:
            ref = np.vstack([ref, np.repeat(ref[-1:], need - len(ref), axis=0)])
        out = np.empty((self.n, na))
        esum = np.broadcast_to(np.asarray(error_integral, dtype=float), (na,))
        c0 = np.broadcast_to(np.asarray(offset, dtype=float), (na,))
        for i in range(na):
            r = ref[:need, i]
            win = sliding_window_view(r[1:], g.NL)[: self.n]
            f = c0[i] + self.Gi * r[: self.n] - win @ g.Gd
            s0 = np.concatenate([[esum[i]], X[i]])
            out[:, i] = self.Phi @ s0 + self.Psi_f @ f + self.Psi_r @ r[: self.n]
        return out


class EpsacGenerator(CartTableGenerator):
    """(Robust) EPSAC on each cart-table axis, ZMP bounds soft in the QP, eq. (16) saturation.

    Parameters
    ----------
    zc, Ts : model height [m] and period [s]
    N2, Nu : prediction and control horizons (paper: 400, 10)
    robust : bool, Robust EPSAC (``sigma_map="affine"``) or plain EPSAC
    base : {"preview", "shifted", "hold"}
        base input sequence ``u_base``: the preview controller's roll-out on the model
        (feed-forward), the shifted previous optimum, or the last input held
    saturate : bool, clip the applied jerk to the interval that keeps the next model ZMP
        inside the bounds (the paper's "dynamically adjusted input constraint", eq. 16)
    soft_bounds : bool, ZMP bounds as soft output constraints over the horizon
    alpha : reference filter
    """

    name = "epsac"

    def __init__(
        self,
        zc: float,
        Ts: float,
        *,
        N2: int = 400,
        Nu: int = 10,
        robust: bool = True,
        base: str = "preview",
        saturate: bool = True,
        soft_bounds: bool = True,
        alpha: float = 0.0,
        solver: str = "qpoases",
    ) -> None:
        super().__init__(zc, Ts)
        from ..models import LinearModel
        from ..robust_epsac import RobustEpsac

        if base not in ("preview", "shifted", "hold"):
            raise ProblemDefinitionError(
                f"base must be 'preview', 'shifted' or 'hold' (got {base!r})"
            )
        m = self.model
        lm = LinearModel.from_discrete(m.Ad, m.Bd, m.Cd, m.Dd, Ts=Ts, name="cart-table")
        kw: dict[str, Any] = dict(
            sigma_map="affine" if robust else "identity",
            alpha=alpha,
            structure="realigned",
            solver=solver,
            base="shifted" if base == "shifted" else "hold",
            on_failure="fallback",
            on_infeasible="fallback",
        )
        if soft_bounds:
            kw.update(y_min=-np.inf, y_max=np.inf, output_constraints="soft")
        self.axes = [RobustEpsac(lm, N2, Nu, **kw) for _ in range(2)]
        self.N2, self.Nu = int(N2), int(Nu)
        self.base = base
        self.saturate = bool(saturate)
        self.soft_bounds = bool(soft_bounds)
        self.robust = bool(robust)
        self.name = "robust-epsac" if robust else "epsac"
        self.horizon = self.N2
        self.preview: PreviewController | None = None
        if base == "preview":
            self.preview = PreviewController(design_preview_controller(zc, Ts), n_axes=2)
            self.horizon = max(self.N2, self.N2 + self.preview.gains.NL)
            self.rollout = PreviewRollout(self.preview.gains, self.N2)
        self.saturated = 0
        self.fallbacks = 0

    def reset(self, state, zmp_reference) -> None:
        for a, x in zip(self.axes, state, strict=True):
            a.reset(x0=x)
        if self.preview is not None:
            self.preview.reset(state, zmp_reference)

    def jerk(self, state, zmp_reference, bounds) -> np.ndarray:
        N2 = self.N2
        ub = None
        if self.preview is not None:
            zmp = self.zmp(state)
            # advance the preview controller's integral as if it ran, then roll it out
            if self.preview.offset is None:
                self.preview.reset(state, zmp_reference)
            ub = self.rollout(
                state,
                zmp_reference,
                error_integral=self.preview.integral,
                offset=self.preview.offset,
            )
            self.preview.integral = self.preview.integral + (zmp - zmp_reference[0])
        out = np.empty(2)
        y_now = self.zmp(state)
        for i, ctl in enumerate(self.axes):
            kw: dict[str, Any] = {}
            if self.soft_bounds:
                kw["y_min"] = bounds[1 : N2 + 1, 2 * i]
                kw["y_max"] = bounds[1 : N2 + 1, 2 * i + 1]
            if ub is not None:
                kw["u_base"] = ub[:, i]
            res = ctl.step(y_now[i], zmp_reference[1 : N2 + 1, i], x=state[i], **kw)
            u = float(res.u[0])
            if res.fallback:
                self.fallbacks += 1
            if self.saturate:
                lo, hi = jerk_bounds(
                    state[i], float(bounds[1, 2 * i]), float(bounds[1, 2 * i + 1]), model=self.model
                )
                if u < lo or u > hi:
                    self.saturated += 1
                    u = min(max(u, lo), hi)
            out[i] = u
        return out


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
