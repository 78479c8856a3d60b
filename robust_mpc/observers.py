"""State estimation from measured outputs: a Kalman filter and an extended Kalman filter.

The estimation model is the controller's model with additive Gaussian noise::

    x(t+1) = f(x(t), u(t)) + w(t),    w ~ N(0, Q)      (process noise)
    y(t)   = h(x(t), u(t-1)) + v(t),  v ~ N(0, R)      (measurement noise)

with ``f(x, u) = A x + B u``, ``h(x, u) = C x + D u`` for a
:class:`~robust_mpc.models.LinearModel` (:class:`KalmanFilter`) and the discretised map
``F`` and output map ``h`` of a :class:`~robust_mpc.models.NonlinearModel`
(:class:`ExtendedKalmanFilter`, which linearises both about the current estimate with
CasADi's algorithmic differentiation). ``y(t)`` sees the input applied over the last
sample, as in :func:`~robust_mpc.simulation.simulate`.

One sample of the filter is a time update (:meth:`~GaussianFilter.predict`) with the input
applied, then a measurement update (:meth:`~GaussianFilter.correct`) with the new output;
:meth:`~GaussianFilter.update` does both in one call. ``x0`` and ``P0`` are the prior mean
and covariance of the state at the first measurement.

Disturbance states (offset-free estimation). ``disturbance="input"`` appends ``nu`` states
``d`` with ``x(t+1) = f(x, u + d)``, ``y = h(x, u + d)``; ``disturbance="output"`` appends
``ny`` states with ``y = h(x, u) + d``. Both are random walks ``d(t+1) = d(t) + w_d(t)``,
``w_d ~ N(0, disturbance_noise)``: the filter estimates a constant unmeasured disturbance
without bias. The augmented model (:attr:`GaussianFilter.model`) is the one to give a
controller that predicts with the estimated disturbance held constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from . import _validation as v
from .exceptions import MeasurementError, ProblemDefinitionError
from .models import LinearModel, NonlinearModel

__all__ = [
    "DISTURBANCE_STATES",
    "NAN_POLICIES",
    "ExtendedKalmanFilter",
    "FilterSpec",
    "GaussianFilter",
    "KalmanFilter",
]

DISTURBANCE_STATES = ("none", "input", "output")
NAN_POLICIES = ("raise", "skip")
_SYM_TOL = 1e-9  # relative asymmetry accepted in a covariance matrix


def _readonly(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def covariance(name: str, value: Any, n: int, *, definite: bool) -> np.ndarray:
    """A validated (n, n) covariance matrix.

    A scalar ``s`` means ``s * I``, a vector of ``n`` entries a diagonal matrix. The result
    is finite, symmetric and positive definite (``definite=True``) or semi-definite.
    """
    want = "positive definite" if definite else "positive semi-definite"
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(
            f"{name} must be a number, a vector of {n} variances or a ({n}, {n}) matrix "
            f"(got {v._short(value)})"
        ) from exc
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    elif arr.ndim == 1 and arr.size == n:
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        raise ProblemDefinitionError(
            f"{name} must be a number, a vector of {n} variances or a ({n}, {n}) matrix "
            f"(got shape {arr.shape})"
        )
    if not np.all(np.isfinite(arr)):
        raise ProblemDefinitionError(
            f"{name} must contain only finite numbers (got {v._short(value)})"
        )
    scale = max(1.0, float(np.abs(arr).max()))
    asym = float(np.abs(arr - arr.T).max())
    if asym > _SYM_TOL * scale:
        raise ProblemDefinitionError(
            f"{name} must be symmetric (got max |{name} - {name}'| = {asym:.3g})"
        )
    arr = 0.5 * (arr + arr.T)
    lam = float(np.linalg.eigvalsh(arr).min())
    if (definite and lam <= _SYM_TOL * scale) or (not definite and lam < -_SYM_TOL * scale):
        raise ProblemDefinitionError(
            f"{name} must be symmetric {want} (got smallest eigenvalue {lam:.3g})"
        )
    return arr


def _undetectable_mode(A: np.ndarray, C: np.ndarray) -> complex | None:
    """An eigenvalue of ``A`` on or outside the unit circle that ``C`` does not see (PBH
    test), or None when ``(A, C)`` is detectable."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1.0 - 1e-9:
            continue
        M = np.vstack([lam * np.eye(n) - A, C.astype(complex)])
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] <= 1e-9 * max(1.0, s[0]):
            return complex(lam)
    return None


