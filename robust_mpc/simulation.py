"""Closed loop: a controller against a plant that may differ from its model.

The plant is any :class:`~robust_mpc.models.LinearModel` or
:class:`~robust_mpc.models.NonlinearModel` (parameter mismatch = a different model
object), started from ``x0``. At each sample ``t``:

1. the plant output ``y(t) = h(x(t), u(t-1))`` (+ output disturbance) is measured, with
   optional Gaussian noise and NaN injections;
2. the controller computes ``u(t)`` (the realigned structure also gets the plant state, or
   the estimate of an ``observer`` run on the measured outputs and the applied inputs);
3. the plant moves on with ``u(t)`` + the input disturbance.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import _validation as v
from .controllers import Epsac
from .exceptions import ProblemDefinitionError
from .models import LinearModel, NonlinearModel
from .observers import GaussianFilter
from .results import ClosedLoopResult

__all__ = ["simulate"]

Signal = float | Sequence[float] | np.ndarray | Callable[[float], Any]


def _signal(name: str, sig: Any, n: int, width: int, Ts: float) -> np.ndarray:
    """A signal given as a constant, a vector, an (n, width) array or a function of time."""
    if sig is None:
        return np.zeros((n, width))
    if callable(sig):
        out = np.array(
            [np.broadcast_to(np.asarray(sig(k * Ts), dtype=float), (width,)) for k in range(n)]
        )
    else:
        arr = np.asarray(sig, dtype=float)
        if arr.ndim <= 1 and arr.size in (1, width):
            out = np.tile(np.broadcast_to(arr.reshape(-1), (width,)), (n, 1))
        elif arr.ndim == 1 and width == 1 and arr.size >= n:
            out = arr[:n, None]
        elif arr.ndim == 2 and arr.shape[1] == width and arr.shape[0] >= n:
            out = arr[:n]
        else:
            raise ProblemDefinitionError(
                f"{name} must be a constant, ({width},), ({n}, {width}) or a function of time "
                f"(got shape {arr.shape})"
            )
    if not np.all(np.isfinite(out)):
        raise ProblemDefinitionError(f"{name} must be finite")
    return out


def simulate(
    controller: Epsac,
    plant: LinearModel | NonlinearModel,
    *,
    steps: int,
    setpoint: Signal,
    x0: Any = None,
    preview: bool = False,
    output_disturbance: Signal | None = None,
    input_disturbance: Signal | None = None,
    noise_std: float | Sequence[float] = 0.0,
    nan_at: Sequence[int] = (),
    seed: int = 0,
    progress: bool = False,
    reset: bool = True,
    output_names: Sequence[str] = (),
    input_names: Sequence[str] = (),
    observer: GaussianFilter | None = None,
    measured_disturbance: Signal | None = None,
    disturbance_preview: int = 0,
    disturbance_plant: LinearModel | None = None,
) -> ClosedLoopResult:
    """Run ``controller`` against ``plant`` for ``steps`` samples.

    Parameters
    ----------
    controller : Epsac (or RobustEpsac)
    plant : LinearModel or NonlinearModel
        the simulated process; same sizes as the controller's model, same ``Ts``.
    steps : int
        number of control samples.
    setpoint : constant, (ny,), (steps+N2, ny) array or function of time
        ``w(t)``. With ``preview=True`` the controller sees the future set-points
        ``w(t+1..t+N2)`` (the array must then extend ``N2`` samples past ``steps`` or is
        padded with its last value).
    x0 : initial plant state (default zeros).
    output_disturbance, input_disturbance : additive signals (constant, array or f(t)).
    noise_std : standard deviation of the Gaussian measurement noise per output.
    nan_at : sample indices at which every measured output is NaN (sensor drop-outs).
    seed : seed of the noise generator (runs are reproducible).
    progress : show a tqdm progress bar.
    reset : reset the controller (and the observer) before the run.
    observer : KalmanFilter or ExtendedKalmanFilter, optional
        state estimator for the realigned structure when only outputs are measured. At
        each sample it is updated with the measured (noisy) output and the input applied
        over the last sample (:meth:`~robust_mpc.observers.GaussianFilter.update`), and its
        estimate is the ``x=`` of the controller's step: the whole estimate for a
        controller on the observer's ``model`` (disturbance states included), its plant
        states for a controller on the plant model. The estimates are recorded in
        ``x_estimate`` of the result, and ``flags["estimate_skipped"]`` marks the samples
        whose measurement update left out NaN outputs. The observer's model must have the
        controller model's inputs, outputs and ``Ts``; the plant may have other states.
    measured_disturbance : constant, (nd,), (steps+p, nd) array or function of time, optional
        the measured disturbances ``d(t)`` of a controller built with
        ``measured_disturbance=`` (then required; ``nd`` its inputs). The controller's step
        gets ``d = d(t..t+p)`` (``p = disturbance_preview``; an array shorter than
        ``steps + p`` is padded with its last value). They act on the plant either as
        its last ``nd`` inputs (a plant with ``nu + nd`` inputs: ``u`` first, then ``d``) or,
        for a plant with the controller's ``nu`` inputs, through ``disturbance_plant``
        (default: the controller's own ``measured_disturbance`` channel), whose output is
        added to the plant's.
    disturbance_preview : int
        future samples of ``d`` the controller sees at each step (0: only the measured
        ``d(t)``, which the controller holds over the horizon; ``p``: ``d(t)`` to
        ``d(t+p)``, feed-forward of the known future).
    disturbance_plant : LinearModel, optional
        the true channel from ``d`` to the plant's outputs (same ``nd`` inputs, ``ny``
        outputs and ``Ts`` as the controller's channel), for a plant without ``d`` inputs.
    """
    if not isinstance(controller, Epsac):
        raise ProblemDefinitionError(
            f"controller must be an Epsac controller (got {type(controller).__name__})"
        )
    if not isinstance(plant, (LinearModel, NonlinearModel)):
        raise ProblemDefinitionError(
            f"plant must be a LinearModel or NonlinearModel (got {type(plant).__name__})"
        )
    model = controller.model
    nd = controller.nd
    d_inputs = nd > 0 and plant.nu == model.nu + nd  # d enters the plant as its last inputs
    if (plant.nu, plant.ny) != (model.nu, model.ny) and not (d_inputs and plant.ny == model.ny):
        extra = f" or nu={model.nu + nd} (u, then the {nd} measured disturbances)" if nd else ""
        raise ProblemDefinitionError(
            f"plant must have the controller model's nu={model.nu}{extra}, ny={model.ny} "
            f"(got nu={plant.nu}, ny={plant.ny})"
        )
    if abs(plant.Ts - model.Ts) > 1e-12 * model.Ts:
        raise ProblemDefinitionError(
            f"plant.Ts must equal the model's Ts={model.Ts} (got {plant.Ts})"
        )
    if observer is not None:
        _check_observer(observer, controller)
    elif controller.structure == "realigned" and plant.nx != model.nx:
        raise ProblemDefinitionError(
            "the realigned structure needs a plant state of the model's size "
            f"nx={model.nx} (got {plant.nx})"
        )
    n = v.integer("steps", steps, minimum=1)
    Ts, ny, nu = model.Ts, model.ny, model.nu
    D, p, channel = _measured(
        controller, measured_disturbance, disturbance_preview, disturbance_plant, n, d_inputs
    )
    if D is not None and observer is not None:
        raise ProblemDefinitionError(
            "observer with measured_disturbance is not supported: the observer's model has "
            "no channel for d (estimate with a model that has d as inputs, or run without "
            "an observer)"
        )
    horizon = n + controller.N2 if preview else n
    sp = np.asarray(setpoint, dtype=float) if not callable(setpoint) else setpoint
    if preview and isinstance(sp, np.ndarray) and sp.ndim == 2 and 0 < sp.shape[0] < horizon:
        sp = np.vstack([sp, np.repeat(sp[-1:], horizon - sp.shape[0], axis=0)])  # pad the preview
    W = _signal("setpoint", sp, horizon, ny, Ts)
    d_out = _signal("output_disturbance", output_disturbance, n, ny, Ts)
    d_in = _signal("input_disturbance", input_disturbance, n, nu, Ts)
    sigma = v.as_vector("noise_std", noise_std, ny)
    if np.any(sigma < 0):
        raise ProblemDefinitionError(f"noise_std must be >= 0 (got {sigma.tolist()})")
    nan_set = {v.integer("nan_at[i]", k, minimum=0) for k in nan_at}
    rng = np.random.default_rng(seed)
    x = np.zeros(plant.nx) if x0 is None else v.as_vector("x0", x0, plant.nx)
    if reset:
        controller.reset()
        if observer is not None:
            observer.reset()
    X = np.empty((n + 1, plant.nx))
    Y = np.empty((n, ny))
    Yt = np.empty((n, ny))
    U = np.empty((n, nu))
    Yp = np.empty((n, ny))
    st = np.empty(n)
    its = np.empty(n)
    status = []
    flags: dict[str, list[bool]] = {"fallback": [], "clipped": [], "measurement_replaced": []}
    X_hat = None if observer is None else np.empty((n, observer.nx))
    if observer is not None:
        flags["estimate_skipped"] = []
    X[0] = x
    u_prev = controller.last_input
    xd = None if channel is None else np.zeros(channel.nx)  # the channel starts at rest
    iterator: Any = range(n)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="closed loop", unit="step")
    for k in iterator:
        d_k: Any = None
        if D is None:
            y_true = plant.output(x, u_prev) + d_out[k]
        elif d_inputs:
            y_true = plant.output(x, np.concatenate([u_prev, D[k]])) + d_out[k]
        else:
            assert channel is not None and xd is not None
            y_true = plant.output(x, u_prev) + channel.output(xd, D[k]) + d_out[k]
        if D is not None:
            d_k = D[k : k + p + 1]
        y_meas = y_true + sigma * rng.standard_normal(ny)
        if k in nan_set:
            y_meas = np.full(ny, np.nan)
        w_k = W[k + 1 : k + 1 + controller.N2] if preview else W[k]
        if observer is not None:
            observer.update(y_meas, u_prev)
            X_hat[k] = observer.x  # type: ignore[index]
            flags["estimate_skipped"].append(observer.skipped)
            x_ctrl: Any = observer.estimate_for(model.nx)
        else:
            x_ctrl = x if controller.structure == "realigned" else None
        res = controller.step(y_meas, w_k, x=x_ctrl, d=d_k)
        u = res.u
        if D is not None and d_inputs:
            x = plant.step(x, np.concatenate([u + d_in[k], D[k]]))
        else:
            x = plant.step(x, u + d_in[k])
        if channel is not None and D is not None:
            xd = channel.step(xd, D[k])
        X[k + 1] = x
        Y[k], Yt[k], U[k], Yp[k] = y_meas, y_true, u, res.y_pred[0]
        st[k], its[k] = res.solve_time, res.iterations
        status.append(res.status)
        flags["fallback"].append(res.fallback)
        flags["clipped"].append(res.clipped)
        flags["measurement_replaced"].append(res.measurement_replaced)
        u_prev = u
    return ClosedLoopResult(
        t=np.arange(n) * Ts,
        y=Y,
        y_true=Yt,
        u=U,
        w=W[:n],
        x=X,
        status=tuple(status),
        solve_time=st,
        iterations=its,
        y_pred=Yp,
        flags={k: np.array(val) for k, val in flags.items()},
        x_estimate=X_hat,
        Ts=Ts,
        output_names=tuple(output_names),
        input_names=tuple(input_names),
        u_min=controller.u_min,
        u_max=controller.u_max,
    )


def _measured(
    controller: Epsac,
    signal: Any,
    preview: Any,
    channel: Any,
    n: int,
    d_inputs: bool,
) -> tuple[np.ndarray | None, int, LinearModel | None]:
    """The measured-disturbance signal (n + p, nd), the preview ``p`` and the channel that
    carries ``d`` to the plant's outputs (None when ``d`` enters the plant's inputs)."""
    nd = controller.nd
    p = v.integer("disturbance_preview", preview, minimum=0)
    if signal is None:
        if nd:
            raise ProblemDefinitionError(
                f"the controller has {nd} measured disturbance(s): pass "
                "measured_disturbance= (a constant, an array or a function of time)"
            )
        if channel is not None:
            raise ProblemDefinitionError(
                "disturbance_plant needs measured_disturbance= (the signal it carries)"
            )
        return None, p, None
    if not nd:
        raise ProblemDefinitionError(
            "measured_disturbance needs a controller built with measured_disturbance= "
            "(a LinearModel from d to the outputs)"
        )
    md = controller.measured_disturbance
    assert md is not None
    sig = np.asarray(signal, dtype=float) if not callable(signal) else signal
    total = n + p
    if isinstance(sig, np.ndarray) and sig.ndim == 2 and 0 < sig.shape[0] < total:
        sig = np.vstack([sig, np.repeat(sig[-1:], total - sig.shape[0], axis=0)])
    elif isinstance(sig, np.ndarray) and sig.ndim == 1 and nd == 1 and 1 < sig.size < total:
        sig = np.concatenate([sig, np.repeat(sig[-1:], total - sig.size)])
    D = _signal("measured_disturbance", sig, total, nd, controller.model.Ts)
    if d_inputs:
        if channel is not None:
            raise ProblemDefinitionError(
                "disturbance_plant is for a plant without d inputs (got a plant with "
                f"nu={controller.nu + nd}, whose last {nd} inputs are d)"
            )
        return D, p, None
    if channel is None:
        return D, p, md
    if not isinstance(channel, LinearModel):
        raise ProblemDefinitionError(
            f"disturbance_plant must be a LinearModel (got {type(channel).__name__})"
        )
    if (channel.nu, channel.ny) != (md.nu, md.ny):
        raise ProblemDefinitionError(
            f"disturbance_plant must have nu={md.nu}, ny={md.ny} like the controller's "
            f"measured_disturbance channel (got nu={channel.nu}, ny={channel.ny})"
        )
    if abs(channel.Ts - md.Ts) > 1e-12 * md.Ts:
        raise ProblemDefinitionError(
            f"disturbance_plant.Ts must equal the model's Ts={md.Ts} (got {channel.Ts})"
        )
    return D, p, channel


def _check_observer(observer: Any, controller: Epsac) -> None:
    """The observer fits the controller: its class, sizes, ``Ts`` and structure."""
    if not isinstance(observer, GaussianFilter):
        raise ProblemDefinitionError(
            "observer must be a KalmanFilter or an ExtendedKalmanFilter "
            f"(got {type(observer).__name__})"
        )
    model = controller.model
    if controller.structure != "realigned":
        raise ProblemDefinitionError(
            "observer needs a controller with structure='realigned', which takes the "
            f"estimate as its state (got structure={controller.structure!r})"
        )
    pm = observer.plant_model
    if (pm.nu, pm.ny) != (model.nu, model.ny):
        raise ProblemDefinitionError(
            f"observer must have the controller model's nu={model.nu}, ny={model.ny} "
            f"(got nu={pm.nu}, ny={pm.ny})"
        )
    if abs(pm.Ts - model.Ts) > 1e-12 * model.Ts:
        raise ProblemDefinitionError(
            f"observer model Ts must equal the controller model's Ts={model.Ts} (got {pm.Ts})"
        )
    if model.nx not in (observer.nx, observer.n_states):
        raise ProblemDefinitionError(
            f"observer estimate must fit the controller model's nx={model.nx}: the observer "
            f"has {observer.nx} states ({observer.n_states} plant, {observer.nd} disturbance)"
        )
