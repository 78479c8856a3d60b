"""ZMP preview control (Kajita et al. 2003, after Katayama et al. 1985): the walking baseline.

For one axis of the discrete cart-table ``X(k+1) = A X(k) + B u(k)``, ``p(k) = C X(k)``
(:mod:`robust_mpc.walking.cart_table`, jerk input ``u``), preview control minimises

    J = sum_k  Qe e(k)^2 + dX(k)' Qx dX(k) + R du(k)^2,     e(k) = p(k) - p_ref(k),

with ``dX(k) = X(k) - X(k-1)``, ``du(k) = u(k) - u(k-1)``, knowing ``p_ref`` ``NL``
samples ahead. The augmented (incremental) system with state ``[e(k); dX(k)]``::

    At = [[1, C A], [0, A]],  Bt = [[C B], [B]],  It = [1, 0, 0, 0]',  Qt = diag(Qe, Qx)

gives ``P`` from the discrete algebraic Riccati equation (``scipy.linalg.solve_discrete_are``)
and, with ``W = R + Bt' P Bt``::

    [Gi, Gx] = W^-1 Bt' P At                      (integral and state gains)
    Ac = At - Bt W^-1 Bt' P At                    (closed loop)
    Gd(1) = -Gi,  X(1) = -Ac' P It,
    Gd(j) = W^-1 Bt' X(j-1),  X(j) = Ac' X(j-1)   (j = 2 .. NL, preview gains)

and the control law

    u(k) = -Gi sum_{i=0..k} e(i) - Gx X(k) - sum_{j=1..NL} Gd(j) p_ref(k+j).

It is the exact optimum of ``J`` over an infinite horizon when ``p_ref`` stays constant
after ``k + NL`` (``tests/test_preview.py`` checks it against a batch least-squares
solution). Kajita's values: ``Qe = 1``, ``Qx = 0``, ``R = 1e-6``, 1.6 s of preview.

The error ``e`` uses the *measured* ZMP (``zmp_feedback="plant"``, the default of
:func:`simulate_preview`) so that a plant whose COM height differs from the design model
(zc = 0.38 m against 0.41 m in the paper) closes the loop through the real ZMP.

:func:`preview_jerk_sequence` returns what the controller would do over a window on its
design model: a feed-forward (e.g. the EPSAC base input ``u_base``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..exceptions import ProblemDefinitionError
from . import _validate as _v
from .cart_table import GRAVITY, CartTable, DiscreteCartTable

__all__ = [
    "PreviewController",
    "PreviewGains",
    "PreviewResult",
    "closed_loop_eigenvalues",
    "design_preview_controller",
    "preview_jerk_sequence",
    "simulate_preview",
    "start_offset",
]


@dataclass(frozen=True)
class PreviewGains:
    """Preview-control design for one cart-table axis (read-only arrays).

    Attributes
    ----------
    model : DiscreteCartTable, design model (its ``zc``, ``Ts``)
    Qe : float, weight on the ZMP error
    Qx : (3, 3) array, weight on the state increments
    R : float, weight on the jerk increments
    NL : int, preview length [samples]
    Gi : float, integral gain [m/s^3 per m]
    Gx : (3,) array, state gains
    Gd : (NL,) array, preview gains ``Gd(1) .. Gd(NL)``
    P : (4, 4) array, Riccati solution of the augmented system
    Ac : (4, 4) array, augmented closed-loop matrix
    """

    model: DiscreteCartTable
    Qe: float
    Qx: np.ndarray
    R: float
    NL: int
    Gi: float
    Gx: np.ndarray
    Gd: np.ndarray
    P: np.ndarray
    Ac: np.ndarray

    @property
    def Ts(self) -> float:
        """Sampling period [s]."""
        return self.model.Ts

    @property
    def preview_time(self) -> float:
        """``NL Ts`` [s]."""
        return self.NL * self.model.Ts


def design_preview_controller(
    zc: float,
    Ts: float,
    *,
    Qe: float = 1.0,
    R: float = 1e-6,
    Qx: np.ndarray | None = None,
    preview_time: float = 1.6,
    g: float = GRAVITY,
) -> PreviewGains:
    """Design Kajita's ZMP preview controller for a cart-table of height ``zc``.

    Parameters
    ----------
    zc : float, design COM height [m], > 0 (paper: 0.41)
    Ts : float, sampling period [s], > 0 (paper: 0.005)
    Qe : float, ZMP-error weight, > 0
    R : float, jerk-increment weight, > 0
    Qx : (3, 3) array or None, state-increment weight, symmetric positive semi-definite;
        None: zero (Kajita's choice)
    preview_time : float, preview length [s], >= Ts; ``NL = round(preview_time / Ts)``
    g : float, gravity [m/s^2]

    Returns
    -------
    PreviewGains
    """
    model = CartTable(zc, g=g).discretize(Ts)
    Qe = _v.positive("Qe", Qe)
    R = _v.positive("R", R)
    preview_time = _v.positive("preview_time", preview_time, " s")
    NL = int(round(preview_time / model.Ts))
    if NL < 1:
        raise ProblemDefinitionError(
            f"preview_time must be >= Ts (got preview_time={preview_time}, Ts={model.Ts})"
        )
    if Qx is None:
        Qx_ = np.zeros((3, 3))
    else:
        Qx_ = _v.finite_array("Qx", Qx, shape=(3, 3))
        if not np.allclose(Qx_, Qx_.T) or np.linalg.eigvalsh(0.5 * (Qx_ + Qx_.T)).min() < -1e-12:
            raise ProblemDefinitionError(
                "Qx must be symmetric positive semi-definite (got a matrix that is not)"
            )
    A, B, C = model.Ad, model.Bd, model.Cd
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    It = np.array([[1.0], [0.0], [0.0], [0.0]])
    Qt = np.block([[np.array([[Qe]]), np.zeros((1, 3))], [np.zeros((3, 1)), Qx_]])
    Rm = np.array([[R]])
    try:
        P = scipy.linalg.solve_discrete_are(At, Bt, Qt, Rm)
    except (np.linalg.LinAlgError, ValueError) as exc:  # pragma: no cover - defensive
        raise ProblemDefinitionError(
            f"the preview-control Riccati equation has no solution ({exc})"
        ) from None
    W = R + float((Bt.T @ P @ Bt)[0, 0])
    K = (Bt.T @ P @ At) / W  # (1, 4)
    Gi = float(K[0, 0])
    Gx = K[0, 1:].copy()
    Ac = At - Bt @ K
    Gd = np.empty(NL)
    Gd[0] = -Gi
    X = -Ac.T @ P @ It
    for j in range(1, NL):
        Gd[j] = float((Bt.T @ X)[0, 0]) / W
        X = Ac.T @ X
    return PreviewGains(
        model=model,
        Qe=Qe,
        Qx=_v.read_only(Qx_),
        R=R,
        NL=NL,
        Gi=Gi,
        Gx=_v.read_only(Gx),
        Gd=_v.read_only(Gd),
        P=_v.read_only(P),
        Ac=_v.read_only(Ac),
    )


def closed_loop_eigenvalues(gains: PreviewGains, *, plant_zc: float | None = None) -> np.ndarray:
    """Eigenvalues of the preview-control loop on a plant of COM height ``plant_zc``.

    The loop state is ``[X(k); sum_{i<k} e(i)]``; the integral uses the plant's ZMP
    ``x - (plant_zc / g) xddot``. All moduli < 1 means stable.

    Parameters
    ----------
    gains : PreviewGains
    plant_zc : float or None, plant COM height [m]; None: the design ``zc``
    """
    m = gains.model
    zc_p = m.zc if plant_zc is None else _v.positive("plant_zc", plant_zc, " m")
    Cp = np.array([[1.0, 0.0, -zc_p / m.g]])
    A, B = m.Ad, m.Bd
    Gx = gains.Gx[None, :]
    top = np.hstack([A - B @ (gains.Gi * Cp + Gx), -B * gains.Gi])
    bottom = np.hstack([Cp, np.ones((1, 1))])
    return np.linalg.eigvals(np.vstack([top, bottom]))


def _as_axes(name: str, arr: np.ndarray) -> tuple[np.ndarray, bool]:
    a = _v.finite_array(name, arr)
    if a.ndim == 1:
        return a[:, None], True
    if a.ndim != 2:
        raise ProblemDefinitionError(f"{name} must have shape (K,) or (K, n_axes) (got {a.shape})")
    return a, False


def start_offset(
    gains: PreviewGains,
    state: np.ndarray,
    zmp_reference: np.ndarray,
    *,
    u_prev: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Constant of the preview law for a controller that starts now.

    Kajita's law is the sum over time of the incremental optimum
    ``du(k) = -Gi e(k) - Gx dX(k) - sum_j Gd(j) dp_ref(k+j)``; summing from the start
    ``k = 0`` leaves the constant ``c = u(-1) + Gx X(-1) + sum_j Gd(j) p_ref(j-1)``, so that
    ``u(k) = c - Gi sum_{i<=k} e(i) - Gx X(k) - sum_j Gd(j) p_ref(k+j)``. It is ~0 when the
    robot starts at rest under a reference that is constant over the first preview window,
    and it removes the jerk kick of the plain law when the first window already holds a
    reference change. Here ``X(-1) = X(0)`` (no motion before the start).

    Parameters
    ----------
    gains : PreviewGains
    state : (n_axes, 3) array, ``X(0)``
    zmp_reference : (M, n_axes) array, ``p_ref(0), p_ref(1), ...`` (padded to NL samples)
    u_prev : float or (n_axes,) array, jerk applied before the start [m/s^3]

    Returns
    -------
    (n_axes,) array [m/s^3]
    """
    X = np.asarray(state, dtype=float).reshape(-1, 3)
    n = X.shape[0]
    ref = np.asarray(zmp_reference, dtype=float).reshape(-1, n)
    window = _padded(ref, gains.NL)
    return np.broadcast_to(np.asarray(u_prev, dtype=float), (n,)) + X @ gains.Gx + gains.Gd @ window


class PreviewController:
    """Stateful preview controller for ``n_axes`` identical cart-table axes (x, y).

    Parameters
    ----------
    gains : PreviewGains
    n_axes : int, number of axes controlled with the same gains, >= 1

    Notes
    -----
    ``integral`` holds ``sum_{i<k} e(i)`` and ``offset`` the constant of
    :func:`start_offset`; both are set at the first :meth:`step` (or by :meth:`reset`).
    """

    def __init__(self, gains: PreviewGains, *, n_axes: int = 2) -> None:
        if not isinstance(gains, PreviewGains):
            raise ProblemDefinitionError(
                f"gains must be a PreviewGains (got {type(gains).__name__})"
            )
        self.gains = gains
        self.n_axes = _v.integer_at_least("n_axes", n_axes, 1)
        self.integral = np.zeros(self.n_axes)
        self.offset: np.ndarray | None = None

    def reset(
        self,
        state: np.ndarray | None = None,
        zmp_reference: np.ndarray | None = None,
        *,
        u_prev: np.ndarray | float = 0.0,
    ) -> None:
        """Forget the past: zero integral; the offset is recomputed from ``state`` and
        ``zmp_reference`` (``p_ref(k) ..``) if given, else at the next :meth:`step`."""
        self.integral = np.zeros(self.n_axes)
        self.offset = None
        if state is not None and zmp_reference is not None:
            self.offset = start_offset(self.gains, state, zmp_reference, u_prev=u_prev)

    def step(self, state: np.ndarray, zmp: np.ndarray, zmp_reference: np.ndarray) -> np.ndarray:
        """Jerk to apply now.

        Parameters
        ----------
        state : (n_axes, 3) array, ``[x, xdot, xddot]`` per axis (measured or estimated)
        zmp : (n_axes,) array, measured ZMP now [m]
        zmp_reference : (NL + 1, n_axes) array, ``p_ref(k) .. p_ref(k + NL)`` [m]

        Returns
        -------
        (n_axes,) array, jerk [m/s^3]
        """
        g = self.gains
        X = np.asarray(state, dtype=float).reshape(self.n_axes, 3)
        r = np.asarray(zmp_reference, dtype=float).reshape(g.NL + 1, self.n_axes)
        if self.offset is None:
            self.offset = start_offset(g, X, r)
        self.integral = self.integral + (np.asarray(zmp, dtype=float).reshape(self.n_axes) - r[0])
        return self.offset - g.Gi * self.integral - X @ g.Gx - g.Gd @ r[1:]

    def rollout(
        self, state: np.ndarray, zmp_reference: np.ndarray, *, n_samples: int
    ) -> np.ndarray:
        """What this controller would apply over the next ``n_samples`` on its design model
        (its own state is not changed); see :func:`preview_jerk_sequence`."""
        X = np.asarray(state, dtype=float).reshape(self.n_axes, 3)
        offset = (
            self.offset
            if self.offset is not None
            else start_offset(
                self.gains, X, np.asarray(zmp_reference, dtype=float).reshape(-1, self.n_axes)
            )
        )
        return preview_jerk_sequence(
            self.gains,
            X,
            zmp_reference,
            n_samples=n_samples,
            error_integral=self.integral,
            offset=offset,
        )


class ZmpTrace:
    """COM and ZMP-error views shared by the closed-loop results (``state``, ``zmp`` and
    ``zmp_reference`` with time on the leading axis)."""

    state: np.ndarray
    zmp: np.ndarray
    zmp_reference: np.ndarray

    @property
    def com(self) -> np.ndarray:
        """(K, n_axes) COM position [m]."""
        return self.state[..., 0]

    @property
    def error(self) -> np.ndarray:
        """(K, n_axes) ZMP tracking error ``p - p_ref`` [m]."""
        return self.zmp - self.zmp_reference

    @property
    def rms_error(self) -> np.ndarray:
        """(n_axes,) RMS of the tracking error [m]."""
        return np.sqrt(np.mean(self.error**2, axis=0))

    @property
    def max_error(self) -> np.ndarray:
        """(n_axes,) largest absolute tracking error [m]."""
        return np.max(np.abs(self.error), axis=0)


@dataclass(frozen=True)
class PreviewResult(ZmpTrace):
    """Closed-loop preview-control run (read-only arrays; K samples, leading axis time).

    Attributes
    ----------
    t : (K,) array [s]
    state : (K, n_axes, 3) array, plant state ``[x, xdot, xddot]`` at each sample
    zmp : (K, n_axes) array, plant ZMP [m]
    zmp_reference : (K, n_axes) array [m]
    jerk : (K, n_axes) array, applied input [m/s^3]
    plant_zc : float, plant COM height [m]
    """

    t: np.ndarray
    state: np.ndarray
    zmp: np.ndarray
    zmp_reference: np.ndarray
    jerk: np.ndarray
    plant_zc: float


def _padded(ref: np.ndarray, length: int) -> np.ndarray:
    if len(ref) >= length:
        return ref[:length]
    return np.vstack([ref, np.repeat(ref[-1:], length - len(ref), axis=0)])


def simulate_preview(
    gains: PreviewGains,
    zmp_reference: np.ndarray,
    *,
    plant_zc: float | None = None,
    x0: np.ndarray | None = None,
    zmp_feedback: str = "plant",
    start: str = "rest",
) -> PreviewResult:
    """Run preview control in closed loop on a cart-table plant.

    Parameters
    ----------
    gains : PreviewGains, designed on the model ``zc``
    zmp_reference : (K,) or (K, n_axes) array, reference sampled at ``gains.Ts``; the
        preview past the end is padded with the last value [m]
    plant_zc : float or None, plant COM height [m]; None: the design ``zc``
    x0 : (n_axes, 3) array or None, initial plant state; None: at rest under the first
        reference sample
    zmp_feedback : ``"plant"`` (error integral on the plant's ZMP, default) or ``"model"``
        (on the design model's output ``C X``, i.e. a computed ZMP)
    start : ``"rest"`` (default: the controller starts now, with the constant of
        :func:`start_offset`; the optimum from rest) or ``"plain"`` (Kajita's law without
        the constant, as if it had been running under a constant reference)

    Returns
    -------
    PreviewResult
    """
    ref, _ = _as_axes("zmp_reference", zmp_reference)
    K, n = ref.shape
    m = gains.model
    zc_p = m.zc if plant_zc is None else _v.positive("plant_zc", plant_zc, " m")
    if zmp_feedback not in ("plant", "model"):
        raise ProblemDefinitionError(
            f"zmp_feedback must be 'plant' or 'model' (got {zmp_feedback!r})"
        )
    if start not in ("rest", "plain"):
        raise ProblemDefinitionError(f"start must be 'rest' or 'plain' (got {start!r})")
    if x0 is None:
        X = np.zeros((n, 3))
        X[:, 0] = ref[0]
    else:
        X = _v.finite_array("x0", x0, shape=(n, 3)).copy()
    c_fb = (zc_p if zmp_feedback == "plant" else m.zc) / m.g
    c_out = zc_p / m.g
    rp = _padded(ref, K + gains.NL)
    A, b = m.Ad, m.Bd[:, 0]
    AT = A.T
    Gi, Gx, Gd = gains.Gi, gains.Gx, gains.Gd
    offset = start_offset(gains, X, rp) if start == "rest" else np.zeros(n)
    states = np.empty((K, n, 3))
    jerks = np.empty((K, n))
    esum = np.zeros(n)
    # preview term for all samples at once: sum_j Gd(j) r(k + j), k = 0..K-1
    preview = np.empty((K, n))
    for a in range(n):
        preview[:, a] = np.correlate(rp[1:, a], Gd, mode="valid")[:K]
    for k in range(K):
        states[k] = X
        esum += X[:, 0] - c_fb * X[:, 2] - ref[k]
        u = offset - Gi * esum - X @ Gx - preview[k]
        jerks[k] = u
        X = X @ AT + u[:, None] * b
    zmp = states[..., 0] - c_out * states[..., 2]
    return PreviewResult(
        t=_v.read_only(np.arange(K) * m.Ts),
        state=_v.read_only(states),
        zmp=_v.read_only(zmp),
        zmp_reference=_v.read_only(ref),
        jerk=_v.read_only(jerks),
        plant_zc=zc_p,
    )


def preview_jerk_sequence(
    gains: PreviewGains,
    state: np.ndarray,
    zmp_reference: np.ndarray,
    *,
    n_samples: int,
    error_integral: np.ndarray | float = 0.0,
    offset: np.ndarray | float | None = None,
) -> np.ndarray:
    """Jerks the preview controller would apply over the next ``n_samples`` samples.

    A roll-out of the closed loop on the design model from ``state``: use it as a
    feed-forward or as the EPSAC base input ``u_base(t+k|t)``, k = 0 .. n_samples-1.

    Parameters
    ----------
    gains : PreviewGains
    state : (3,) or (n_axes, 3) array, current state ``X(k)``
    zmp_reference : (M,) or (M, n_axes) array, ``p_ref(k), p_ref(k+1), ...``; padded with
        its last value up to ``n_samples + NL`` samples [m]
    n_samples : int, window length, >= 1
    error_integral : float or (n_axes,) array, ``sum_{i<k} e(i)`` of the running controller
    offset : float, (n_axes,) array or None, the running controller's constant
        (:func:`start_offset`); None: a controller that starts now from rest

    Returns
    -------
    (n_samples,) or (n_samples, n_axes) array, jerk [m/s^3]
    """
    n_samples = _v.integer_at_least("n_samples", n_samples, 1)
    X = _v.finite_array("state", state)
    single = X.ndim == 1
    if X.shape[-1] != 3 or X.ndim > 2:
        raise ProblemDefinitionError(f"state must have shape (3,) or (n_axes, 3) (got {X.shape})")
    X = X.reshape(-1, 3).copy()
    n = X.shape[0]
    ref = _v.finite_array("zmp_reference", zmp_reference)
    if ref.ndim == 1 and single:
        ref = ref[:, None]
    if ref.ndim != 2 or ref.shape[1] != n or ref.shape[0] < 1:
        raise ProblemDefinitionError(
            f"zmp_reference must have shape (M,{'' if single else f' {n}'}) with M >= 1 "
            f"(got {np.shape(zmp_reference)})"
        )
    esum = (
        np.broadcast_to(_v.finite_array("error_integral", error_integral), (n,))
        .astype(float)
        .copy()
    )
    rp = _padded(ref, n_samples + gains.NL)
    if offset is None:
        c0 = start_offset(gains, X, rp)
    else:
        c0 = np.broadcast_to(_v.finite_array("offset", offset), (n,)).astype(float)
    m = gains.model
    c = m.zc / m.g
    AT, b = m.Ad.T, m.Bd[:, 0]
    out = np.empty((n_samples, n))
    for k in range(n_samples):
        esum += X[:, 0] - c * X[:, 2] - rp[k]
        u = c0 - gains.Gi * esum - X @ gains.Gx - gains.Gd @ rp[k + 1 : k + 1 + gains.NL]
        out[k] = u
        X = X @ AT + u[:, None] * b
    return out[:, 0] if single else out