@dataclass(frozen=True)
class FilterSpec:
    """The validated settings of a filter (read-only).

    Attributes
    ----------
    Q : (nx, nx) process-noise covariance of the model's states.
    R : (ny, ny) measurement-noise covariance.
    x0 : (nx + nd,) prior mean of the (augmented) state at the first measurement.
    P0 : (nx + nd, nx + nd) prior covariance of the (augmented) state.
    disturbance : "none", "input" or "output": the appended disturbance states.
    disturbance_noise : (nd, nd) covariance of the disturbance random walk (0x0 if none).
    steady_state : the gain is the stationary one from the DARE (KalmanFilter only).
    nan_policy : "raise" or "skip" (see :meth:`GaussianFilter.correct`).
    """

    Q: np.ndarray
    R: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    disturbance: str
    disturbance_noise: np.ndarray
    steady_state: bool
    nan_policy: str

    def __post_init__(self) -> None:
        for name in ("Q", "R", "x0", "P0", "disturbance_noise"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def Q_augmented(self) -> np.ndarray:
        """Process-noise covariance of the augmented state, ``blkdiag(Q, disturbance_noise)``."""
        return scipy.linalg.block_diag(self.Q, self.disturbance_noise)


class GaussianFilter:
    """What the Kalman filter and the extended Kalman filter share (not used directly).

    Attributes
    ----------
    spec : FilterSpec
    model : the estimation model (the plant model, augmented with disturbance states).
    plant_model : the model the filter was built on.
    nx : int, size of the estimate (plant states + disturbance states).
    n_states : int, plant states (the first ``n_states`` entries of the estimate).
    nd : int, disturbance states (the last ``nd`` entries).
    """

    _frozen = False

    def __init__(
        self,
        plant_model: LinearModel | NonlinearModel,
        *,
        Q: Any,
        R: Any,
        x0: Any,
        P0: Any,
        disturbance: str,
        disturbance_noise: Any,
        steady_state: bool,
        nan_policy: str,
    ) -> None:
        self.plant_model = plant_model
        n, nu, ny = plant_model.nx, plant_model.nu, plant_model.ny
        dist = v.choice("disturbance", disturbance, DISTURBANCE_STATES)
        nd = {"none": 0, "input": nu, "output": ny}[dist]
        if nd and disturbance_noise is None:
            raise ProblemDefinitionError(
                f"disturbance_noise is required with disturbance={dist!r}: the covariance of "
                f"the disturbance random walk, a number or ({nd}, {nd}) (got None)"
            )
        if not nd and disturbance_noise is not None:
            raise ProblemDefinitionError(
                "disturbance_noise needs disturbance='input' or 'output' "
                f"(got disturbance='none', disturbance_noise={v._short(disturbance_noise)})"
            )
        Qd = (
            covariance("disturbance_noise", disturbance_noise, nd, definite=True)
            if nd
            else np.zeros((0, 0))
        )
        if not isinstance(steady_state, bool):
            raise ProblemDefinitionError(
                f"steady_state must be True or False (got {v._short(steady_state)})"
            )
        na = n + nd
        self.n_states, self.nd, self.nx = n, nd, na
        self.nu, self.ny = nu, ny
        self.spec = FilterSpec(
            Q=covariance("Q", Q, n, definite=False),
            R=covariance("R", R, ny, definite=True),
            x0=self._prior_mean(x0),
            P0=covariance("P0", 1.0 if P0 is None else P0, na, definite=False),
            disturbance=dist,
            disturbance_noise=Qd,
            steady_state=steady_state,
            nan_policy=v.choice("nan_policy", nan_policy, NAN_POLICIES),
        )
        self._Qa = self.spec.Q_augmented
        self._R = np.array(self.spec.R)
        self._I = np.eye(self.nx)
        self.reset()

    def __setattr__(self, name: str, value: Any) -> None:
        if self._frozen and not name.startswith("_"):
            raise AttributeError(
                f"{type(self).__name__}.{name} is read-only: build a new filter to change it"
            )
        object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ model hooks
    def _transition(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predicted state and the Jacobian of the transition about ``(x, u)``."""
        raise NotImplementedError

    def _measurement(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predicted output and the Jacobian of the output map about ``(x, u)``."""
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def _prior_mean(self, x0: Any) -> np.ndarray:
        n, na = self.n_states, self.nx
        if x0 is None:
            return np.zeros(na)
        arr = v.as_vector("x0", x0)
        if arr.size == n and na > n:
            arr = np.concatenate([arr, np.zeros(na - n)])
        if arr.size != na:
            sizes = f"{n} or {na}" if na > n else f"{n}"
            raise ProblemDefinitionError(f"x0 must have {sizes} entries (got {arr.size})")
        return arr

    def reset(self, *, x0: Any = None, P0: Any = None) -> None:
        """Back to the prior (``spec.x0``, ``spec.P0`` or the given ones) before any data."""
        x = self.spec.x0 if x0 is None else self._prior_mean(x0)
        P = self.spec.P0 if P0 is None else covariance("P0", P0, self.nx, definite=False)
        self._x = np.array(x, dtype=float)
        self._P = np.array(P, dtype=float)
        self._posterior = False
        self._skipped = False
        self._innovation = np.zeros(self.ny)
        self._gain_used = np.zeros((self.nx, 0))
        self._frozen = True

    @property
    def x(self) -> np.ndarray:
        """The current estimate (prior after :meth:`predict`, posterior after
        :meth:`correct`), plant states then disturbance states."""
        return self._x.copy()

    @property
    def x_plant(self) -> np.ndarray:
        """The plant-state part of the estimate, ``x[:n_states]``."""
        return self._x[: self.n_states].copy()

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """The disturbance-state part of the estimate, ``x[n_states:]`` (empty if none)."""
        return self._x[self.n_states :].copy()

    @property
    def P(self) -> np.ndarray:
        """Covariance of the estimation error of :attr:`x`."""
        return self._P.copy()

    @property
    def is_posterior(self) -> bool:
        """True after a measurement update, False after a time update or a reset."""
        return self._posterior

    @property
    def skipped(self) -> bool:
        """The last measurement update left out non-finite outputs (``nan_policy="skip"``)."""
        return self._skipped

    @property
    def gain(self) -> np.ndarray:
        """The gain of the last measurement update, (nx, number of outputs used)."""
        return self._gain_used.copy()

    @property
    def innovation(self) -> np.ndarray:
        """``y - h(x_prior, u)`` of the last measurement update (NaN where skipped)."""
        return self._innovation.copy()

    # ------------------------------------------------------------------ numbers in
    def _input(self, u: Any) -> np.ndarray:
        try:
            arr = np.asarray(u, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ProblemDefinitionError(
                f"u must be a finite vector of {self.nu} entries (got {v._short(u)})"
            ) from exc
        if arr.size != self.nu or not np.isfinite(arr).all():
            raise ProblemDefinitionError(
                f"u must be a finite vector of {self.nu} entries (got {v._short(u)})"
            )
        return arr

    def _output(self, y: Any) -> np.ndarray:
        try:
            arr = np.asarray(y, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise MeasurementError(f"y must be numeric (got {v._short(y)})") from exc
        if arr.size != self.ny:
            raise MeasurementError(f"y must have {self.ny} entries (got shape {np.shape(y)})")
        if np.isinf(arr).any():
            raise MeasurementError(f"y must not be infinite (got {arr.tolist()})")
        return arr

    # ------------------------------------------------------------------ filter
    def predict(self, u: Any) -> np.ndarray:
        """Time update with the input ``u`` applied over the sample: ``x(t+1|t)``."""
        uu = self._input(u)
        x_next, F = self._transition(self._x, uu)
        if not np.all(np.isfinite(x_next)):
            raise ProblemDefinitionError(
                f"the model's transition returned non-finite values at x={self._x.tolist()}, "
                f"u={uu.tolist()}"
            )
        self._x = x_next
        if not self.spec.steady_state:
            P = F @ self._P @ F.T + self._Qa
            self._P = 0.5 * (P + P.T)
        self._posterior = False
        return self._x.copy()

    def correct(self, y: Any, u: Any = None) -> np.ndarray:
        """Measurement update with the output ``y(t)``: ``x(t|t)``.

        Parameters
        ----------
        y : (ny,) measured outputs.
        u : (nu,) input seen by the output map (the one applied over the last sample); needed
            when the output depends on the input (feedthrough, input disturbance states),
            zeros otherwise.

        A non-finite entry of ``y`` raises :class:`~robust_mpc.exceptions.MeasurementError`
        with ``nan_policy="raise"``; with ``"skip"`` the update uses the finite entries only
        (none: the prediction stands) and :attr:`skipped` is True.
        """
        yy = self._output(y)
        uu = np.zeros(self.nu) if u is None else self._input(u)
        finite = np.isfinite(yy)
        self._skipped = not bool(finite.all())
        if self._skipped and self.spec.nan_policy == "raise":
            raise MeasurementError(
                f"y must be finite (got {yy.tolist()}); nan_policy='skip' leaves NaN outputs "
                "out of the update"
            )
        y_hat, H = self._measurement(self._x, uu)
        if not np.all(np.isfinite(y_hat)):
            raise ProblemDefinitionError(
                f"the model's output map returned non-finite values at x={self._x.tolist()}"
            )
        e = yy - y_hat
        if self._skipped:
            self._innovation = np.where(finite, e, np.nan)
            e, Hs, Rs = e[finite], H[finite], self._R[np.ix_(finite, finite)]
        else:
            self._innovation, Hs, Rs = e, H, self._R
        if e.size:
            K = self._gain(Hs, Rs, not self._skipped)
            self._gain_used = K
            self._x = self._x + K @ e
            if not self.spec.steady_state:
                IKH = self._I - K @ Hs
                P = IKH @ self._P @ IKH.T + K @ Rs @ K.T  # Joseph form
                self._P = 0.5 * (P + P.T)
        self._posterior = True
        return self._x.copy()

    def _gain(self, Hs: np.ndarray, Rs: np.ndarray, all_rows: bool) -> np.ndarray:
        PH = self._P @ Hs.T
        return np.linalg.solve(Hs @ PH + Rs, PH.T).T

    def update(self, y: Any, u: Any) -> np.ndarray:
        """One sample: :meth:`predict` with ``u`` (skipped when the estimate is still the
        prior of this sample, i.e. on the first call), then :meth:`correct` with ``y``.

        ``u`` is the input applied since the previous measurement, the one the output map
        sees. Returns the estimate ``x(t|t)`` to pass as ``x=`` to a controller's ``step``.
        """
        if self._posterior:
            self.predict(u)
        return self.correct(y, u)

    def estimate_for(self, nx: int) -> np.ndarray:
        """The estimate for a model with ``nx`` states: the whole estimate (a controller on
        :attr:`model`) or its plant states (a controller on :attr:`plant_model`)."""
        if nx == self.nx:
            return self._x.copy()
        if nx == self.n_states:
            return self._x[: self.n_states].copy()
        raise ProblemDefinitionError(
            f"the estimate has {self.nx} entries ({self.n_states} plant states, {self.nd} "
            f"disturbance states); a model with nx={nx} fits neither"
        )


# ---------------------------------------------------------------------------- linear


class KalmanFilter(GaussianFilter):
    """Kalman filter for a :class:`~robust_mpc.models.LinearModel`.

    Parameters
    ----------
    model : LinearModel
        discrete model ``x(t+1) = A x + B u``, ``y = C x + D u``; ``(A, C)``, with the
        disturbance states, must be detectable (every mode on or outside the unit circle
        seen by the outputs).
    Q : float, (nx,) or (nx, nx)
        process-noise covariance (symmetric positive semi-definite) in the state's units
        squared; a number is ``Q * I``, a vector the diagonal.
    R : float, (ny,) or (ny, ny)
        measurement-noise covariance (symmetric positive definite), output units squared.
    x0 : (nx,) or (nx + nd,), optional
        prior mean of the state at the first measurement (default zeros; disturbance states
        default to zero when only the plant states are given).
    P0 : float, (nx + nd,) or (nx + nd, nx + nd), optional
        prior covariance (positive semi-definite, default identity).
    disturbance : {"none", "input", "output"}
        disturbance states appended for offset-free estimation (see the module docstring).
    disturbance_noise : float, (nd,) or (nd, nd)
        covariance of the disturbance random walk per sample (positive definite); required
        with disturbance states: larger values track a disturbance faster and pass more noise.
    steady_state : bool
        use the stationary gain of the discrete algebraic Riccati equation (DARE) from the
        first sample on (``P`` stays the stationary covariance); every mode on the unit
        circle needs process noise.
    nan_policy : {"raise", "skip"}
        what a non-finite measurement does (see :meth:`correct`).

    Attributes
    ----------
    K : (nx + nd, ny) the stationary gain ``P C' (C P C' + R)^-1`` (``steady_state=True``).
    P_stationary : the stationary prior covariance, the DARE's solution (``steady_state=True``).
    """

    def __init__(
        self,
        model: LinearModel,
        *,
        Q: Any,
        R: Any,
        x0: Any = None,
        P0: Any = None,
        disturbance: str = "none",
        disturbance_noise: Any = None,
        steady_state: bool = False,
        nan_policy: str = "raise",
    ) -> None:
        if not isinstance(model, LinearModel):
            hint = " (use ExtendedKalmanFilter)" if isinstance(model, NonlinearModel) else ""
            raise ProblemDefinitionError(
                f"model must be a LinearModel{hint} (got {type(model).__name__})"
            )
        self._A, self._B, self._C, self._D, aug = _augment(model, disturbance)
        bad = _undetectable_mode(self._A, self._C)
        if bad is not None:
            what = "the model with its disturbance states" if disturbance != "none" else "(A, C)"
            mode = f"{bad.real:.4g}" if abs(bad.imag) < 1e-12 else f"{bad:.4g}"
            raise ProblemDefinitionError(
                f"{what} must be detectable: the mode at {mode} is on or outside the unit "
                "circle and the outputs do not see it"
                + (
                    "; use fewer disturbance states or the other kind"
                    if disturbance != "none"
                    else ""
                )
            )
        self.model = aug
        self.K: np.ndarray | None = None
        self.P_stationary: np.ndarray | None = None
        super().__init__(
            model,
            Q=Q,
            R=R,
            x0=x0,
            P0=P0,
            disturbance=disturbance,
            disturbance_noise=disturbance_noise,
            steady_state=steady_state,
            nan_policy=nan_policy,
        )
        if steady_state:
            object.__setattr__(self, "_frozen", False)
            self.P_stationary, self.K = _stationary(self._A, self._C, self._Qa, self.spec.R)
            self.P_stationary.setflags(write=False)
            self.K.setflags(write=False)
            self.reset()

    def reset(self, *, x0: Any = None, P0: Any = None) -> None:
        super().reset(x0=x0, P0=P0)
        if self.P_stationary is not None:
            self._P = np.array(self.P_stationary)

    def _transition(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._A @ x + self._B @ u, self._A

    def _measurement(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._C @ x + self._D @ u, self._C

    def _gain(self, Hs: np.ndarray, Rs: np.ndarray, all_rows: bool) -> np.ndarray:
        if self.K is not None and all_rows:
            return self.K
        return super()._gain(Hs, Rs, all_rows)


def _augment(
    model: LinearModel, disturbance: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, LinearModel]:
    """The matrices and the model with the disturbance states appended."""
    dist = v.choice("disturbance", disturbance, DISTURBANCE_STATES)
    A, B, C, D = (np.asarray(m) for m in (model.A, model.B, model.C, model.D))
    n, nu, ny = model.nx, model.nu, model.ny
    if dist == "none":
        return A, B, C, D, model
    if dist == "input":  # x+ = A x + B (u + d), y = C x + D (u + d)
        Aa = np.block([[A, B], [np.zeros((nu, n)), np.eye(nu)]])
        Ca = np.hstack([C, D])
    else:  # y = C x + D u + d
        Aa = np.block([[A, np.zeros((n, ny))], [np.zeros((ny, n)), np.eye(ny)]])
        Ca = np.hstack([C, np.eye(ny)])
    Ba = np.vstack([B, np.zeros((Aa.shape[0] - n, nu))])
    name = f"{model.name} + {dist} disturbance" if model.name else f"{dist} disturbance"
    return Aa, Ba, Ca, D, LinearModel(Aa, Ba, Ca, D, Ts=model.Ts, name=name)


def _stationary(
    A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The DARE's stationary prior covariance ``P`` and the filter gain ``P C' (C P C' + R)^-1``."""
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ProblemDefinitionError(
            f"steady_state=True needs a stabilising solution of the DARE ({exc}); "
            "give Q a component on every mode on the unit circle (integrators)"
        ) from exc
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(C @ P @ C.T + R, C @ P).T
    rho = float(np.abs(np.linalg.eigvals(A @ (np.eye(A.shape[0]) - K @ C))).max())
    if not np.isfinite(rho) or rho >= 1.0:
        raise ProblemDefinitionError(
            "steady_state=True needs a stabilising solution of the DARE (got an error "
            f"dynamics spectral radius {rho:.4g}); give Q a component on every mode on the "
            "unit circle (integrators)"
        )
    return P, K


# ---------------------------------------------------------------------------- nonlinear


class ExtendedKalmanFilter(GaussianFilter):
    """Extended Kalman filter for a :class:`~robust_mpc.models.NonlinearModel`.

    The Jacobians of the discretised transition ``F(x, u)`` and of the output map
    ``h(x, u)`` come from CasADi; both are built once, as CasADi Functions, at
    construction, so that a filter step only evaluates numbers.

    Parameters
    ----------
    model : NonlinearModel
    Q, R, x0, P0, disturbance, disturbance_noise, nan_policy :
        as for :class:`KalmanFilter` (``Q`` is the covariance of the additive noise on the
        discretised state, per sample).
    """

    def __init__(
        self,
        model: NonlinearModel,
        *,
        Q: Any,
        R: Any,
        x0: Any = None,
        P0: Any = None,
        disturbance: str = "none",
        disturbance_noise: Any = None,
        nan_policy: str = "raise",
    ) -> None:
        if not isinstance(model, NonlinearModel):
            hint = " (use KalmanFilter)" if isinstance(model, LinearModel) else ""
            raise ProblemDefinitionError(
                f"model must be a NonlinearModel{hint} (got {type(model).__name__})"
            )
        dist = v.choice("disturbance", disturbance, DISTURBANCE_STATES)
        self._fun_f, self._fun_h, self._aug_maps = _ekf_functions(model, dist)
        self._model: NonlinearModel | None = model if dist == "none" else None
        super().__init__(
            model,
            Q=Q,
            R=R,
            x0=x0,
            P0=P0,
            disturbance=dist,
            disturbance_noise=disturbance_noise,
            steady_state=False,
            nan_policy=nan_policy,
        )

    @property
    def model(self) -> NonlinearModel:
        """The estimation model: the plant model, or a discrete NonlinearModel of the
        augmented state (built on first use)."""
        if self._model is None:
            pm = self.plant_model
            Fa, ha = self._aug_maps
            try:
                self._model = NonlinearModel(
                    Fa, ha, nx=self.nx, nu=self.nu, Ts=pm.Ts, discrete=True, name=pm.name
                )
            except Exception as exc:
                raise ProblemDefinitionError(
                    f"the augmented model cannot be built from this model's maps: {exc}"
                ) from exc
        return self._model

    def _transition(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xn, F = self._fun_f(x, u)
        return np.asarray(xn, dtype=float).ravel(), np.asarray(F, dtype=float)

    def _measurement(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        yh, H = self._fun_h(x, u)
        return np.asarray(yh, dtype=float).ravel(), np.asarray(H, dtype=float)


def _ekf_functions(
    model: NonlinearModel, dist: str
) -> tuple[ca.Function, ca.Function, tuple[ca.Function, ca.Function]]:
    """CasADi Functions ``(x, u) -> (F, dF/dx)`` and ``(x, u) -> (h, dh/dx)`` of the
    (augmented) model, and the augmented maps themselves."""
    n, nu, ny = model.nx, model.nu, model.ny
    nd = {"none": 0, "input": nu, "output": ny}[dist]
    sym: Any = ca.SX
    try:
        model.F(ca.SX.sym("x", n), ca.SX.sym("u", nu))
    except Exception:  # an integrator inside: MX symbols
        sym = ca.MX
    xa, u = sym.sym("x", n + nd), sym.sym("u", nu)
    x, d = xa[:n], xa[n:]
    if dist == "input":
        f_a = ca.vertcat(model.F(x, u + d), d)
        h_a = model.h(x, u + d)
    elif dist == "output":
        f_a = ca.vertcat(model.F(x, u), d)
        h_a = model.h(x, u) + d
    else:
        f_a, h_a = model.F(x, u), model.h(x, u)
    fun_f = ca.Function(
        "ekf_transition", [xa, u], [f_a, ca.jacobian(f_a, xa)], ["x", "u"], ["f", "F"]
    )
    fun_h = ca.Function("ekf_output", [xa, u], [h_a, ca.jacobian(h_a, xa)], ["x", "u"], ["h", "H"])
    maps = (
        ca.Function("F_aug", [xa, u], [f_a], ["x", "u"], ["x_next"]),
        ca.Function("h_aug", [xa, u], [h_a], ["x", "u"], ["y"]),
    )
    return fun_f, fun_h, maps
