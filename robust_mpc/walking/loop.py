"""The cart-table closed loop: any generator on two cart-table plants (x, y).

:func:`simulate` runs a :class:`~robust_mpc.walking.generator.CartTableGenerator` (any
kind) on two cart-tables of COM height ``plant_zc`` (the model's may differ: the paper's
0.41 m model on a 0.38 m plant), with pushes as velocity kicks, Gaussian noise on the
measured COM position, a divergence stop and the wall time of every generator step. The
reference is a :class:`~robust_mpc.walking.gait.GaitPlan`, its sampled
:class:`~robust_mpc.walking.gait.GaitTrajectory` or your own
:class:`~robust_mpc.walking.gait.ZmpReference` (arrays). The result is one
:class:`WalkingResult`; :func:`walking_metrics` measures it against the plan's support
polygons or, given no plan, against the result's own ZMP bounds (arrays).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from . import _validate as _v
from .cart_table import dcm_reference
from .gait import GaitPlan, GaitTrajectory, ZmpReference
from .generator import CartTableGenerator

__all__ = ["WalkingResult", "as_zmp_reference", "simulate", "walking_metrics"]


def as_zmp_reference(reference: Any, Ts: float) -> ZmpReference:
    """A :class:`ZmpReference` from a GaitPlan (sampled at ``Ts``), a GaitTrajectory or a
    ZmpReference (whose ``Ts`` must be ``Ts``)."""
    if isinstance(reference, GaitPlan):
        return reference.reference(Ts)
    if isinstance(reference, GaitTrajectory):
        ref = reference.reference()
    elif isinstance(reference, ZmpReference):
        ref = reference
    else:
        raise ProblemDefinitionError(
            "reference must be a GaitPlan, a GaitTrajectory or a ZmpReference "
            f"(got {type(reference).__name__})"
        )
    if abs(ref.Ts - Ts) > 1e-12:
        raise ProblemDefinitionError(
            f"the reference's Ts must equal the generator's Ts={Ts} (got {ref.Ts})"
        )
    return ref


@dataclass(frozen=True)
class WalkingResult:
    """Closed-loop cart-table run (read-only arrays; K samples, leading axis time).

    Attributes
    ----------
    t : (K,) array [s]
    state : (K, 2, 3) array, plant ``[x, xdot, xddot]`` per axis at each sample
    zmp : (K, 2) array, plant ZMP [m]
    zmp_reference : (K, 2) array [m]
    zmp_bounds : (K, 4) array, ``[x_min, x_max, y_min, y_max]`` [m]
    jerk : (K, 2) array, applied jerk [m/s^3]
    jerk_unsaturated : (K, 2) array, the generator's jerk before the eq. (16) saturation
    step_time : (K,) array, wall time of the generator step (both axes) [s]
    axis_step_time : (K, 2) array, wall time of each axis' EPSAC step [s] (0 for preview)
    slack : (K, 2) array, largest soft-constraint slack per axis [m] (0 without soft rows)
    saturated : (K, 2) bool array
    status_counts : dict, SolveStatus value -> count over the run (both axes)
    plant_zc : float [m]
    diverged : bool, the run stopped because the ZMP error exceeded ``divergence``
    generator : str, the generator's name
    """

    t: np.ndarray
    state: np.ndarray
    zmp: np.ndarray
    zmp_reference: np.ndarray
    zmp_bounds: np.ndarray
    jerk: np.ndarray
    jerk_unsaturated: np.ndarray
    step_time: np.ndarray
    axis_step_time: np.ndarray
    slack: np.ndarray
    saturated: np.ndarray
    status_counts: dict[str, int]
    plant_zc: float
    diverged: bool
    generator: str = ""

    @property
    def com(self) -> np.ndarray:
        """(K, 2) COM position [m]."""
        return self.state[..., 0]

    @property
    def error(self) -> np.ndarray:
        """(K, 2) ZMP tracking error ``p - p_ref`` [m]."""
        return self.zmp - self.zmp_reference

    @property
    def rms_error(self) -> np.ndarray:
        """(2,) RMS of the tracking error [m]."""
        return np.sqrt(np.mean(self.error**2, axis=0))

    @property
    def max_error(self) -> np.ndarray:
        """(2,) largest absolute tracking error [m]."""
        return np.max(np.abs(self.error), axis=0)


def _loop_inputs(
    generator: Any,
    reference: Any,
    plant_zc: float,
    n_samples: int | None,
    divergence: float,
    measurement_noise: float,
    velocity_kicks: Mapping[int, Any] | None,
) -> tuple[ZmpReference, float, int, float, float, dict[int, np.ndarray]]:
    if not isinstance(generator, CartTableGenerator):
        raise ProblemDefinitionError(
            f"generator must be a CartTableGenerator (got {type(generator).__name__})"
        )
    ref = as_zmp_reference(reference, generator.Ts)
    zc_p = _v.positive("plant_zc", plant_zc, " m")
    div = _v.positive("divergence", divergence, " m")
    K = (
        ref.n_samples
        if n_samples is None
        else min(_v.integer_at_least("n_samples", n_samples, 1), ref.n_samples)
    )
    noise = float(measurement_noise)
    if not (math.isfinite(noise) and noise >= 0.0):
        raise ProblemDefinitionError(
            f"measurement_noise must be a finite value >= 0 m (got {measurement_noise!r})"
        )
    kicks = {
        int(k): _v.finite_array("velocity_kicks", v, shape=(2,))
        for k, v in (velocity_kicks or {}).items()
    }
    return ref, zc_p, K, div, noise, kicks


_LOG_SHAPES = (
    ("state", (2, 3)),
    ("jerk", (2,)),
    ("raw", (2,)),
    ("time", ()),
    ("axis_time", (2,)),
    ("slack", (2,)),
)


def _log_results(
    log: dict[str, np.ndarray], k: int, results: tuple[Any, ...], counts: dict[str, int]
) -> None:
    """Per-axis solve time, largest slack and status of the generator's last EPSAC steps."""
    for a, r in enumerate(results):
        log["axis_time"][k, a] = r.solve_time
        log["slack"][k, a] = float(np.max(r.slack, initial=0.0))
        counts[r.status.value] = counts.get(r.status.value, 0) + 1


