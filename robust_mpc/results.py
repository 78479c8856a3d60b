"""Frozen results: one controller step, one closed-loop run."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .qp import SolveStatus

__all__ = ["StepResult", "ClosedLoopResult"]


def _ro(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


_STEP_ARRAYS = (
    "u",
    "U",
    "u_sequence",
    "u_base",
    "y_pred",
    "y_base",
    "reference",
    "disturbance",
    "slack",
)


@dataclass(frozen=True)
class StepResult:
    """What one EPSAC step computed.

    Attributes
    ----------
    u : (nu,) input applied now, ``u_base(t|t) + du(t|t)`` (after clipping in clipping mode).
    U : (nu*Nu,) optimal deviations from the base sequence (input-major).
    u_sequence : (N2, nu) optimal input sequence ``u(t..t+N2-1|t)``.
    u_base : (N2, nu) base input sequence used for the final prediction.
    y_pred : (N2-N1+1, ny) predicted outputs ``Ybar + G U``.
    y_base : (N2-N1+1, ny) base response ``Ybar`` (including the predicted disturbance).
    reference : (N2-N1+1, ny) reference trajectory ``R``.
    disturbance : (ny,) current disturbance estimate ``n(t) = y(t) - x(t)``.
    cost : float, value of the EPSAC cost (7) (with the optional input weight and slack terms).
    status : :class:`~robust_mpc.qp.SolveStatus`.
    status_text : str, what the back-end said.
    iterations : int, NEPSAC iterations (1 for linear models).
    last_change : float, NEPSAC: ``max |dU|`` of the last Gauss-Newton direction [input
        units] (0 for linear models and IPOPT).
    qp_iterations : int, back-end iterations summed over the step (-1 if not reported).
    solve_time : float, wall time of the whole step [s].
    slack : (n_soft,) slack of the soft output constraints (0 when they hold).
    clipped : bool, clipping mode saturated the input.
    fallback : bool, the safe action was applied instead of a solution.
    measurement_replaced : bool, a non-finite measurement was replaced per the NaN policy.
    """

    u: np.ndarray
    U: np.ndarray
    u_sequence: np.ndarray
    u_base: np.ndarray
    y_pred: np.ndarray
    y_base: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray
    cost: float
    status: SolveStatus
    status_text: str = ""
    iterations: int = 1
    qp_iterations: int = -1
    solve_time: float = 0.0
    slack: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0)))
    clipped: bool = False
    fallback: bool = False
    measurement_replaced: bool = False
    last_change: float = 0.0

    def __post_init__(self) -> None:
        # arrays become read-only in place (the controller hands over arrays it no longer
        # writes); anything else is converted. This runs every control step: keep it lean.
        for name in _STEP_ARRAYS:
            val = getattr(self, name)
            if type(val) is np.ndarray:
                val.flags.writeable = False
            else:
                object.__setattr__(self, name, _ro(val))


@dataclass(frozen=True)
class ClosedLoopResult:
    """A closed-loop run: every signal as a read-only array indexed by sample.

    Attributes
    ----------
    t : (n,) times [s].
    y : (n, ny) measured plant outputs (with noise and NaN injections as measured).
    y_true : (n, ny) plant outputs without measurement noise.
    u : (n, nu) applied inputs.
    w : (n, ny) set-points.
    x : (n+1, nx) plant states.
    status : tuple of SolveStatus, one per step.
    solve_time : (n,) controller step time [s].
    iterations : (n,) NEPSAC iterations.
    y_pred : (n, ny) the one-step-ahead prediction ``y(t+N1|t)``.
    x_estimate : (n, nx_hat) observer estimates ``x(t|t)`` passed to the controller, or None.
    flags : dict of (n,) bool arrays: ``fallback``, ``clipped``, ``measurement_replaced``.
    """

    t: np.ndarray
    y: np.ndarray
    y_true: np.ndarray
    u: np.ndarray
    w: np.ndarray
    x: np.ndarray
    status: tuple[SolveStatus, ...]
    solve_time: np.ndarray
    iterations: np.ndarray
    y_pred: np.ndarray
    flags: dict[str, np.ndarray]
    Ts: float
    x_estimate: np.ndarray | None = None
    output_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.x_estimate is not None:
            object.__setattr__(self, "x_estimate", _ro(self.x_estimate))
        for name in ("t", "y", "y_true", "u", "w", "x", "solve_time", "iterations", "y_pred"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        object.__setattr__(
            self, "flags", {k: np.array(v, dtype=bool) for k, v in self.flags.items()}
        )
        for arr in self.flags.values():
            arr.setflags(write=False)

    @property
    def n_steps(self) -> int:
        return int(self.t.size)

    def _names(self) -> tuple[list[str], list[str]]:
        ny, nu = self.y.shape[1], self.u.shape[1]
        yn = (
            list(self.output_names)
            if len(self.output_names) == ny
            else [f"y{i}" for i in range(ny)]
        )
        un = list(self.input_names) if len(self.input_names) == nu else [f"u{i}" for i in range(nu)]
        return yn, un

    def to_dict(self) -> dict[str, Any]:
        """Plain lists, JSON-ready."""
        yn, un = self._names()
        return {
            "Ts": self.Ts,
            "t": self.t.tolist(),
            "outputs": yn,
            "inputs": un,
            "y": self.y.tolist(),
            "y_true": self.y_true.tolist(),
            "u": self.u.tolist(),
            "w": self.w.tolist(),
            "x": self.x.tolist(),
            "y_pred": self.y_pred.tolist(),
            "status": [s.value for s in self.status],
            "solve_time": self.solve_time.tolist(),
            "iterations": self.iterations.tolist(),
            "flags": {k: v.tolist() for k, v in self.flags.items()},
        }

    def to_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(_nan_to_none(self.to_dict())))
        return path

    def to_csv(self, path: str | Path) -> Path:
        """One row per sample: t, outputs, true outputs, inputs, set-points, status, time."""
        path = Path(path)
        yn, un = self._names()
        header = [
            "t",
            *yn,
            *[f"{n}_true" for n in yn],
            *un,
            *[f"{n}_setpoint" for n in yn],
            "status",
            "solve_time_s",
            "iterations",
            *sorted(self.flags),
        ]
        with path.open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(header)
            for k in range(self.n_steps):
                wr.writerow(
                    [
                        f"{self.t[k]:.9g}",
                        *self.y[k],
                        *self.y_true[k],
                        *self.u[k],
                        *self.w[k],
                        self.status[k].value,
                        f"{self.solve_time[k]:.6g}",
                        int(self.iterations[k]),
                        *[int(self.flags[f][k]) for f in sorted(self.flags)],
                    ]
                )
        return path

    def timing(self) -> dict[str, float]:
        """Median, p99 and max of the per-step controller time [s]."""
        st = self.solve_time
        return {
            "median_s": float(np.median(st)),
            "p99_s": float(np.percentile(st, 99)),
            "max_s": float(st.max()),
        }


def _nan_to_none(obj: Any) -> Any:
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, list):
        return [_nan_to_none(o) for o in obj]
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    return obj
