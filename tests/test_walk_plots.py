"""The DCM figure of a walk: its traces are the walker's, the stance foot switches at the
touch-downs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _sensing import short_walk


def test_the_stance_foot_is_the_footstep_of_the_last_touch_down():
    from robust_mpc.viz.walk_plots import _stance_steps

    t = np.arange(0.0, 1.5, 0.25)
    footsteps = np.array(
        [[0.0, 0.1, 0.0], [0.0, -0.1, 0.0], [0.2, 0.1, 0.0], [0.4, -0.1, 0.0]], dtype=float
    )
    # unsorted, with the record's trailing (x, y)
    touchdowns = [(1.0, 3, 0.4, -0.1), (0.5, 2, 0.2, 0.1)]
    s = _stance_steps(t, touchdowns, footsteps)
    np.testing.assert_allclose(s[t < 0.5], [[0.0, 0.0]] * 2)
    np.testing.assert_allclose(s[(t >= 0.5) & (t < 1.0)], [[0.2, 0.1]] * 2)
    np.testing.assert_allclose(s[t >= 1.0], [[0.4, -0.1]] * 2)


@pytest.mark.physics
def test_the_dcm_traces_are_the_walkers_and_agree_on_an_undisturbed_walk():
    pytest.importorskip("mujoco")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robust_mpc.viz import walk_plots

    log, ctx = short_walk()
    d = walk_plots.dcm_traces(log)
    omega = math.sqrt(9.81 / ctx.generator.zc)
    X = log.com_model
    np.testing.assert_allclose(d["model"], X[:, :, 0] + X[:, :, 1] / omega, rtol=0, atol=1e-3)
    np.testing.assert_array_equal(d["measured"], log.dcm)
    # the stance foot after the last touch-down is that footstep of the plan
    t_last, j_last = log.touchdowns[-1][:2]
    np.testing.assert_allclose(d["stance"][-1], log.footsteps[j_last, :2])
    assert np.all(d["stance"][log.t < log.touchdowns[0][0], 0] == 0.0)
    # without a push the robot's DCM keeps to the generator's and leads its stance foot
    # like the nominal gait's (measured: RMS 11 and 13 mm forward, 5 mm sideways; the
    # largest gaps, 30 mm, follow the touch-downs)
    settled = log.t > 0.5
    gap = d["measured"][settled] - d["model"][settled]
    assert np.all(np.sqrt(np.mean(gap**2, axis=0)) < 0.02), gap
    assert np.abs(gap).max() < 0.05
    lead = (d["measured"] - d["stance"]) - (d["nominal"] - d["stance_nominal"])
    assert np.all(np.sqrt(np.mean(lead[settled] ** 2, axis=0)) < 0.02)
    fig = walk_plots.plot_dcm(log)
    assert len(fig.axes) == 4
    plt.close(fig)
