"""Matplotlib figures of the whole-body IK: joint trajectories against limits, IK errors."""

from __future__ import annotations

import math

import numpy as np

from ..kinematics.ik import IKTrajectory

__all__ = ["plot_joint_trajectories", "plot_ik_errors"]


def plot_joint_trajectories(
    traj: IKTrajectory,
    *,
    joints: tuple[str, ...] | None = None,
    ncols: int = 4,
    degrees: bool = True,
):
    """One panel per bounded joint: angle over time with its limits (dashed).

    Parameters
    ----------
    traj : IKTrajectory
    joints : tuple of str, optional
        joints to show (default: all bounded joints).
    ncols : int
        panels per row.
    degrees : bool
        plot in degrees (else radians).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    names = list(traj.bounded_joints if joints is None else joints)
    col = {n: k for k, n in enumerate(traj.bounded_joints)}
    nrows = max(1, math.ceil(len(names) / ncols))
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(3.2 * ncols, 2.0 * nrows), sharex=True, squeeze=False
    )
    k_unit = 180.0 / np.pi if degrees else 1.0
    unit = "deg" if degrees else "rad"
    for ax, name in zip(axes.flat, names, strict=False):
        k = col[name]
        q = traj.q[:, traj.q_index[k]] * k_unit
        ax.plot(traj.times, q, lw=1.2)
        for lim in (traj.lower[k], traj.upper[k]):
            ax.axhline(lim * k_unit, color="tab:red", ls="--", lw=0.8)
        hit = traj.at_limit[:, k]
        if hit.any():
            ax.plot(traj.times[hit], q[hit], "r.", ms=3)
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(f"joint trajectories [{unit}] and limits (dashed)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_ik_errors(traj: IKTrajectory):
    """IK errors per tick (log scale) and the time per tick.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    floor = 1e-12
    for label, e in (
        ("COM", traj.com_error),
        ("left sole", traj.left_error),
        ("right sole", traj.right_error),
    ):
        ax1.semilogy(traj.times, np.maximum(e * 1e3, floor), label=label, lw=1)
    ax1.set_ylabel("position error [mm]")
    ax1.legend(fontsize=8)
    for label, e in (
        ("left sole", traj.left_rotation_error),
        ("right sole", traj.right_rotation_error),
        ("torso", traj.torso_error),
    ):
        ax2.semilogy(traj.times, np.maximum(e, floor), label=label, lw=1)
    ax2.set_ylabel("orientation error [rad]")
    ax2.legend(fontsize=8)
    ax3.plot(traj.times, traj.seconds * 1e3, lw=1, label="time per tick")
    ax3.set_ylabel("[ms]")
    ax3b = ax3.twinx()
    ax3b.step(traj.times, traj.iterations, where="mid", color="tab:gray", lw=0.8)
    ax3b.set_ylabel("iterations", color="tab:gray")
    ax3.set_xlabel("time [s]")
    ax1.set_title(
        f"worst COM {1e3 * traj.worst_com_error:.2e} mm, worst foot "
        f"{1e3 * traj.worst_foot_error:.2e} mm, {1e3 * traj.mean_tick_seconds:.2f} ms/tick",
        fontsize=9,
    )
    fig.tight_layout()
    return fig
