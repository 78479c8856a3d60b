"""Figures of a physics walk (:class:`~robust_mpc.locomotion.recorder.WalkLog`).

``fig13`` (paper Fig. 13: step length over time, COM and ZMP, the push marked),
``plot_com_zmp_footsteps`` (top view and x/y time plots), ``plot_joint_tracking`` and
``plot_estimate`` (the state estimate against the truth, the contacts detected) and
``plot_dcm`` (the measured, generator and nominal DCMs against the stance foot: why a
pushed walk recovers or falls).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "dcm_traces",
    "fig13",
    "has_estimate",
    "plot_com_zmp_footsteps",
    "plot_dcm",
    "plot_estimate",
    "plot_joint_tracking",
]


def _push_time(log) -> float | None:
    p = log.push or {}
    return p.get("hit_t", p.get("t"))


def _mark_push(ax, log) -> None:
    tp = _push_time(log)
    if tp is not None:
        ax.axvline(tp, color="red", ls="--", lw=1.2, label="push")


def fig13(log, *, title: str = ""):
    """Step length over time, COM and ZMP (x and y) with the push marked."""
    import matplotlib.pyplot as plt

    t = log.t
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax = axes[0]
    ax.plot(t, log.next_step_length, color="C0", label="planned length of the next step")
    td = log.touchdowns
    if td:
        fs = log.footsteps
        tt = [d[0] for d in td]
        lengths = [fs[d[1], 0] - fs[d[1] - 1, 0] for d in td]
        ax.plot(tt, lengths, "o", color="C3", label="realised step (touch-down)")
    nominal = np.diff(log.footsteps_nominal[:, 0])
    if len(nominal) > 2:
        ax.axhline(float(np.median(nominal[1:-1])), color="gray", ls=":", label="nominal")
    _mark_push(ax, log)
    ax.set_ylabel("step length [m]")
    ax.legend(loc="lower left", fontsize=8)
    for i, name in enumerate(("x", "y")):
        ax = axes[i + 1]
        ax.plot(t, log.zmp_reference[:, i], color="k", lw=1, label="ZMP reference")
        ax.plot(t, log.cop[:, i], color="C1", lw=0.8, alpha=0.8, label="measured ZMP (CoP)")
        ax.plot(t, log.com[:, i], color="C2", lw=1.5, label="measured COM")
        ax.plot(t, log.com_model[:, i, 0], color="C4", lw=1, ls="--", label="generator COM")
        ax.fill_between(
            t,
            log.bounds[:, 2 * i],
            log.bounds[:, 2 * i + 1],
            color="C0",
            alpha=0.12,
            label="ZMP bounds",
        )
        _mark_push(ax, log)
        ax.set_ylabel(f"{name} [m]")
        ax.legend(loc="upper left", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    if log.fallen:
        for ax in axes:
            ax.axvline(log.fall_time, color="k", lw=2)
    fig.suptitle(
        title or f"COMAN in MuJoCo: {log.info.get('generator')}" + (" (FELL)" if log.fallen else "")
    )
    fig.tight_layout()
    return fig


def _stance_steps(t: np.ndarray, touchdowns, footsteps: np.ndarray) -> np.ndarray:
    """(N, 2) position of the last footstep touched down at or before each ``t``:
    ``touchdowns`` are ``(t, j, ...)``, the time and the index ``j`` in ``footsteps``
    (n, 3); before the first touch-down, the middle of the two initial footsteps."""
    out = np.empty((len(t), 2))
    out[:] = 0.5 * (footsteps[0, :2] + footsteps[1, :2])
    for t_td, j, *_ in sorted(touchdowns, key=lambda d: d[0]):
        out[t >= t_td] = footsteps[int(j), :2]
    return out


def dcm_traces(log) -> dict[str, np.ndarray]:
    """The DCMs of a walk (each (N, 2) [m], world x and y): ``measured`` (of the state the
    walker measured, the estimate with sensing), ``model`` (the gait generator's own
    state, ``x + xdot / omega`` with ``omega = sqrt(g / zc)``), ``nominal`` (the nominal
    gait's), and the stance foot each stands on: ``stance`` (the plan as adapted, the
    footstep of the last touch-down) and ``stance_nominal`` (the nominal plan's, on its
    own clock)."""
    from ..walking.cart_table import GRAVITY

    omega = float(np.sqrt(GRAVITY / float(log.info["zc"])))
    X = log.com_model
    return {
        "t": log.t,
        "measured": log.dcm,
        "model": X[:, :, 0] + X[:, :, 1] / omega,
        "nominal": log.dcm_nominal,
        "stance": _stance_steps(log.t, log.touchdowns, log.footsteps),
        "stance_nominal": _stance_steps(
            log.t,
            [(t1, j) for j, _t0, t1 in log.info.get("swing_times", [])],
            log.footsteps_nominal,
        ),
    }


def plot_dcm(log):
    """The measured, generator and nominal DCMs (x and y) with the stance foot, and each
    DCM ahead of its stance foot: a walk stays up while the measured DCM keeps the
    nominal's lead over the stance foot; the generator's DCM shows whether the commanded
    motion follows the robot or runs away from it."""
    import matplotlib.pyplot as plt

    d = dcm_traces(log)
    t = d["t"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for i, name in enumerate(("x", "y")):
        ax = axes[0, i]
        ax.plot(t, d["stance"][:, i], color="gray", lw=3, alpha=0.5, label="stance foot (plan)")
        ax.plot(t, d["nominal"][:, i], color="k", lw=0.8, ls=":", label="nominal DCM")
        ax.plot(t, d["model"][:, i], color="C4", lw=1.0, ls="--", label="generator DCM")
        ax.plot(t, d["measured"][:, i], color="C2", lw=1.2, label="measured DCM")
        ax.set_ylabel(f"DCM {name} [m]")
        ax = axes[1, i]
        lead = d["nominal"][:, i] - d["stance_nominal"][:, i]
        ax.plot(t, 1e3 * lead, color="k", lw=0.8, ls=":", label="nominal")
        ax.plot(
            t,
            1e3 * (d["model"][:, i] - d["stance"][:, i]),
            color="C4",
            lw=1.0,
            ls="--",
            label="generator",
        )
        ax.plot(
            t, 1e3 * (d["measured"][:, i] - d["stance"][:, i]), color="C2", lw=1.2, label="measured"
        )
        ax.axhline(0.0, color="gray", lw=0.6)
        ax.set_ylabel(f"DCM - stance foot, {name} [mm]")
        ax.set_xlabel("t [s]")
        for a in axes[:, i]:
            _mark_push(a, log)
            if log.fallen:
                a.axvline(log.fall_time, color="k", lw=2)
            a.legend(fontsize=7, loc="upper left")
    fig.suptitle("DCM: measured, generator and nominal" + (" (FELL)" if log.fallen else ""))
    fig.tight_layout()
    return fig


def plot_com_zmp_footsteps(log, *, sole=(0.20, 0.10, 0.07)):
    """Top view (footsteps nominal and realised, COM and CoP paths) and time plots."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    from matplotlib.transforms import ScaledTranslation

    length, width, heel = sole
    # the top view at equal scale: its panel as tall as the walk's extent asks (a straight
    # walk is long and narrow), between 1.2 and 5 inches
    pts = np.vstack([log.footsteps[:, :2], log.footsteps_nominal[:, :2]])
    span = np.ptp(pts, axis=0) + np.array([length, width]) + 0.1
    top = float(np.clip(9.5 * span[1] / span[0], 1.2, 5.0))
    fig, axes = plt.subplots(
        2, 1, figsize=(11, top + 4.0), gridspec_kw={"height_ratios": [top + 1.0, 3.0]}
    )
    ax = axes[0]
    styles: tuple[tuple[Any, dict[str, Any]], ...] = (
        (log.footsteps_nominal, {"fill": False, "ec": "gray", "ls": ":"}),
        (log.footsteps, {"fill": True, "alpha": 0.25}),
    )
    for fs, style in styles:
        for (x, y, _yaw), side in zip(fs, log.footstep_sides, strict=False):
            color = "C0" if side > 0 else "C3"
            kw = dict(style)
            if kw.get("fill"):
                kw["fc"] = color
                kw["ec"] = color
            ax.add_patch(Rectangle((x - heel, y - width / 2), length, width, **kw))
    if hasattr(log, "measured_footsteps") and "sole_pose" in log.data:
        first = True
        for _j, (x, y, yaw) in log.measured_footsteps().items():
            c, s = np.cos(yaw), np.sin(yaw)
            corner = (x - heel * c + width / 2 * s, y - heel * s - width / 2 * c)
            ax.add_patch(
                Rectangle(
                    corner,
                    length,
                    width,
                    angle=np.degrees(yaw),
                    fill=False,
                    ec="k",
                    lw=0.7,
                    label="measured sole" if first else None,
                )
            )
            first = False
    ax.plot(log.com[:, 0], log.com[:, 1], color="C2", label="COM (measured)")
    ax.plot(log.cop[:, 0], log.cop[:, 1], color="C1", lw=0.6, alpha=0.7, label="CoP (measured)")
    ax.plot(
        log.zmp_reference[:, 0], log.zmp_reference[:, 1], color="k", lw=0.8, label="ZMP reference"
    )
    tp = _push_time(log)
    if tp is not None:
        k = int(np.searchsorted(log.t, tp))
        if k < len(log.t):
            ax.plot(log.com[k, 0], log.com[k, 1], "r*", ms=14, label="push")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    # below the panel and its x label (0.4 inch down, whatever the panel's height), where
    # it hides no footstep
    below = ax.transAxes + ScaledTranslation(0.0, -0.4, fig.dpi_scale_trans)
    ax.legend(
        fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=below, ncol=5
    )
    ax.set_title(
        "footsteps (dotted: nominal; filled: plan as adapted, blue left, red right; "
        "black: measured)"
    )
    ax = axes[1]
    ax.plot(
        log.t,
        1e3 * log.cop_violation,
        color="C1",
        lw=0.8,
        label="CoP outside the plan's support polygon, plan's world poses [mm] (<0 inside)",
    )
    if "support_violation" in log.data:
        ax.plot(
            log.t,
            1e3 * log.support_violation,
            color="C3",
            lw=0.8,
            label="CoP outside the planned contacts' soles at their measured poses [mm]",
        )
    ax.plot(
        log.t,
        1e3 * log.cop_edge_margin,
        color="C0",
        lw=0.8,
        label="CoP margin inside the soles in contact [mm]",
    )
    ax.axhline(0, color="k", lw=0.8)
    _mark_push(ax, log)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[mm]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_joint_tracking(log, *, joints: tuple[str, ...] | None = None):
    """Servo targets (IK) against the measured joint angles, and the tracking error."""
    import matplotlib.pyplot as plt

    names = list(log.joint_names)
    if joints is None:
        joints = tuple(
            n
            for n in names
            if n.startswith(("R", "L")) and any(k in n for k in ("Hip", "Knee", "Ank"))
        )[:12]
    idx = [names.index(j) for j in joints]
    n = len(idx)
    cols = 3
    rows = int(np.ceil(n / cols)) + 1
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.0 * rows), sharex=True)
    axes = np.atleast_2d(axes)
    for a, i in enumerate(idx):
        ax = axes[a // cols, a % cols]
        ax.plot(log.t, np.degrees(log.q_target[:, i]), color="k", lw=0.8, label="target")
        ax.plot(log.t, np.degrees(log.q_measured[:, i]), color="C1", lw=0.8, label="measured")
        ax.set_title(names[i], fontsize=8)
        ax.tick_params(labelsize=7)
    err = np.degrees(np.abs(log.q_target - log.q_measured))
    ax = axes[-1, 0]
    ax.plot(log.t, err.max(axis=1), lw=0.8, label="max over joints")
    ax.plot(log.t, np.sqrt((err**2).mean(axis=1)), lw=0.8, label="RMS over joints")
    ax.set_ylabel("error [deg]")
    ax.legend(fontsize=7)
    for a in range(n, (rows - 1) * cols):
        axes[a // cols, a % cols].axis("off")
    for a in range(1, cols):
        axes[-1, a].axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("joint servos: IK targets vs MuJoCo")
    fig.tight_layout()
    return fig


def has_estimate(log) -> bool:
    """The walk ran with the state estimator (its COM estimate is in the log)."""
    est = getattr(log, "est_com", None)
    return est is not None and bool(np.isfinite(est).any())


def plot_estimate(log):
    """COM position and velocity (x, y) estimated against the truth, the estimation
    errors, the contacts detected from the F/T sensors against the true contacts, and the
    external force of the momentum balance with the detected pushes."""
    import matplotlib.pyplot as plt

    t = log.t
    fig, axes = plt.subplots(5, 2, figsize=(11, 12), sharex=True)
    for i, name in enumerate(("x", "y")):
        ax = axes[0, i]
        ax.plot(t, log.com[:, i], color="k", lw=1.2, label="truth")
        ax.plot(t, log.est_com[:, i], color="C0", lw=0.9, ls="--", label="estimate")
        ax.set_ylabel(f"COM {name} [m]")
        ax = axes[1, i]
        ax.plot(t, log.com_velocity[:, i], color="k", lw=1.0, label="truth")
        ax.plot(t, log.est_com_velocity[:, i], color="C0", lw=0.8, label="estimate")
        ax.set_ylabel(f"COM velocity {name} [m/s]")
        ax = axes[2, i]
        ax.plot(t, 1e3 * (log.est_com[:, i] - log.com[:, i]), color="C3", lw=0.9, label="position")
        ax.set_ylabel(f"position error {name} [mm]")
        ax2 = ax.twinx()
        ev = 1e3 * (log.est_com_velocity[:, i] - log.com_velocity[:, i])
        ax2.plot(t, ev, color="C1", lw=0.5, alpha=0.6)
        ax2.set_ylabel("velocity error [mm/s]", color="C1")
        ax = axes[3, i]
        true = np.nan_to_num(log.foot_forces[:, i]) > 0.0
        ax.step(t, true, where="post", color="gray", lw=4, alpha=0.4, label="true")
        ax.step(t, log.contact_detected[:, i], where="post", color="C2", lw=1.0, label="detected")
        ax.set_ylabel(f"{('left', 'right')[i]} foot contact")
        ax = axes[4, i]
        ax.plot(t, log.est_external_force[:, i], color="C4", lw=0.7)
        for j, tp in enumerate(log.info.get("push_detections", [])):
            ax.axvline(tp, color="C3", ls=":", lw=1.0, label="push detected" if j == 0 else None)
        ax.set_ylabel(f"external force {name} [N]")
        ax.set_xlabel("t [s]")
        for a in axes[:, i]:
            _mark_push(a, log)
    axes[0, 0].legend(loc="upper left", fontsize=8)
    axes[3, 0].legend(loc="upper right", fontsize=8)
    if log.info.get("push_detections"):
        axes[4, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle("State estimate against the simulator's truth")
    fig.tight_layout()
    return fig
