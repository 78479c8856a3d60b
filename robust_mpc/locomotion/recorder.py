"""Records of a walk: :class:`WalkLog`, the per-tick log, contact margins and the metrics."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from ..walking.support import SoleGeometry, convex_hull, polygon_violation, sole_corners

__all__ = [
    "WalkLog",
    "log_shapes",
    "new_log",
    "write_tick",
    "finish_log",
    "contact_polygon_margins",
    "walk_metrics",
    "transient_mask",
    "cop_metrics",
    "tracking_metrics",
    "step_metrics",
    "measured_footstep_metrics",
    "steering_metrics",
    "zmp_by_phase",
    "recovery_metrics",
    "estimation_metrics",
]


@dataclass(frozen=True)
class WalkLog:
    """Per-tick records of a walk (arrays, leading axis time) and events.

    ``t`` (K,), ``com`` (K, 3) measured, ``com_velocity`` (K, 3), ``com_model`` (K, 2, 3)
    cart-table state, ``zmp_model`` (K, 2), ``zmp_reference`` (K, 2), ``cop`` (K, 2)
    measured, ``bounds`` (K, 4), ``cop_violation`` (K,) signed distance of the CoP to the
    planned support polygon (>0 outside), ``cop_edge_margin`` (K,) distance of the CoP
    inside the hull of the feet in contact (measured poses), ``support_violation`` (K,)
    signed distance of the CoP to the hull of the soles in planned contact at their measured
    poses (>0 outside), ``contact_planned`` (K, 2) planned contact flags (1 = in contact),
    ``sole_tilt`` (K, 2) angle of each sole's normal from the vertical [rad],
    ``sole_pose`` (K, 2, 3) measured sole ``(x, y, yaw)``, ``sole_correction`` (K, 2, 2)
    the horizontal offset added to each sole's IK target, ``foot_forces`` (K, 2),
    ``base_height`` (K,), ``base_tilt`` (K,), ``q_target`` / ``q_measured`` (K, n),
    ``feet_command`` (K, 2, 3), ``next_step_length`` (K,) and ``next_step_width`` (K,)
    of the footstep to land next relative to the stance foot, ``dcm`` (K, 2) measured,
    ``dcm_nominal`` (K, 2), ``q`` (K, nq) IK configuration, with the state estimator
    ``est_com`` / ``est_com_velocity`` (K, 3), ``est_cop`` (K, 2), ``est_com_kinematic``
    (K, 3), ``est_external_force`` (K, 2) and ``contact_detected`` (K, 2) (NaN without it;
    ``com``, ``cop``, ... are the simulator's truth),
    ``dcm_nominal`` (K, 2), ``q`` (K, nq) IK configuration, ``ankle_tilt`` (K, 2, 2)
    sole rotations ``[roll, pitch]`` [rad], and of the stabiliser (NaN without it)
    ``zmp_desired`` (K, 2) its desired ZMP (world), ``force_share`` (K, 2) each foot's
    desired share of the normal force, ``com_offset`` (K, 2) and ``sole_height`` (K, 2)
    its offsets of the COM and sole targets [m],
    ``footsteps`` (F, 3) final plan, ``footsteps_nominal`` (F, 3), ``touchdowns`` list of
    ``(t, index, x, y)``, ``fallen`` / ``fall_time`` / ``fall_reason``, ``push`` dict,
    ``timing`` dict of seconds spent, ``joint_names``.
    """

    data: dict[str, np.ndarray]
    footsteps: np.ndarray
    footsteps_nominal: np.ndarray
    footstep_sides: np.ndarray
    touchdowns: list
    fallen: bool
    fall_time: float | None
    fall_reason: str
    push: dict
    timing: dict
    joint_names: tuple[str, ...]
    info: dict

    def measured_footsteps(self, settle: float = 0.05) -> dict[int, np.ndarray]:
        """Where the feet really landed: ``{footstep index: measured sole (x, y, yaw)}``.

        Each landed footstep is read ``settle`` seconds into the single support after its
        double support (the foot carries the load by then); footsteps 0 and 1, the initial
        stance, at the first tick. Footsteps without a finite measurement are left out."""
        t = np.asarray(self.data["t"])
        poses = np.asarray(self.data["sole_pose"])
        out: dict[int, np.ndarray] = {}
        if not len(t):
            return out
        side = [0 if s > 0 else 1 for s in self.footstep_sides]
        wait = float(self.info.get("double_support", 0.0)) + settle
        for j in (0, 1):
            if j < len(side) and np.all(np.isfinite(poses[0, side[j]])):
                out[j] = poses[0, side[j]].copy()
        for td in self.touchdowns:
            j = int(td[1])
            k = int(np.searchsorted(t, td[0] + wait))
            if k < len(t) and np.all(np.isfinite(poses[k, side[j]])):
                out[j] = poses[k, side[j]].copy()
        return dict(sorted(out.items()))

    def __getattr__(self, name: str) -> Any:
        d = object.__getattribute__(self, "data")
        if name in d:
            return d[name]
        raise AttributeError(name)


def contact_polygon_margins(
    cop, foot_forces, sole_poses, contact_planned, sole: SoleGeometry, *, load_threshold=5.0
) -> tuple[np.ndarray, np.ndarray]:
    """Where the measured CoP lies in the support polygons of the real feet, per sample.

    Parameters
    ----------
    cop : (K, 2) measured centre of pressure [m] (NaN when nothing touches)
    foot_forces : (K, 2) normal force on the left and right sole [N]
    sole_poses : (K, 2, 3) measured ``(x, y, yaw)`` of the left and right sole
    contact_planned : (K, 2) 1 where the plan has the sole in contact
    sole : SoleGeometry
    load_threshold : a sole carrying more than this is in contact [N]

    Returns
    -------
    edge_margin : (K,) distance of the CoP inside the hull of the soles carrying load
        (>= 0 by physics; near 0 the foot is about to roll over that edge)
    support_violation : (K,) signed distance of the CoP to the hull of the soles the *plan*
        has in contact, at their *measured* poses (> 0 outside): the support polygon of the
        gait where the robot really stands. It is positive only when the real contacts
        differ from the planned ones: a foot still loaded after its planned lift-off, or
        one landing before its planned touch-down.
    NaN where the CoP or the poses are not finite.
    """
    cop = np.asarray(cop, dtype=float)
    forces = np.asarray(foot_forces, dtype=float)
    poses = np.asarray(sole_poses, dtype=float)
    contact = np.asarray(contact_planned, dtype=float)
    K = len(cop)
    for name, arr, shape in (
        ("cop", cop, (K, 2)),
        ("foot_forces", forces, (K, 2)),
        ("sole_poses", poses, (K, 2, 3)),
        ("contact_planned", contact, (K, 2)),
    ):
        if arr.shape != shape:
            raise ProblemDefinitionError(f"{name} must have shape {shape} (got {arr.shape})")
    margin = np.full(K, np.nan)
    violation = np.full(K, np.nan)
    for k in range(K):
        if not np.all(np.isfinite(cop[k])) or not np.all(np.isfinite(poses[k])):
            continue
        corners = [_corners(poses[k, f], sole) for f in range(2)]
        loaded = [corners[f] for f in range(2) if forces[k, f] > load_threshold]
        if loaded:
            margin[k] = -float(polygon_violation(convex_hull(np.vstack(loaded)), cop[k][None])[0])
        planned = [corners[f] for f in range(2) if contact[k, f] > 0.5]
        if planned:
            violation[k] = float(
                polygon_violation(convex_hull(np.vstack(planned)), cop[k][None])[0]
            )
    return margin, violation


def _corners(pose: np.ndarray, sole: SoleGeometry) -> np.ndarray:
    x, y, yaw = (float(v) for v in pose)
    return sole_corners(x, y, yaw, sole)


# ============================================================================ per-tick log
def log_shapes(K: int, n_joints: int, nq: int) -> dict[str, tuple[int, ...]]:
    """Shape of every per-tick record of a walk of ``K`` ticks (see :class:`WalkLog`)."""
    n = n_joints
    return {
        "t": (K,),
        "com": (K, 3),
        "com_velocity": (K, 3),
        "com_model": (K, 2, 3),
        "zmp_model": (K, 2),
        "zmp_reference": (K, 2),
        "cop": (K, 2),
        "bounds": (K, 4),
        "cop_violation": (K,),
        "cop_edge_margin": (K,),
        "foot_forces": (K, 2),
        "base_height": (K,),
        "base_tilt": (K,),
        "q_target": (K, n),
        "q_measured": (K, n),
        "feet_command": (K, 2, 3),
        "next_step_length": (K,),
        "next_step_width": (K,),
        "dcm": (K, 2),
        "dcm_nominal": (K, 2),
        "q": (K, nq),
        "jerk": (K, 2),
        "double_support": (K,),
        "ankle_tilt": (K, 2, 2),
        "dcm_error": (K, 2),
        "base_pose": (K, 7),
        "projectile": (K, 3),
        "sole_pose": (K, 2, 3),
        "torque_ff": (K, n),
        "contact_planned": (K, 2),
        "sole_tilt": (K, 2),
        "support_violation": (K,),
        "sole_correction": (K, 2, 2),
        "est_com": (K, 3),
        "est_com_velocity": (K, 3),
        "est_cop": (K, 2),
        "est_com_kinematic": (K, 3),
        "est_external_force": (K, 2),
        "contact_detected": (K, 2),
        "zmp_desired": (K, 2),
        "force_share": (K, 2),
        "com_offset": (K, 2),
        "sole_height": (K, 2),
    }


def new_log(K: int, n_joints: int, nq: int) -> dict[str, np.ndarray]:
    """The per-tick records, NaN until written."""
    return {k: np.full(s, np.nan) for k, s in log_shapes(K, n_joints, nq).items()}


def write_tick(
    log: dict[str, np.ndarray],
    k: int,
    *,
    t: float,
    meas: Any,
    X: np.ndarray,
    zmp_model: np.ndarray,
    reference: np.ndarray,
    bounds: np.ndarray,
    jerk: np.ndarray,
    swinging: bool,
    cop_violation: float | None,
    sole_poses: list[tuple[np.ndarray, np.ndarray]] | None,
    contact_planned: np.ndarray,
    q_measured: np.ndarray,
    base_pose: tuple[np.ndarray, np.ndarray],
    projectile: np.ndarray | None,
    dcm: np.ndarray,
    dcm_nominal: np.ndarray,
    dcm_error: np.ndarray,
    next_step: tuple[float, float] | None,
) -> None:
    """Write the state at tick ``k`` (time ``t``): the measurement ``meas``, the model state
    ``X`` and its ZMP, the windows' first samples, the jerk, the CoP's distance to the
    planned polygon and the measured sole ``(position, rotation)`` (when the CoP is finite),
    the DCMs and the next step ``(length, width)``."""
    log["t"][k] = t
    log["com"][k] = meas.com
    log["com_velocity"][k] = meas.com_velocity
    log["com_model"][k] = X
    log["zmp_model"][k] = zmp_model
    log["zmp_reference"][k] = reference[0]
    log["bounds"][k] = bounds[0]
    log["cop"][k] = meas.cop
    log["jerk"][k] = jerk
    log["double_support"][k] = 0.0 if swinging else 1.0
    if cop_violation is not None:
        log["cop_violation"][k] = cop_violation
    for f, (p, R) in enumerate(sole_poses or ()):
        log["sole_pose"][k, f, :2] = p[:2]
        log["sole_pose"][k, f, 2] = math.atan2(R[1, 0], R[0, 0])
        log["sole_tilt"][k, f] = math.acos(min(1.0, max(-1.0, float(R[2, 2]))))
    log["contact_planned"][k] = contact_planned
    log["foot_forces"][k] = meas.foot_forces[:2]
    log["base_height"][k] = meas.base_height
    log["base_tilt"][k] = meas.base_tilt
    log["q_measured"][k] = q_measured
    log["base_pose"][k, :3] = base_pose[0]
    log["base_pose"][k, 3:] = base_pose[1]
    if projectile is not None:
        log["projectile"][k] = projectile
    log["dcm"][k] = dcm
    log["dcm_nominal"][k] = dcm_nominal
    log["dcm_error"][k] = dcm_error
    if next_step is not None:
        log["next_step_length"][k], log["next_step_width"][k] = next_step


def finish_log(
    log: dict[str, np.ndarray],
    ticks: int,
    *,
    plan: Any,
    footsteps_nominal: np.ndarray,
    touchdowns: list,
    fall_time: float | None,
    fall_reason: str,
    push: dict,
    hit: Any,
    timing: dict,
    counts: dict,
    joint_names: tuple[str, ...],
    info: dict,
) -> WalkLog:
    """The :class:`WalkLog` of the first ``ticks`` records (contact margins computed, the
    projectile's hit added to ``push``; ``timing`` [s] with the post-processing time, then
    ``counts``)."""
    import time

    t0 = time.perf_counter()
    data = {key: val[:ticks] for key, val in log.items()}
    margin, violation = contact_polygon_margins(
        data["cop"], data["foot_forces"], data["sole_pose"], data["contact_planned"], plan.sole
    )
    data["cop_edge_margin"][:] = margin
    data["support_violation"][:] = violation
    timing = {**timing, "postprocess": time.perf_counter() - t0, **counts}
    if hit is not None:
        push.update(
            {
                "hit_t": hit.t,
                "hit_speed": hit.speed,
                "hit_velocity": hit.velocity.tolist(),
                "hit_momentum": hit.momentum.tolist(),
                "hit_position": hit.position.tolist(),
            }
        )
    return WalkLog(
        data=data,
        footsteps=plan.footstep_array.copy(),
        footsteps_nominal=footsteps_nominal,
        footstep_sides=np.array([1.0 if f.side.value == "left" else -1.0 for f in plan.footsteps]),
        touchdowns=touchdowns,
        fallen=fall_time is not None,
        fall_time=fall_time,
        fall_reason=fall_reason,
        push=push,
        timing=timing,
        joint_names=joint_names,
        info=info,
    )


# ============================================================================ metrics
def walk_metrics(
    log: WalkLog,
    *,
    Ts: float,
    wall: float,
    spec: dict,
    fall_height: float,
    generator: Any = None,
    robot_model: Any = None,
) -> dict:
    """The numbers of the success criteria of a walk (see ``docs/walking_physics.md``).

    Parameters
    ----------
    log : WalkLog
    Ts : control period [s]
    wall : wall time of the run [s]
    spec : the walk spec as a dict (copied into the result)
    fall_height : fall height of the base [m] (reported)
    generator : the gait generator (its ``saturated`` / ``fallbacks`` counters, if any)
    robot_model : Pinocchio model for the whole-body ZMP of the commanded motion (None:
        no ``zmp_by_phase_mm``)
    """
    t = log.t
    if not len(t):
        raise ProblemDefinitionError(
            f"the walk has no samples: it fell at its first tick ({log.fall_reason})"
        )
    sim_time = float(len(t) * Ts)
    tp = log.push.get("hit_t", log.push.get("t"))
    trans = transient_mask(log, tp)
    out: dict = {
        "spec": spec,
        "fallen": bool(log.fallen),
        "fall_time": log.fall_time,
        "fall_reason": log.fall_reason,
        "simulated_s": sim_time,
        "wall_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "steps_walked": len(log.touchdowns),
        "pelvis_height_min": float(np.nanmin(log.base_height)) if len(t) else None,
        "fall_height": fall_height,
        "base_tilt_max_deg": float(np.degrees(np.nanmax(log.base_tilt))) if len(t) else None,
    }
    out.update(cop_metrics(log, trans))
    out.update(tracking_metrics(log))
    first_pushed = _first_step_after(log, tp)
    out.update(step_metrics(log, first_pushed))
    out.update(
        {
            "push": log.push,
            "timing_s": log.timing,
            "ms_per_tick": {
                k: 1e3 * v / max(1, log.timing["ticks"])
                for k, v in log.timing.items()
                if k not in ("ticks", "plan_evaluations")
            },
            "real_time_factor_loop": (sim_time / log.timing["loop"])
            if log.timing.get("loop")
            else None,
            "generator": log.info.get("generator"),
        }
    )
    out.update(measured_footstep_metrics(log))
    out.update(stabiliser_metrics(log))
    out.update(steering_metrics(log))
    out.update(log.info.get("stepping", {}))
    out["zmp_by_phase_mm"] = zmp_by_phase(log, robot_model, Ts) if robot_model is not None else {}
    for key in ("saturated", "fallbacks"):
        if hasattr(generator, key):
            out[f"generator_{key}"] = int(getattr(generator, key))
    if first_pushed is not None:
        out.update(recovery_metrics(log, first_pushed))
    out.update(estimation_metrics(log, Ts))
    return out


def estimation_metrics(log: WalkLog, Ts: float) -> dict:
    """Errors of the state estimate against the truth (horizontal COM position [mm] and
    velocity [mm/s], vertical COM [mm]) and the touch-down detection: latency from the
    physical touch-down (:func:`~.contact.true_touchdowns`) to the detected one [ms],
    the physical touch-downs missed, the detected events and pushes (empty without the
    estimator)."""
    from .contact import touchdown_latencies, true_touchdowns

    est = getattr(log, "est_com", None)
    if est is None or not np.isfinite(est).any():
        return {"estimator": False}
    ep = np.linalg.norm(est[:, :2] - log.com[:, :2], axis=1)
    ev = np.linalg.norm(log.est_com_velocity[:, :2] - log.com_velocity[:, :2], axis=1)
    ez = np.abs(est[:, 2] - log.com[:, 2])
    events = list(log.info.get("contact_events", []))
    detected = [(float(e[0]), int(e[1])) for e in events if e[2] == "touchdown"]
    lat = np.array(touchdown_latencies(true_touchdowns(log.t, log.foot_forces, Ts=Ts), detected))
    found = lat[np.isfinite(lat)]
    return {
        "estimator": True,
        "com_estimate_error_rms_mm": float(1e3 * np.sqrt(np.nanmean(ep**2))),
        "com_estimate_error_max_mm": float(1e3 * np.nanmax(ep)),
        "com_velocity_estimate_error_rms_mm_s": float(1e3 * np.sqrt(np.nanmean(ev**2))),
        "com_velocity_estimate_error_max_mm_s": float(1e3 * np.nanmax(ev)),
        "com_height_estimate_error_max_mm": float(1e3 * np.nanmax(ez)),
        "touchdown_latency_mean_ms": float(1e3 * found.mean()) if found.size else None,
        "touchdown_latency_max_ms": float(1e3 * found.max()) if found.size else None,
        "touchdowns_physical": int(lat.size),
        "touchdowns_missed": int(lat.size - found.size),
        "touchdown_events": [[float(e[0]), int(e[1])] for e in events if e[2] == "touchdown"],
        "liftoff_events": [[float(e[0]), int(e[1])] for e in events if e[2] == "liftoff"],
        "push_detections_s": [float(x) for x in log.info.get("push_detections", [])],
    }


def stabiliser_metrics(log: WalkLog) -> dict:
    """The stabiliser's tracking and corrections (empty without it): RMS of the measured
    CoP against its desired ZMP [mm] (x, y), the largest COM offset and sole height
    difference [mm] and sole rotation [deg]."""
    zd = np.asarray(getattr(log, "zmp_desired", np.empty((0, 2))))
    ok = np.all(np.isfinite(zd), axis=1) & np.all(np.isfinite(log.cop), axis=1)
    if not ok.any():
        return {}
    err = log.cop[ok] - zd[ok]
    com, height = log.com_offset[ok], log.sole_height[ok]
    return {
        "stabiliser_zmp_tracking_rms_mm": [float(v) for v in 1e3 * np.sqrt(np.mean(err**2, 0))],
        "stabiliser_com_offset_max_mm": float(1e3 * np.max(np.abs(com))),
        "stabiliser_sole_height_difference_max_mm": float(
            1e3 * np.max(np.abs(height[:, 0] - height[:, 1]))
        ),
        "stabiliser_sole_tilt_max_deg": float(np.degrees(np.nanmax(np.abs(log.ankle_tilt[ok])))),
    }


def stance_slip_mm(log: WalkLog, *, load: float = 20.0, settle: float = 0.03) -> float:
    """The largest horizontal slip of a stance foot [mm]: over each interval where a foot
    carries more than ``load`` [N], the largest distance of its measured sole from where
    it was ``settle`` [s] into the interval (0 without such an interval)."""
    t = np.asarray(log.t)
    poses = np.asarray(log.sole_pose)[:, :, :2]
    forces = np.asarray(log.foot_forces)
    if len(t) < 2:
        return 0.0
    n_settle = max(1, int(round(settle / max(float(t[1] - t[0]), 1e-9))))
    worst = 0.0
    for f in range(forces.shape[1]):
        loaded = np.nan_to_num(forces[:, f]) > load
        edges = np.flatnonzero(np.diff(np.concatenate([[0], loaded.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            seg = poses[a + n_settle : b, f]
            seg = seg[np.all(np.isfinite(seg), axis=1)]
            if len(seg) > 1:
                worst = max(worst, float(np.max(np.linalg.norm(seg - seg[0], axis=1))))
    return 1e3 * worst


def transient_mask(log: WalkLog, push_time: float | None) -> np.ndarray:
    """(K,) the 30 ms after each touch-down and planned contact change, and the 0.3 s after
    the push at ``push_time`` [s]."""
    t = log.t
    trans = np.zeros(len(t), dtype=bool)
    for td in log.touchdowns:
        trans |= (t >= td[0]) & (t < td[0] + 0.03)
    contact = np.asarray(log.contact_planned)
    if len(t) > 1:
        changed = np.flatnonzero(np.any(contact[1:] != contact[:-1], axis=1)) + 1
        for k in changed:
            trans |= (t >= t[k]) & (t < t[k] + 0.03)
    if push_time is not None:
        trans |= (t >= push_time) & (t < push_time + 0.3)
    return trans


def _max_mm(values: np.ndarray, mask: np.ndarray, fill: float) -> float:
    return float(1e3 * np.max(np.where(mask, values, fill)))


def cop_metrics(log: WalkLog, trans: np.ndarray) -> dict:
    """The CoP against the planned polygon (``cop_violation``), the support polygon at the
    measured poses (``support_violation``), its edge margin and the stance sole tilt."""
    viol = log.cop_violation
    ok = np.isfinite(viol)
    outside = ok & (viol > 0.0)
    ds = log.double_support > 0.5
    margin = log.cop_edge_margin
    sup = log.support_violation
    sup_ok = np.isfinite(sup)
    sup_out = sup_ok & (sup > 0.0)
    # tilt of the main stance sole (carrying more than half the load): a rolling foot
    forces = np.asarray(log.foot_forces)
    tilt = np.asarray(log.sole_tilt)
    total = forces.sum(axis=1)
    main = (forces > 0.5 * total[:, None]) & (total[:, None] > 5.0) & np.isfinite(tilt)
    tilts = tilt[main]
    ss_edge = (~ds) & np.isfinite(margin)
    return {
        "cop_samples": int(ok.sum()),
        "cop_outside_planned_polygon": int(outside.sum()),
        "cop_outside_planned_polygon_not_transient": int((outside & ~trans).sum()),
        "cop_outside_max_mm": float(1e3 * np.nanmax(viol)) if ok.any() else None,
        "cop_outside_max_not_transient_mm": _max_mm(viol, outside & ~trans, 0.0)
        if ok.any()
        else None,
        "cop_outside_support_polygon": int(sup_out.sum()),
        "cop_outside_support_polygon_not_transient": int((sup_out & ~trans).sum()),
        "cop_outside_support_polygon_max_mm": _max_mm(sup, sup_ok, -np.inf)
        if sup_ok.any()
        else None,
        "cop_outside_support_polygon_max_not_transient_mm": _max_mm(sup, sup_out & ~trans, 0.0)
        if sup_ok.any()
        else None,
        "cop_edge_margin_min_mm": float(1e3 * np.nanmin(margin))
        if np.isfinite(margin).any()
        else None,
        "single_support_samples": int(ss_edge.sum()),
        "single_support_cop_within_2mm_of_edge": int((margin[ss_edge] < 2e-3).sum()),
        "stance_sole_tilt_max_deg": float(np.degrees(tilts.max())) if tilts.size else None,
        "stance_sole_tilt_p99_deg": float(np.degrees(np.percentile(tilts, 99)))
        if tilts.size
        else None,
    }


def tracking_metrics(log: WalkLog) -> dict:
    """RMS of the CoP against the ZMP reference and of the COM against the model [mm], of
    the joints against their targets [deg] and their largest error."""
    return {
        "cop_tracking_rms_mm": [
            float(1e3 * np.sqrt(np.nanmean((log.cop[:, i] - log.zmp_reference[:, i]) ** 2)))
            for i in range(2)
        ],
        "com_tracking_rms_mm": [
            float(1e3 * np.sqrt(np.nanmean((log.com[:, i] - log.com_model[:, i, 0]) ** 2)))
            for i in range(2)
        ],
        "joint_tracking_rms_deg": float(
            np.degrees(np.sqrt(np.nanmean((log.q_target - log.q_measured) ** 2)))
        ),
        "joint_tracking_max_deg": float(
            np.degrees(np.nanmax(np.abs(log.q_target - log.q_measured)))
        ),
    }


def _first_step_after(log: WalkLog, push_time: float | None) -> int | None:
    if push_time is None:
        return None
    for td in log.touchdowns:
        if td[0] > push_time:
            return td[1]
    return None


def stance_frame_steps(footsteps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward and lateral distance (F - 1,) of each footstep ``(x, y, yaw)`` (F, 3) from the
    one before it, in the frame of that one (the stance foot) [m]."""
    fs = np.asarray(footsteps, dtype=float)
    d = np.diff(fs[:, :2], axis=0)
    c, s = np.cos(fs[:-1, 2]), np.sin(fs[:-1, 2])
    return c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]


