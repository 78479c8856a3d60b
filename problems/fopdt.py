"""A first-order process with dead time (FOPDT) under EPSAC.

The process ``G(s) = K e^(-theta s) / (tau s + 1)`` with ``K = 2``, ``tau = 10 s``,
``theta = 3 s``, sampled at ``Ts = 1 s`` (3 samples of dead time). The prediction model is
the same transfer function with its dead time (:func:`model`), or, to show what the dead
time does to a controller that ignores it, the delay-free lag (``model(delay=False)``).

``run()`` is a set-point step from 0 to 1 at ``t = T_STEP`` with EPSAC (``N2 = 8``,
``Nu = 1``, ``|u| <= U_MAX``) against the delayed process; :func:`metrics` gives the offset,
overshoot, settling time, oscillation count and the per-step time of a run.

Run ``python -m robust_mpc.problems.fopdt`` for both runs' metrics.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robust_mpc import Epsac, LinearModel, simulate
from robust_mpc import _validation as v
from robust_mpc.results import ClosedLoopResult

__all__ = [
    "K",
    "TAU",
    "THETA",
    "TS",
    "N2",
    "NU",
    "U_MAX",
    "T_STEP",
    "STEPS",
    "model",
    "plant",
    "controller",
    "setpoint",
    "run",
    "metrics",
]

#: static gain [output unit per input unit]
K = 2.0
#: time constant [s]
TAU = 10.0
#: dead time [s]
THETA = 3.0
#: sampling period [s]
TS = 1.0
#: prediction horizon [samples]
N2 = 8
#: moves
NU = 1
#: input bound ``|u| <= U_MAX`` [input unit]
U_MAX = 3.0
#: set-point step time [s]
T_STEP = 5.0
#: simulated samples
STEPS = 60


def model(*, delay: bool = True, theta: float = THETA, Ts: float = TS) -> LinearModel:
    """The FOPDT transfer function discretised at ``Ts`` [s] (exact ZOH of the dead time
    ``theta`` [s], also when it is not a multiple of ``Ts``); ``delay=False`` leaves the dead
    time out."""
    return LinearModel.from_transfer_function(
        [K],
        [TAU, 1.0],
        Ts=Ts,
        delay=theta if delay else None,
        name="FOPDT" if delay else "FOPDT without its dead time",
    )


def plant(*, theta: float = THETA, Ts: float = TS) -> LinearModel:
    """The process (the delayed transfer function)."""
    return model(delay=True, theta=theta, Ts=Ts)


def controller(prediction_model: LinearModel | None = None, **options: Any) -> Epsac:
    """EPSAC on ``prediction_model`` (default :func:`model`): ``N2``, ``Nu``, ``|u| <= U_MAX``;
    ``options`` override or extend the :class:`~robust_mpc.Epsac` arguments."""
    m = model() if prediction_model is None else prediction_model
    kwargs: dict[str, Any] = {"N2": N2, "Nu": NU, "u_min": -U_MAX, "u_max": U_MAX}
    kwargs.update(options)
    return Epsac(m, **kwargs)


def setpoint(steps: int = STEPS, *, t_step: float = T_STEP, value: float = 1.0) -> np.ndarray:
    """``w(t)``: 0, then ``value`` from ``t_step`` [s], shape (steps, 1)."""
    steps = v.integer("steps", steps, minimum=1)
    w = np.zeros((steps, 1))
    w[np.arange(steps) * TS >= t_step] = float(value)
    return w


def run(*, delay_in_model: bool = True, steps: int = STEPS, **options: Any) -> ClosedLoopResult:
    """The set-point step against the delayed process.

    Parameters
    ----------
    delay_in_model : bool
        the controller's model has the dead time (True) or leaves it out (False).
    steps : int
        simulated samples.
    options :
        extra or overriding :class:`~robust_mpc.Epsac` arguments.
    """
    ctrl = controller(model(delay=bool(delay_in_model)), **options)
    return simulate(
        ctrl,
        plant(),
        steps=steps,
        setpoint=setpoint(steps),
        output_names=("y",),
        input_names=("u",),
    )


def metrics(
    result: ClosedLoopResult, *, t_step: float = T_STEP, band: float = 0.02
) -> dict[str, float]:
    """Offset, overshoot, settling and oscillation of output 0 after the set-point step.

    Returns
    -------
    dict with ``offset`` (mean ``|w - y|`` over the last 10 samples), ``overshoot``
    (``max y - w`` over the final set-point, relative to the step), ``settling_time_s``
    (after ``t_step``, until ``|y - w|`` stays within ``band`` of the step), ``crossings``
    (sign changes of ``y - w`` after the first arrival: the oscillation), ``u_max_abs``,
    and the per-step time ``median_ms`` / ``p99_ms``.
    """
    y, w, t = result.y[:, 0], result.w[:, 0], result.t
    after = t >= t_step
    size = abs(float(w[-1] - w[0])) or 1.0
    e = y - w
    out_band = np.flatnonzero(after & (np.abs(e) > band * size))
    settle = float(t[out_band[-1]] + result.Ts - t_step) if out_band.size else 0.0
    arrived = np.flatnonzero(after & (np.abs(e) <= band * size))
    crossings = 0
    if arrived.size:
        s = np.sign(e[arrived[0] :])
        s = s[np.abs(e[arrived[0] :]) > 1e-6 * size]
        crossings = int(np.count_nonzero(s[1:] != s[:-1]))
    timing = result.timing()
    return {
        "offset": float(np.mean(np.abs(e[-10:]))),
        "overshoot": float(max(0.0, (y[after].max() - w[-1]) / size)),
        "settling_time_s": settle,
        "crossings": crossings,
        "u_max_abs": float(np.abs(result.u).max()),
        "median_ms": 1e3 * timing["median_s"],
        "p99_ms": 1e3 * timing["p99_s"],
    }


def main() -> None:  # pragma: no cover - printed summary
    for flag in (True, False):
        m = metrics(run(delay_in_model=flag))
        label = "with its dead time" if flag else "without its dead time"
        print(f"model {label}: " + ", ".join(f"{k}={val:.4g}" for k, val in m.items()))


if __name__ == "__main__":  # pragma: no cover
    main()
