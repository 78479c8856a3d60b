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

The error ``e`` uses the *measured* ZMP (the closed loop
:func:`robust_mpc.walking.loop.simulate` hands the plant's ZMP to the generator) so that a
plant whose COM height differs from the design model (zc = 0.38 m against 0.41 m in the
paper) closes the loop through the real ZMP.

:func:`preview_jerk_sequence` returns what the controller would do over a window on its
design model (the reference loop); :class:`PreviewRollout` is the same roll-out as one
matrix product (the EPSAC base input ``u_base`` of the walking generator).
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
    "PreviewRollout",
    "closed_loop_eigenvalues",
    "design_preview_controller",
    "preview_jerk_sequence",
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


def _padded(ref: np.ndarray, length: int) -> np.ndarray:
    if len(ref) >= length:
        return ref[:length]
    return np.vstack([ref, np.repeat(ref[-1:], length - len(ref), axis=0)])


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


class PreviewRollout:
    """Preview-control roll-out as one matrix product (a fast :func:`preview_jerk_sequence`).

    The roll-out of the preview law on its design model is linear in the state ``X``, the
    error integral, the constant ``c`` and the reference window, so its matrices are built
    once (one batched call of :func:`preview_jerk_sequence` on unit inputs) and each call is
    a product with a ``(n_samples, n_samples + NL)`` matrix.

    Parameters
    ----------
    gains : PreviewGains
    n_samples : int, window length (the EPSAC ``N2``), >= 1
    """

    def __init__(self, gains: PreviewGains, n_samples: int) -> None:
        if not isinstance(gains, PreviewGains):
            raise ProblemDefinitionError(
                f"gains must be a PreviewGains (got {type(gains).__name__})"
            )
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
        """Jerks ``u(k .. k+n_samples-1)`` (no checks: the generator's inner loop).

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

    def __call__(
        self,
        state: np.ndarray,
        zmp_reference: np.ndarray,
        *,
        error_integral: np.ndarray | float,
        offset: np.ndarray | float,
    ) -> np.ndarray:
        """Like :func:`preview_jerk_sequence` (same arguments; the reference is padded with
        its last value or cut to ``n_samples + NL`` samples): (n_samples, n_axes) [m/s^3]."""
        X = np.asarray(state, dtype=float).reshape(-1, 3)
        n = X.shape[0]
        ref = _padded(np.asarray(zmp_reference, dtype=float).reshape(-1, n), self.n_reference)
        esum = np.broadcast_to(np.asarray(error_integral, dtype=float), (n,))
        c0 = np.broadcast_to(np.asarray(offset, dtype=float), (n,))
        return self.sequence(X, ref, error_integral=esum, offset=c0)