def step_metrics(log: WalkLog, first_pushed: int | None) -> dict:
    """Planned step lengths and widths of the final and the nominal plan, in the stance
    foot's frame [m]."""
    lengths, lateral = stance_frame_steps(log.footsteps)
    nominal = stance_frame_steps(log.footsteps_nominal)[0]
    changes = lengths - nominal
    return {
        "step_lengths": lengths.tolist(),
        "step_lengths_nominal": nominal.tolist(),
        "step_length_change_max": float(np.max(np.abs(changes))) if len(changes) else 0.0,
        "first_step_after_push": first_pushed,
        "step_widths": np.abs(lateral).tolist(),
    }


def recovery_metrics(log: WalkLog, first_pushed: int) -> dict:
    """The step-length changes from the first step after the push on, and the steps until
    every later change is under 2 cm (None: never)."""
    changes = stance_frame_steps(log.footsteps)[0] - stance_frame_steps(log.footsteps_nominal)[0]
    after = np.arange(len(changes)) >= first_pushed - 1
    rec = None
    for i in range(first_pushed, len(changes)):
        if np.all(np.abs(changes[i:]) < 0.02):
            rec = i - first_pushed + 1
            break
    return {"step_length_changes_after_push": changes[after].tolist(), "steps_to_recover": rec}


