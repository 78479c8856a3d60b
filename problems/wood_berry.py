"""The Wood-Berry distillation column (Wood and Berry 1973) under EPSAC.

The classic 2x2 transfer matrix of a methanol-water column, time in minutes::

    [y1]   [ 12.8 e^(-1 s) / (16.7 s + 1)   -18.9 e^(-3 s) / (21.0 s + 1) ] [u1]
    [y2] = [  6.6 e^(-7 s) / (10.9 s + 1)   -19.4 e^(-3 s) / (14.4 s + 1) ] [u2]

* outputs: ``y1`` top (distillate) and ``y2`` bottom methanol composition [mol %];
* inputs: ``u1`` reflux and ``u2`` steam flow [lb/min];
* all signals are deviations from the operating point.

Sampled at ``Ts = 1 min`` the dead times are 1, 3, 7 and 3 samples. The model's time unit
is the minute: ``Ts`` and the delays are given in minutes (the library's "seconds" are this
problem's minutes).

``run()`` is a set-point change of +1 mol % on the top composition at ``t = T_STEP`` with the
bottom composition held at 0, EPSAC with ``N2 = 30``, ``Nu = 3`` and the input bounds
``|u| <= U_MAX`` (active during the transient: the unconstrained law asks for 1.08 lb/min of
reflux). :func:`metrics` gives the offset of both outputs, the bound margin and the per-step
time.

Run ``python -m robust_mpc.problems.wood_berry`` for the metrics.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robust_mpc import Epsac, LinearModel, simulate
from robust_mpc import _validation as v
from robust_mpc.results import ClosedLoopResult

__all__ = [
    "NUM",
    "DEN",
    "DELAY",
    "TS",
    "N2",
    "NU",
    "U_MAX",
    "T_STEP",
    "STEPS",
    "OUTPUTS",
    "INPUTS",
    "model",
    "controller",
    "setpoint",
    "run",
    "metrics",
]

#: numerators [mol % per lb/min], [output][input]
NUM = ((12.8, -18.9), (6.6, -19.4))
#: time constants [min], [output][input]
TIME_CONSTANTS = ((16.7, 21.0), (10.9, 14.4))
#: denominators ``tau s + 1``
DEN = tuple(tuple((tau, 1.0) for tau in row) for row in TIME_CONSTANTS)
#: dead times [min], [output][input]
DELAY = ((1.0, 3.0), (7.0, 3.0))
#: sampling period [min]
TS = 1.0
#: prediction horizon [samples]
N2 = 30
#: moves per input
NU = 3
#: input bounds ``|u_j| <= U_MAX[j]`` [lb/min] (the steady state of the run needs 0.157, 0.053)
U_MAX = (0.2, 0.2)
#: set-point change time [min]
T_STEP = 10.0
#: simulated samples [min]
STEPS = 200
OUTPUTS = ("top composition", "bottom composition")
INPUTS = ("reflux", "steam")


def model(*, delay: bool = True, Ts: float = TS) -> LinearModel:
    """The Wood-Berry transfer matrix at ``Ts`` [min]; ``delay=False`` leaves the dead times
    out."""
    return LinearModel.from_transfer_function(
        [[[n] for n in row] for row in NUM],
        [[list(d) for d in row] for row in DEN],
        Ts=Ts,
        delay=[list(r) for r in DELAY] if delay else None,
        name="Wood-Berry column",
    )


def controller(prediction_model: LinearModel | None = None, **options: Any) -> Epsac:
    """EPSAC on ``prediction_model`` (default :func:`model`) with ``N2``, ``Nu`` and the input
    bounds; ``options`` override or extend the :class:`~robust_mpc.Epsac` arguments."""
    m = model() if prediction_model is None else prediction_model
    umax = np.asarray(U_MAX)
    kwargs: dict[str, Any] = {"N2": N2, "Nu": NU, "u_min": -umax, "u_max": umax}
    kwargs.update(options)
    return Epsac(m, **kwargs)


def setpoint(
    steps: int = STEPS, *, t_step: float = T_STEP, top: float = 1.0, bottom: float = 0.0
) -> np.ndarray:
    """``w(t)`` (steps, 2): 0, then ``(top, bottom)`` [mol %] from ``t_step`` [min]."""
    steps = v.integer("steps", steps, minimum=1)
    w = np.zeros((steps, 2))
    w[np.arange(steps) * TS >= t_step] = (float(top), float(bottom))
    return w


def run(*, steps: int = STEPS, delay_in_model: bool = True, **options: Any) -> ClosedLoopResult:
    """The top-composition set-point change against the column.

    Parameters
    ----------
    steps : int
        simulated samples [min].
    delay_in_model : bool
        the controller's model has the dead times (True) or leaves them out.
    options :
        extra or overriding :class:`~robust_mpc.Epsac` arguments.
    """
    ctrl = controller(model(delay=bool(delay_in_model)), **options)
    return simulate(
        ctrl,
        model(),
        steps=steps,
        setpoint=setpoint(steps),
        output_names=OUTPUTS,
        input_names=INPUTS,
    )


def metrics(result: ClosedLoopResult, *, last: int = 20, band: float = 0.02) -> dict[str, Any]:
    """What the run shows.

    Returns
    -------
    dict with ``offset`` (per output, max ``|y - w|`` over the ``last`` samples [mol %]),
    ``settling_time_min`` (per output, after ``T_STEP``, until ``|y - w|`` stays within
    ``band`` [mol %]), ``bottom_peak`` (max ``|y2|``), ``bound_excess`` (max ``|u| - U_MAX``,
    <= 0 when the bounds hold), ``steps_at_bound`` (per input), ``final_u`` and the per-step
    time ``median_ms`` / ``p99_ms``.
    """
    e = result.y - result.w
    t = result.t
    umax = np.asarray(U_MAX)
    settle = []
    for i in range(e.shape[1]):
        out = np.flatnonzero((t >= T_STEP) & (np.abs(e[:, i]) > band))
        settle.append(float(t[out[-1]] + result.Ts - T_STEP) if out.size else 0.0)
    timing = result.timing()
    return {
        "offset": np.abs(e[-last:]).max(axis=0).tolist(),
        "settling_time_min": settle,
        "bottom_peak": float(np.abs(result.y[:, 1]).max()),
        "bound_excess": float((np.abs(result.u) - umax).max()),
        "steps_at_bound": np.isclose(np.abs(result.u), umax, atol=1e-9).sum(axis=0).tolist(),
        "final_u": result.u[-1].tolist(),
        "median_ms": 1e3 * timing["median_s"],
        "p99_ms": 1e3 * timing["p99_s"],
    }


def main() -> None:  # pragma: no cover - printed summary
    for key, val in metrics(run()).items():
        print(f"{key}: {val}")


if __name__ == "__main__":  # pragma: no cover
    main()
