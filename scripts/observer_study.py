"""When to use which: EPSAC's own disturbance model or a Kalman filter (docs/observers.md).

Usage::

    python scripts/observer_study.py [--out DIR]

Three closed-loop cases, every one with the controller's model equal to the plant, EPSAC
with ``N2 = 20``, ``Nu = 2``, ``|u| <= 5``, set-point 1 and an unmeasured input step
disturbance of 0.3 that the controller does not know:

* ``unstable``: ``1/((s - 0.5)(s + 2))`` at ``Ts = 0.1`` s, measurement noise 0.01. The
  independent model cannot follow an unstable plant under a disturbance; the realigned
  structure on a Kalman filter's estimate can.
* ``noise``: ``1/(s^2 + 1.2 s + 1)`` at ``Ts = 0.1`` s, measurement noise 0.05. Input
  standard deviation and tracking error (samples 300-600), and the integrated absolute
  error of the disturbance rejection without noise (samples 50-300): the price of the
  filtering. The filters use ``Q = 1e-6``, ``R = 0.05^2`` and two disturbance noises.
* ``offset``: the same stable plant without noise: the mean output error over the last 50
  of 300 samples, with and without disturbance states in the filter.

``timing`` gives the median time of one filter update (predict + correct) [us].

Prints the table and writes ``DIR/observer_study.json`` when ``--out`` is given.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from robust_mpc import (
    DisturbanceModel,
    Epsac,
    ExtendedKalmanFilter,
    KalmanFilter,
    LinearModel,
    NonlinearModel,
    simulate,
)

WHITE = DisturbanceModel.white_noise()
STEP = 0.3  # the unmeasured input disturbance
IND = "independent, C/D = 1/(1-q^-1)"
IND_09 = "independent, C/D = (1-0.9q^-1)/(1-q^-1)"
IND_097 = "independent, C/D = (1-0.97q^-1)/(1-q^-1)"
KF_INT = "realigned + KF, C/D = 1/(1-q^-1)"
KF_WHITE = "realigned + KF, white noise"
KF_OUT_PLANT = "realigned + KF output states, plant model, C/D = 1/(1-q^-1)"
KF_IN_AUG = "realigned + KF input states, augmented model, white noise"
KF_OUT_AUG = "realigned + KF output states, augmented model, white noise"
KF_NOISE = (KF_OUT_PLANT, KF_IN_AUG, KF_OUT_AUG)


def _stable() -> LinearModel:
    return LinearModel.from_transfer_function([1.0], [1.0, 1.2, 1.0], Ts=0.1)


def _unstable() -> LinearModel:
    return LinearModel.from_transfer_function([1.0], [1.0, 1.5, -1.0], Ts=0.1)


def _configs(plant: LinearModel, sigma: float, qd: float) -> dict[str, Callable[[], Any]]:
    """Label -> () -> (controller model, observer, disturbance model, structure)."""
    R = max(sigma, 1e-3) ** 2

    def kf(disturbance: str = "none") -> KalmanFilter:
        if disturbance == "none":
            return KalmanFilter(plant, Q=1e-6, R=R)
        return KalmanFilter(plant, Q=1e-6, R=R, disturbance=disturbance, disturbance_noise=qd)

    def augmented(disturbance: str) -> tuple[Any, ...]:
        k = kf(disturbance)
        return k.model, k, WHITE, "realigned"

    return {
        IND: lambda: (plant, None, None, "independent"),
        IND_09: lambda: (
            plant,
            None,
            DisturbanceModel((1.0, -0.9), (1.0, -1.0)),
            "independent",
        ),
        IND_097: lambda: (
            plant,
            None,
            DisturbanceModel((1.0, -0.97), (1.0, -1.0)),
            "independent",
        ),
        KF_INT: lambda: (plant, kf(), None, "realigned"),
        KF_WHITE: lambda: (plant, kf(), WHITE, "realigned"),
        KF_OUT_PLANT: lambda: (
            plant,
            kf("output"),
            None,
            "realigned",
        ),
        KF_IN_AUG: lambda: augmented("input"),
        KF_OUT_AUG: lambda: augmented("output"),
    }


def _run(plant: LinearModel, config: tuple[Any, ...], *, steps: int, sigma: float, t_dist: float):
    model, observer, dist, structure = config
    ctrl = Epsac(
        model,
        N2=20,
        Nu=2,
        structure=structure,
        disturbance=dist,
        u_min=-5.0,
        u_max=5.0,
        on_failure="fallback",
    )
    return simulate(
        ctrl,
        plant,
        steps=steps,
        setpoint=1.0,
        noise_std=sigma,
        seed=3,
        observer=observer,
        input_disturbance=lambda t: STEP if t >= t_dist else 0.0,
    )


def unstable_case() -> dict[str, dict[str, float]]:
    plant, out = _unstable(), {}
    configs = _configs(plant, 0.01, 1e-4)
    for label in (IND, KF_INT, KF_IN_AUG, KF_OUT_AUG):
        make = configs[label]
        with np.errstate(all="ignore"):
            run = _run(plant, make(), steps=300, sigma=0.01, t_dist=5.0)
        e = run.y_true[:, 0] - 1.0
        lost = np.flatnonzero(np.abs(e[60:]) > 1.0)
        out[label] = {
            "mean_error_last_100": float(e[-100:].mean()),
            "max_abs_error_after_100": float(np.abs(e[100:]).max()),
            "max_abs_state": float(np.abs(run.x).max()),
            "first_sample_error_above_1": int(lost[0] + 60) if lost.size else -1,
        }
    return out


def noise_case() -> dict[str, dict[str, float]]:
    plant, out = _stable(), {}
    runs = [(label, _configs(plant, 0.05, 1e-5)[label]) for label in (IND, IND_09, IND_097)]
    for qd in (1e-4, 1e-5):
        configs = _configs(plant, 0.05, qd)
        runs += [(f"{lab}, disturbance_noise={qd:g}", configs[lab]) for lab in KF_NOISE]
    for label, make in runs:
        noisy = _run(plant, make(), steps=600, sigma=0.05, t_dist=5.0)
        clean = _run(plant, make(), steps=300, sigma=0.0, t_dist=5.0)
        u, e = noisy.u[300:, 0], noisy.y_true[300:, 0] - 1.0
        out[label] = {
            "std_u": float(u.std()),
            "std_du": float(np.diff(u).std()),
            "rms_error": float(np.sqrt(np.mean(e**2))),
            "iae_disturbance_no_noise": float(np.abs(clean.y_true[50:, 0] - 1.0).sum() * plant.Ts),
        }
    return out


def offset_case() -> dict[str, dict[str, float]]:
    plant, out = _stable(), {}
    configs = _configs(plant, 0.0, 1e-3)
    for label in (KF_INT, KF_WHITE, KF_OUT_PLANT, KF_IN_AUG, KF_OUT_AUG):
        make = configs[label]
        run = _run(plant, make(), steps=300, sigma=0.0, t_dist=1.0)
        out[label] = {"mean_error_last_50": float((run.y_true[-50:, 0] - 1.0).mean())}
    return out


def timing_case(n: int = 2000) -> dict[str, dict[str, float]]:
    """Median wall time of one ``update`` (predict + correct) [us]."""
    pend = NonlinearModel(
        lambda x, u: ca.vertcat(x[1], -9.81 * ca.sin(x[0]) + u[0]),
        lambda x, u: x[0],
        nx=2,
        nu=1,
        Ts=0.05,
    )
    filters = {
        "KalmanFilter, nx=2": KalmanFilter(_stable(), Q=1e-4, R=1e-2),
        "KalmanFilter steady state, nx=2": KalmanFilter(
            _stable(), Q=1e-4, R=1e-2, steady_state=True
        ),
        "KalmanFilter input states, nx=3": KalmanFilter(
            _stable(), Q=1e-4, R=1e-2, disturbance="input", disturbance_noise=1e-4
        ),
        "ExtendedKalmanFilter pendulum, nx=2": ExtendedKalmanFilter(pend, Q=1e-6, R=1e-4),
    }
    out = {}
    for label, obs in filters.items():
        times = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            obs.update([np.sin(0.01 * k)], [0.0])
            times[k] = time.perf_counter() - t0
        out[label] = {"median_us": float(np.median(times) * 1e6)}
    return out


def study() -> dict[str, Any]:
    return {
        "unstable": unstable_case(),
        "noise": noise_case(),
        "offset": offset_case(),
        "timing": timing_case(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    res = study()
    for case, rows in res.items():
        print(f"\n[{case}]")
        for label, metrics in rows.items():
            vals = "  ".join(f"{k}={val:.4g}" for k, val in metrics.items())
            print(f"  {label:62s} {vals}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "observer_study.json").write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