def _padded_windows(
    generator: CartTableGenerator, ref: ZmpReference
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Reference, bounds (and DCM reference) padded with ``horizon + 1`` last samples."""
    H = generator.horizon
    pad = lambda a: np.vstack([a, np.repeat(a[-1:], H + 1, axis=0)])  # noqa: E731
    dcm = None
    if generator.dcm_output:
        dcm = pad(dcm_reference(ref.zmp_reference, ref.Ts, zc=generator.zc, g=generator.g))
    return pad(ref.zmp_reference), pad(ref.zmp_bounds), dcm


def simulate(
    generator: CartTableGenerator,
    reference: GaitPlan | GaitTrajectory | ZmpReference,
    *,
    plant_zc: float,
    x0: np.ndarray | None = None,
    n_samples: int | None = None,
    divergence: float = 1.0,
    velocity_kicks: Mapping[int, Any] | None = None,
    measurement_noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> WalkingResult:
    """Run ``generator`` on two cart-table plants of height ``plant_zc``.

    Parameters
    ----------
    generator : CartTableGenerator (reset here)
    reference : GaitPlan, GaitTrajectory or ZmpReference (its ``Ts`` is the generator's);
        the windows are padded past its end with the last sample
    plant_zc : float, plant COM height [m]
    x0 : (2, 3) array or None, initial plant state; None: at rest on the first reference
    n_samples : int or None, number of samples to run (None: the whole reference)
    divergence : float, the run stops (``diverged=True``) when the ZMP error exceeds it [m]
    velocity_kicks : mapping ``{sample: (2,) velocity change}`` or None: pushes, added to the
        plant's COM velocity (x, y) before that sample [m/s]
    measurement_noise : float, standard deviation of the Gaussian noise on the COM position
        the generator sees (and its ZMP from it); the plant is not affected [m]
    rng : numpy Generator for the noise (None: ``default_rng()``)

    Returns
    -------
    WalkingResult
    """
    ref, zc_p, K, div, noise, kicks = _loop_inputs(
        generator, reference, plant_zc, n_samples, divergence, measurement_noise, velocity_kicks
    )
    if noise > 0.0 and rng is None:
        rng = np.random.default_rng()
    H = generator.horizon
    ref_all = ref.zmp_reference
    ref_pad, bnd_pad, dcm_pad = _padded_windows(generator, ref)
    if x0 is None:
        X = np.zeros((2, 3))
        X[:, 0] = ref_all[0]
    else:
        X = _v.finite_array("x0", x0, shape=(2, 3)).copy()
    generator.reset(X)
    Ts, c_p = ref.Ts, zc_p / generator.g
    Ad = np.array([[1.0, Ts, Ts**2 / 2], [0.0, 1.0, Ts], [0.0, 0.0, 1.0]])
    bd = np.array([Ts**3 / 6, Ts**2 / 2, Ts])
    log = {n: np.zeros((K,) + s) for n, s in _LOG_SHAPES}
    counts: dict[str, int] = {}
    diverged, n = False, K
    for k in range(K):
        if k in kicks:
            X = X.copy()
            X[:, 1] += kicks[k]
        log["state"][k] = X
        zmp = X[:, 0] - c_p * X[:, 2]
        e = zmp - ref_all[k]
        if not (abs(e[0]) <= div and abs(e[1]) <= div and math.isfinite(X.sum())):
            diverged, n = True, k
            break
        Xm = X
        if noise > 0.0:
            assert rng is not None
            Xm = X.copy()
            Xm[:, 0] += noise * rng.standard_normal(2)
            zmp = Xm[:, 0] - c_p * Xm[:, 2]
        dcm_w = None if dcm_pad is None else dcm_pad[k : k + H + 1]
        t0 = time.perf_counter()
        u = generator.jerk(
            Xm, ref_pad[k : k + H + 1], bnd_pad[k : k + H + 1], zmp=zmp, dcm_reference=dcm_w
        )
        log["time"][k] = time.perf_counter() - t0
        _log_results(log, k, generator.last_results, counts)
        log["jerk"][k], log["raw"][k] = u, generator.last_unsaturated
        X = X @ Ad.T + u[:, None] * bd
    return _result(log, n, ref, c_p, zc_p, counts, diverged, generator.name)


def _result(
    log: dict[str, np.ndarray],
    n: int,
    ref: ZmpReference,
    c_p: float,
    zc_p: float,
    counts: dict[str, int],
    diverged: bool,
    name: str,
) -> WalkingResult:
    ro = _v.read_only
    st = log["state"][:n]
    sat = np.array(log["jerk"][:n] != log["raw"][:n])
    sat.setflags(write=False)
    return WalkingResult(
        t=ro(np.arange(n) * ref.Ts),
        state=ro(st),
        zmp=ro(st[..., 0] - c_p * st[..., 2]),
        zmp_reference=ro(ref.zmp_reference[:n]),
        zmp_bounds=ro(ref.zmp_bounds[:n]),
        jerk=ro(log["jerk"][:n]),
        jerk_unsaturated=ro(log["raw"][:n]),
        step_time=ro(log["time"][:n]),
        axis_step_time=ro(log["axis_time"][:n]),
        slack=ro(log["slack"][:n]),
        saturated=sat,
        status_counts=counts,
        plant_zc=zc_p,
        diverged=diverged,
        generator=name,
    )


def _box_violation(zmp: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Signed distance outside the per-axis box (positive outside, minus the margin inside)."""
    d = np.column_stack(
        [
            bounds[:, 0] - zmp[:, 0],
            zmp[:, 0] - bounds[:, 1],
            bounds[:, 2] - zmp[:, 1],
            zmp[:, 1] - bounds[:, 3],
        ]
    )
    return d.max(axis=1)


def walking_metrics(result: WalkingResult, support: GaitPlan | None = None) -> dict[str, Any]:
    """Tracking, support and effort figures of a run.

    Parameters
    ----------
    result : WalkingResult
    support : GaitPlan or None: measure the support against the plan's support polygons
        (convex hull of the soles in contact); None: against the run's own per-axis ZMP
        bounds ``result.zmp_bounds`` (your arrays)

    Returns
    -------
    dict with ``zmp_rms_m`` / ``zmp_max_error_m`` (both axes together, Euclidean norm of
    the 2-D error) and per axis (``*_x``, ``*_y``), ``support_violation_max_m`` (largest
    distance of the ZMP outside the support, 0 when always inside),
    ``support_margin_min_m``, ``support_violation_samples``, ``jerk_peak`` [m/s^3],
    ``com_final_x_m``, ``samples``, ``diverged``, ``step_median_ms`` / ``step_p99_ms``
    (the generator step, both axes), ``axis_step_median_ms`` / ``axis_step_p99_ms`` (one
    EPSAC step), ``saturated_samples``, ``slack_max_m``, ``status_counts``.
    """
    if not isinstance(result, WalkingResult):
        raise ProblemDefinitionError(
            f"result must be a WalkingResult (got {type(result).__name__})"
        )
    if support is not None and not isinstance(support, GaitPlan):
        raise ProblemDefinitionError(
            f"support must be a GaitPlan or None (got {type(support).__name__})"
        )
    e = np.asarray(result.zmp) - np.asarray(result.zmp_reference)
    n = e.shape[0]
    if n == 0:
        raise ProblemDefinitionError("the run has no samples")
    en = np.linalg.norm(e, axis=1)
    if support is None:
        viol = _box_violation(np.asarray(result.zmp), np.asarray(result.zmp_bounds))
    else:
        viol = support.support_violation(np.asarray(result.t), np.asarray(result.zmp))
    return {
        "samples": int(n),
        "zmp_rms_m": float(np.sqrt(np.mean(en**2))),
        "zmp_rms_x_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "zmp_rms_y_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "zmp_max_error_m": float(en.max()),
        "zmp_max_error_x_m": float(np.abs(e[:, 0]).max()),
        "zmp_max_error_y_m": float(np.abs(e[:, 1]).max()),
        "support_violation_max_m": float(max(viol.max(), 0.0)),
        "support_margin_min_m": float(-viol.max()),
        "support_violation_samples": int(np.sum(viol > 0.0)),
        "jerk_peak": float(np.abs(result.jerk).max()),
        "com_final_x_m": float(result.state[-1, 0, 0]),
        "diverged": bool(result.diverged),
        "step_median_ms": float(np.median(result.step_time) * 1e3),
        "step_p99_ms": float(np.percentile(result.step_time, 99) * 1e3),
        "axis_step_median_ms": float(np.median(result.axis_step_time) * 1e3),
        "axis_step_p99_ms": float(np.percentile(result.axis_step_time, 99) * 1e3),
        "saturated_samples": int(result.saturated.any(axis=1).sum()),
        "slack_max_m": float(result.slack.max(initial=0.0)),
        "status_counts": dict(result.status_counts),
    }
