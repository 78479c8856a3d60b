"""IK figures: joint trajectories against limits, IK errors."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc.kinematics import WholeBodyIK
from robust_mpc.robots import load
from robust_mpc.robots.coman.demo import demo_walk
from robust_mpc.viz.kinematics_plots import plot_ik_errors, plot_joint_trajectories


@pytest.fixture(scope="module")
def traj():
    r = load("coman")
    walk = demo_walk(r, steps=2, dt=0.02)
    ik = WholeBodyIK(
        r.model,
        left_sole=r.left_sole,
        right_sole=r.right_sole,
        torso=r.torso,
        q_nominal=r.q_nominal,
    )
    return ik.track(walk.times, walk.com, walk.left, walk.right)


def test_joint_trajectory_figure_shows_each_joint_and_its_limits(traj, artifacts_dir):
    fig = plot_joint_trajectories(traj)
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == len(traj.bounded_joints) == 23
    knee = next(a for a in axes if a.get_title() == "LKneeSag")
    k = traj.bounded_joints.index("LKneeSag")
    line = knee.get_lines()[0]
    assert np.asarray(line.get_ydata()) == pytest.approx(np.degrees(traj.q[:, traj.q_index[k]]))
    limits = sorted(a.get_ydata()[0] for a in knee.get_lines()[1:3])
    assert limits == pytest.approx(np.degrees([traj.lower[k], traj.upper[k]]))
    fig.savefig(artifacts_dir / "ik_joints.png", dpi=70)


def test_ik_error_figure_plots_the_reported_errors(traj, artifacts_dir):
    fig = plot_ik_errors(traj)
    com_line = fig.axes[0].get_lines()[0]
    assert np.asarray(com_line.get_ydata()) == pytest.approx(
        np.maximum(traj.com_error * 1e3, 1e-12)
    )
    assert "worst COM" in fig.axes[0].get_title()
    fig.savefig(artifacts_dir / "ik_errors.png", dpi=70)
