"""robust_mpc.problems.cart_table: parameters, configurations, constraints kept, robustness."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import ProblemDefinitionError
from robust_mpc.problems import cart_table as ct

N = 400  # 2 s of walking: the start, the first steps


def test_params_are_the_papers():
    p = ct.PARAMS
    assert (p.model_zc, p.plant_zc, p.Ts, p.N2, p.Nu, p.step_length, p.step_cycle) == (
        0.41,
        0.38,
        0.005,
        400,
        10,
        0.25,
        0.6,
    )
    assert p.soft_bound == 0.03 and p.step_width == 0.145
    with pytest.raises(ProblemDefinitionError, match="model_zc must be > 0"):
        ct.CartTableParams(model_zc=0.0)
    with pytest.raises(ProblemDefinitionError, match="1 <= Nu <= N2"):
        ct.CartTableParams(Nu=401)
    with pytest.raises(ProblemDefinitionError, match="plant must be 'nominal' or 'mismatch'"):
        ct.plant_zc("heavy")
    with pytest.raises(ProblemDefinitionError, match="unknown configuration"):
        ct.configuration("paper/nothing")
    with pytest.raises(ProblemDefinitionError, match="needs parameterization='epsac'"):
        ct.Configuration("x", kind="robust-epsac", parameterization="blocking")
    with pytest.raises(ProblemDefinitionError, match="parameterization must be"):
        ct.Configuration("x", parameterization="pulses")
    with pytest.raises(ProblemDefinitionError, match="kind must be"):
        ct.Configuration("x", kind="lqr")


def test_paper_configuration_is_as_published():
    c = ct.build_controller(ct.configuration("paper/epsac/unconstrained"))
    e = c.controllers[0]
    assert (
        c.base == "hold"
        and c.saturation == "none"
        and c.zmp_bounds == "none"
        and c.terminal == "none"
    )
    assert e.Nu == 10 and e.N2 == 400 and float(e.alpha[0]) == 0.0 and e.input_weight == 0.0
    assert type(e.parameterization).__name__ == "EpsacMoves"
    names = [cfg.name for cfg in ct.CONFIGURATIONS]
    assert len(names) == len(set(names))


@pytest.mark.parametrize(
    "name",
    [
        "paper/epsac/constrained",
        "combo/feedforward+bounds+eq16",
        "combo/blocking+bounds-0.5s+eq16",
        "add/support-bounds",
    ],
)
def test_constraints_hold_or_report_their_slack(name):
    cfg = ct.configuration(name)
    res, m, ctrl = ct.run_configuration(cfg, "nominal", n_samples=N)
    p = ct.PARAMS
    if cfg.saturation == "eq16":  # the hard per-sample constraint holds at every sample
        X, b = res.state, res.zmp_bounds
        n = len(res.t) - 1
        for a in range(2):
            lo = (X[:n, a, 0] - b[1 : n + 1, 2 * a + 1]) * p.g / p.model_zc
            hi = (X[:n, a, 0] - b[1 : n + 1, 2 * a]) * p.g / p.model_zc
            assert np.all(X[1 : n + 1, a, 2] >= lo - 1e-9) and np.all(
                X[1 : n + 1, a, 2] <= hi + 1e-9
            )
    if cfg.zmp_bounds != "none":  # soft rows: the slack is reported, >= 0, zero on feasible steps
        assert res.slack.shape == (len(res.t), 2) and np.all(res.slack >= 0)
        if name == "add/support-bounds":
            assert m["slack_max_m"] > 1e-4  # the paper's moves cannot keep the predicted ZMP inside
        else:
            assert m["slack_max_m"] < 1e-6
    assert m["fallback_steps"] == 0


@pytest.mark.parametrize(
    "name",
    [
        "combo/feedforward+bounds+eq16",
        "combo/robust/feedforward+bounds+eq16",
        "combo/blocking+bounds-0.5s+eq16",
    ],
)
def test_robust_configurations_hold_the_mismatched_plant(name):
    res, m, _ = ct.run_configuration(ct.configuration(name), "mismatch", n_samples=N)
    assert not m["diverged"] and m["completed"]
    assert m["support_violation_max_m"] == 0.0
    assert m["zmp_max_error_m"] < 0.03


def test_preview_baseline_tracks():
    _, m = ct.run_preview("nominal", n_samples=N)
    assert (
        m["zmp_rms_m"] < 0.005 and m["support_violation_max_m"] == 0.0 and m["step_median_ms"] < 1.0
    )