def measured_footstep_metrics(log: WalkLog) -> dict:
    """Where the feet really landed (:meth:`WalkLog.measured_footsteps`), their error from
    the final plan [mm] and the measured step lengths [m]."""
    measured = log.measured_footsteps()
    fs = log.footsteps
    idx = list(measured)
    err = [(1e3 * (measured[j][:2] - fs[j, :2])).tolist() for j in idx]
    lengths = [
        float(measured[j][0] - measured[j - 1][0]) for j in idx if j >= 2 and j - 1 in measured
    ]
    return {
        "footsteps_measured": [[j, *measured[j].tolist()] for j in idx],
        "footstep_placement_error_mm": err,
        "footstep_placement_error_last_mm": err[-1] if err else None,
        "step_lengths_measured": lengths,
    }


def _heading_series(log: WalkLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, mid-point (n, 2) and unwrapped mean yaw (n,) of the measured soles, at the
    ticks where both are measured."""
    poses = np.asarray(log.data["sole_pose"])
    ok = np.all(np.isfinite(poses.reshape(len(poses), -1)), axis=1)
    p = poses[ok]
    yaw = np.arctan2(np.sin(p[:, :, 2]).sum(axis=1), np.cos(p[:, :, 2]).sum(axis=1))
    return np.asarray(log.t)[ok], p[:, :, :2].mean(axis=1), np.unwrap(yaw)


def steering_metrics(log: WalkLog) -> dict:
    """The final pose against the commanded one, the placement errors of the landed
    footsteps in the planned foot's frame and the turning rate achieved.

    The pose of the robot is the centre of its feet: the mid-point of the two measured
    soles and their mean yaw (unwrapped over the walk, so a full turn reads 360 deg); the
    commanded pose is the same of the last two footsteps of the nominal plan. The turning
    part runs from the lift-off of the first footstep that turns (a yaw unlike the foot's
    previous footstep) to the touch-down of the last one.
    """
    nom = np.asarray(log.footsteps_nominal)
    cmd_xy = 0.5 * (nom[-1, :2] + nom[-2, :2])
    cmd_heading = 0.5 * (nom[-1, 2] + nom[-2, 2])
    start_heading = 0.5 * (nom[0, 2] + nom[1, 2])
    t, mid, heading = _heading_series(log)
    out: dict = {
        "commanded_final_position_m": cmd_xy.tolist(),
        "commanded_final_heading_deg": float(np.degrees(cmd_heading)),
    }
    if len(t):
        # the measured heading, offset by whole turns to start at the plan's start heading
        heading = heading + 2 * np.pi * np.round((start_heading - heading[0]) / (2 * np.pi))
        out["final_position_m"] = mid[-1].tolist()
        out["final_heading_deg"] = float(np.degrees(heading[-1]))
        out["final_position_error_m"] = float(np.linalg.norm(mid[-1] - cmd_xy))
        out["final_heading_error_deg"] = float(np.degrees(heading[-1] - cmd_heading))
    out.update(_placement_errors(log))
    out.update(_turning_rate(log, t, heading, nom))
    return out


def _placement_errors(log: WalkLog) -> dict:
    """Forward, lateral [mm] and yaw [deg] error of each landed footstep against the final
    plan, in the planned foot's frame."""
    measured = log.measured_footsteps()
    fs = np.asarray(log.footsteps)
    rows = []
    for j, m in measured.items():
        if j < 2:
            continue
        d = m[:2] - fs[j, :2]
        c, s = math.cos(fs[j, 2]), math.sin(fs[j, 2])
        dyaw = (m[2] - fs[j, 2] + math.pi) % (2 * math.pi) - math.pi
        rows.append([j, 1e3 * (c * d[0] + s * d[1]), 1e3 * (-s * d[0] + c * d[1]), dyaw])
    arr = np.array(rows).reshape(-1, 4)
    worst = np.abs(arr[:, 1:]).max(axis=0) if len(arr) else [None] * 3
    return {
        "footstep_errors_robot_frame": [
            [int(r[0]), float(r[1]), float(r[2]), float(np.degrees(r[3]))] for r in arr
        ],
        "footstep_error_forward_max_mm": None if worst[0] is None else float(worst[0]),
        "footstep_error_lateral_max_mm": None if worst[1] is None else float(worst[1]),
        "footstep_error_yaw_max_deg": None if worst[2] is None else float(np.degrees(worst[2])),
    }


def _turning_rate(log: WalkLog, t: np.ndarray, heading: np.ndarray, nom: np.ndarray) -> dict:
    """Commanded and achieved turning rate over the turning part [deg/s] (None without
    turning or without measurements over it)."""
    swings = {int(j): (t0, t1) for j, t0, t1 in log.info.get("swing_times", [])}
    turning = [j for j in range(2, len(nom)) if abs(nom[j, 2] - nom[j - 2, 2]) > 1e-9]
    out: dict = {"turning_rate_commanded_deg_s": None, "turning_rate_deg_s": None}
    if not turning or turning[0] not in swings or turning[-1] not in swings:
        return out
    t0, t1 = swings[turning[0]][0], swings[turning[-1]][1]
    turn = 0.5 * (nom[turning[-1], 2] + nom[turning[-1] - 1, 2]) - 0.5 * (
        nom[turning[0] - 1, 2] + nom[turning[0] - 2, 2]
    )
    out["turning_rate_commanded_deg_s"] = float(np.degrees(turn) / (t1 - t0))
    out["turning_interval_s"] = [float(t0), float(t1)]
    if len(t) and t[0] <= t0 and t[-1] >= t1:
        h0, h1 = np.interp([t0, t1], t, heading)
        out["turning_rate_deg_s"] = float(np.degrees(h1 - h0) / (t1 - t0))
    return out


def zmp_by_phase(log: WalkLog, robot_model: Any, Ts: float) -> dict:
    """Where the CoP error comes from, per support phase: the whole-body ZMP of the
    commanded motion (IK configurations, :func:`robust_mpc.kinematics.multibody_zmp`)
    against the cart-table model's ZMP, and the measured CoP against both. Median of the
    absolute difference, mean and RMS per axis [mm], the 0.1 s at either end left out."""
    from ..kinematics import multibody_zmp

    q = np.asarray(log.data["q"])
    K = len(q)
    if K < 60:
        return {}
    mb = multibody_zmp(robot_model, q, Ts).zmp
    model_zmp = np.asarray(log.zmp_model)
    cop = np.asarray(log.cop)
    ds = np.asarray(log.double_support) > 0.5
    keep = np.zeros(K, dtype=bool)
    keep[20 : K - 20] = True
    out: dict = {}
    for name, diff in (
        ("multibody_commanded_minus_model", mb - model_zmp),
        ("cop_minus_model", cop - model_zmp),
        ("cop_minus_multibody_commanded", cop - mb),
    ):
        out[name] = {}
        for phase, mask in (("single_support", keep & ~ds), ("double_support", keep & ds)):
            d = diff[mask & np.all(np.isfinite(diff), axis=1)]
            if not len(d):
                continue
            out[name][phase] = {
                "median_abs": (1e3 * np.median(np.abs(d), axis=0)).tolist(),
                "mean": (1e3 * d.mean(axis=0)).tolist(),
                "rms": (1e3 * np.sqrt((d**2).mean(axis=0))).tolist(),
                "samples": int(len(d)),
            }
    return out
