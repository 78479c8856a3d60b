"""The numbers a step starts from (:class:`StepInputs`).

A step's measurement checks and NaN policy, the disturbance estimate ``n(t)`` and its
prediction, the measured disturbances and their preview, the reference trajectory, the
base input sequence and the per-step input and output bounds; and, after the solve, the
input slacks of soft input bounds. A part of :class:`~robust_mpc.Epsac` (see
:mod:`robust_mpc._epsac_state`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._epsac_state import EpsacState
from .exceptions import MeasurementError, ProblemDefinitionError
from .prediction import as_setpoint, reference_trajectory

__all__ = ["StepInputs"]


class StepInputs(EpsacState):
    """Measurements, prediction of the disturbance, reference, base and bounds of a step
    (module docstring)."""

    def _input_slack(self, useq: np.ndarray) -> np.ndarray:
        """Per input, the largest violation of this step's input bounds by ``useq`` (the
        slack of the soft input bounds at the optimum)."""
        lo, hi = self._step_bounds_h or (self._u_lo_h, self._u_hi_h)
        if lo is None or hi is None:
            lo, hi = self.u_min[None, :], self.u_max[None, :]
        viol = np.maximum(lo - useq, useq - hi).max(axis=0)
        return np.maximum(viol, 0.0)

    def _prepare(self, y, w, x, u_base, y_min, y_max, u_min, u_max, d) -> tuple[Any, ...]:
        """Measurements, disturbance prediction, reference, base sequence and bounds of a
        step (updates the model state of the realigned structure and the disturbance
        filters)."""
        ny, nu = self.ny, self.nu
        y_arr = np.asarray(y, dtype=float).reshape(-1) if np.ndim(y) else np.array([float(y)])
        if y_arr.size != ny:
            raise MeasurementError(f"y must have {ny} entries (got shape {np.shape(y)})")
        replaced = False

        # ---------------------------------------------- model state and disturbance
        if self.structure == "realigned":
            if x is None:
                raise MeasurementError(
                    "the realigned structure needs the measured plant state x in step()"
                )
            x_arr = np.asarray(x, dtype=float).reshape(-1)
            if x_arr.size != self.model.nx:
                raise MeasurementError(
                    f"x must have {self.model.nx} entries (got shape {np.shape(x)})"
                )
            if not np.isfinite(x_arr).all():
                if self.nan_policy == "raise":
                    raise MeasurementError(
                        f"x must be finite (got {x_arr.tolist()}); nan_policy='predict' replaces it"
                    )
                x_arr = np.where(np.isfinite(x_arr), x_arr, self._xm)
                replaced = True
            self._xm = x_arr.copy()
        x_model_out = self.model.output(self._xm, self._u_prev)
        D_seq = None if (d is None and not self.nd) else self._measured_disturbance(d)
        if D_seq is not None:
            x_model_out = x_model_out + self.measured_disturbance.output(self._xd, D_seq[0])  # type: ignore[union-attr]
        if not np.isfinite(y_arr).all():
            if self.nan_policy == "raise":
                raise MeasurementError(
                    f"y must be finite (got {y_arr.tolist()}); nan_policy='predict' replaces it"
                )
            y_arr = np.where(np.isfinite(y_arr), y_arr, x_model_out + self._n_prev)
            replaced = True
        n_t = y_arr - x_model_out
        self.__dict__["_n_prev"] = n_t  # hot path: past the write guard (see __setattr__)
        preds = self._predictors
        for i, pred in enumerate(preds):
            pred.update(float(n_t[i]))
        if self._constant_disturbance:  # 1/(1 - q^-1) on every output: n(t+k|t) = n(t)
            n_pred = np.repeat(n_t, self.n_rows)
        else:
            n_pred = np.empty(ny * self.n_rows)
            for i, pred in enumerate(preds):
                n_pred[i * self.n_rows : (i + 1) * self.n_rows] = pred.predict()[self.N1 - 1 :]
        if D_seq is not None:  # the measured disturbance's predicted effect joins the base
            n_pred = n_pred + self._Od @ self._xd + self._Td @ D_seq.T.reshape(-1)

        # ---------------------------------------------- reference
        R = self._reference(y_arr, w)

        # ---------------------------------------------- base input sequence
        held = False
        if u_base is not None:
            ub = np.array(u_base, dtype=float)  # a copy: results hand out read-only arrays
            if ub.ndim == 1 and nu == 1:
                ub = ub[:, None]
            if ub.shape != (self.N2, nu) or not np.isfinite(ub).all():
                raise ProblemDefinitionError(
                    f"u_base must be a finite array of shape ({self.N2}, {nu}) "
                    f"(got {np.shape(u_base)})"
                )
        elif self.base == "shifted" and self._useq_prev is not None:
            ub = np.vstack([self._useq_prev[1:], self._useq_prev[-1:]])
        else:
            ub = np.repeat(self._u_prev[None, :], self.N2, axis=0)
            held = True

        # ---------------------------------------------- output bounds for this step
        ylo, yhi = self._step_output_bounds(y_min, y_max)
        if u_min is None and u_max is None and self._step_limits is None:
            u_lo0, u_hi0 = self.u_min, self.u_max  # the common case, without a call
        else:
            u_lo0, u_hi0 = self._step_input_bounds(u_min, u_max)

        return y_arr, n_t, n_pred, R, ub, held, ylo, yhi, u_lo0, u_hi0, D_seq, replaced

    def _reference(self, y_arr: np.ndarray, w: Any) -> np.ndarray:
        """The stacked reference ``R`` (rows N1..N2, output-major) of the set-point ``w``."""
        if self._alpha_zero:
            arr = np.asarray(w, dtype=float)
            if arr.shape == (self.ny,) and np.isfinite(arr).all():
                return np.repeat(arr, self.n_rows)  # one set-point held: R = w on every row
            if arr.ndim == 0 and np.isfinite(arr):
                return np.full(self.ny * self.n_rows, float(arr))
            if arr.shape == (self.N2, self.ny):  # a full preview: R = w on the predicted rows
                if not np.isfinite(arr).all():
                    raise ProblemDefinitionError("w must contain only finite numbers")
                return arr[self.N1 - 1 :].T.flatten()  # a copy
        W = as_setpoint("w", w, self.N2, self.ny)
        return reference_trajectory(y_arr, W, self.alpha)[self.N1 - 1 :].T.reshape(-1)

    def _measured_disturbance(self, d: Any) -> np.ndarray | None:
        """This step's (N2, nd) disturbance sequence ``d(t..t+N2-1)``, or None."""
        if self.measured_disturbance is None:
            if d is not None:
                raise ProblemDefinitionError(
                    "d (measured disturbances) needs measured_disturbance declared at "
                    "construction (a LinearModel from d to the outputs)"
                )
            return None
        nd = self.nd
        if d is None:
            raise MeasurementError(
                f"the controller has {nd} measured disturbance(s): pass d=(nd,) or a "
                f"preview (n, {nd}) to step()"
            )
        arr = np.asarray(d, dtype=float)
        if arr.ndim == 0 and nd == 1:
            arr = arr.reshape(1, 1)
        elif arr.ndim == 1 and arr.size == nd:
            arr = arr[None, :]
        elif arr.ndim == 1 and nd == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != nd or arr.shape[0] == 0:
            raise MeasurementError(
                f"d must be ({nd},) or a preview (n, {nd}) (got shape {np.shape(d)})"
            )
        if not np.isfinite(arr).all():
            raise MeasurementError(f"d must be finite (got {arr.tolist()})")
        if arr.shape[0] >= self.N2:
            return arr[: self.N2]
        return np.vstack([arr, np.repeat(arr[-1:], self.N2 - arr.shape[0], axis=0)])

    def _step_input_bounds(self, u_min: Any, u_max: Any) -> tuple[np.ndarray, np.ndarray]:
        """Set this step's per-sample input limits; returns the bounds of ``u(t|t)``."""
        if u_min is None and u_max is None:
            if self._step_limits is not None:
                self._step_limits = None
                self._step_bounds_h = None
            return self.u_min, self.u_max
        if not self._u_declared:
            raise ProblemDefinitionError(
                "per-step u_min/u_max need input bounds declared at construction "
                "(pass u_min and/or u_max to the controller, -inf/inf allowed)"
            )
        N2, nu = self.N2, self.nu
        arrs = []
        for name, b, base in (
            ("u_min", u_min, self._u_lo_h if self._u_lo_h is not None else self.u_min),
            ("u_max", u_max, self._u_hi_h if self._u_hi_h is not None else self.u_max),
        ):
            if b is None:
                arrs.append(np.broadcast_to(base, (N2, nu)))
                continue
            arr = np.asarray(b, dtype=float)
            if arr.ndim == 0 or (arr.ndim == 1 and arr.size == nu):
                arr = np.broadcast_to(arr, (N2, nu))
            elif arr.ndim == 1 and nu == 1 and arr.size == N2:
                arr = arr[:, None]
            if arr.shape != (N2, nu) or np.isnan(arr).any():
                raise ProblemDefinitionError(
                    f"{name} must be ({nu},) or ({N2}, {nu}) without NaN (got shape {np.shape(b)})"
                )
            arrs.append(arr)
        lo_h, hi_h = arrs
        bad = np.argwhere(lo_h > hi_h)
        if bad.size:
            j, i = (int(k) for k in bad[0])
            raise ProblemDefinitionError(
                f"u_min must be <= u_max at every sample (sample {j}, input {i}: "
                f"{lo_h[j, i]:g} > {hi_h[j, i]:g})"
            )
        self._step_limits = self._inrows.per_sample_limits(lo_h, hi_h)
        self._step_bounds_h = (lo_h, hi_h)
        return lo_h[0].copy(), hi_h[0].copy()

    def _step_output_bounds(self, y_min: Any, y_max: Any) -> tuple[np.ndarray, np.ndarray]:
        if y_min is None and y_max is None:
            return self._ylo_default, self._yhi_default
        if not self._y_declared:
            raise ProblemDefinitionError(
                "per-step y_min/y_max need output constraints declared at construction "
                "(pass y_min and/or y_max to the controller, -inf/inf allowed)"
            )
        lo = self._ylo_default if y_min is None else self._horizon_bound("y_min", y_min)
        hi = self._yhi_default if y_max is None else self._horizon_bound("y_max", y_max)
        ok = lo <= hi  # False where either is NaN, too
        if not ok.all():
            for name, b in (("y_min", lo), ("y_max", hi)):
                if np.isnan(b).any():
                    raise ProblemDefinitionError(
                        f"{name} must not contain NaN "
                        f"(got NaN at row {int(np.flatnonzero(np.isnan(b))[0])})"
                    )
            k = int(np.flatnonzero(~ok)[0])
            raise ProblemDefinitionError(
                f"y_min must be <= y_max at every predicted sample (row {k}: {lo[k]:g} > {hi[k]:g})"
            )
        return lo, hi

    def _horizon_bound(self, name: str, b: Any) -> np.ndarray:
        """A per-step bound as a stacked (ny*n_rows,) array, output-major (NaN is caught by
        the caller's ordering check)."""
        arr = np.asarray(b, dtype=float)
        n, ny = self.n_rows, self.ny
        if arr.shape == (n, ny):
            return arr.T.reshape(-1).copy()  # a copy: last_qp() reads it after the step
        if arr.ndim == 0:
            arr = np.full((n, ny), float(arr))
        elif arr.ndim == 1 and arr.size == ny and not (ny == 1 and n != 1 and arr.size == n):
            arr = np.repeat(arr[None, :], n, axis=0)
        elif arr.ndim == 1 and ny == 1 and arr.size == n:
            arr = arr[:, None]
        if arr.shape != (n, ny):
            raise ProblemDefinitionError(
                f"{name} must be ({ny},) or ({n}, {ny}) without NaN (got shape {np.shape(b)})"
            )
        return arr.T.reshape(-1).copy()
