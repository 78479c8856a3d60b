"""robust_mpc.walking.zmp_mpc: models, DCM reference, preview roll-out, the two-axis loop."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import Epsac, MoveBlocking, ProblemDefinitionError
from robust_mpc.walking.gait import walking_plan
from robust_mpc.walking.preview import design_preview_controller, preview_jerk_sequence
from robust_mpc.walking.zmp_mpc import (
    PreviewFeedForward,
    ZmpEpsac,
    cart_table_model,
    dcm_reference,
    simulate_walking,
    walking_metrics,
)

TS = 0.005


def test_model_outputs_zmp_and_dcm():
    m = cart_table_model(0.41, TS, dcm_output=True)
    x = np.array([0.1, 0.2, 0.3])
    w = np.sqrt(9.81 / 0.41)
    assert np.allclose(m.output(x), [0.1 - 0.41 / 9.81 * 0.3, 0.1 + 0.2 / w])
    assert np.allclose(m.B.ravel(), [TS**3 / 6, TS**2 / 2, TS])


def test_dcm_reference_is_the_bounded_solution():
    # xi' = omega (xi - p) holds along the reference (finite differences), and xi = p at rest
    t = np.arange(0, 3, TS)
    p = np.where(t < 1.0, 0.0, np.minimum((t - 1.0) / 0.2, 1.0)) * 0.1
    xi = dcm_reference(p, TS, zc=0.41)
    w = np.sqrt(9.81 / 0.41)
    d = np.diff(xi) / TS
    mid = 0.5 * (xi[1:] + xi[:-1]) - 0.5 * (p[1:] + p[:-1])
    assert np.max(np.abs(d - w * mid)) < 1e-3 * np.max(np.abs(d))
    assert xi[-1] == pytest.approx(0.1) and 0.0 < xi[0] < 1e-3
    with pytest.raises(ProblemDefinitionError, match="zmp_reference must have shape"):
        dcm_reference(np.zeros((2, 2, 2)), TS, zc=0.41)


def test_preview_feedforward_equals_the_rollout():
    gains = design_preview_controller(0.41, TS)
    ff = PreviewFeedForward(gains, 50)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(2, 3)) * 0.01
    ref = rng.normal(size=(ff.n_reference, 2)) * 0.05
    esum, off = rng.normal(size=2), rng.normal(size=2)
    want = preview_jerk_sequence(gains, X, ref, n_samples=50, error_integral=esum, offset=off)
    assert np.allclose(
        ff.sequence(X, ref, error_integral=esum, offset=off), want, rtol=1e-9, atol=1e-9
    )


def test_unconstrained_first_is_the_same_qp_solution():
    plan = walking_plan(2, step_width=0.145)
    tr = plan.sample(TS)
    m = cart_table_model(0.41, TS)
    kw = dict(
        parameterization=MoveBlocking.spread(10, 200, growth=1.7),
        structure="realigned",
        y_min=-np.inf,
        y_max=np.inf,
    )
    runs = []
    for uf in (False, True):
        z = ZmpEpsac(
            [Epsac(m, 200, unconstrained_first=uf, **kw) for _ in range(2)],
            zc=0.41,
            zmp_bounds="support",
        )
        runs.append(simulate_walking(z, tr, plant_zc=0.41, n_samples=150))
    assert np.allclose(runs[0].jerk, runs[1].jerk, atol=1e-6 * np.abs(runs[0].jerk).max())
    assert "optimal" in runs[1].status_counts


def test_zmp_epsac_validation():
    m1 = cart_table_model(0.41, TS)
    c = [Epsac(m1, 50, Nu=3, structure="realigned") for _ in range(2)]
    with pytest.raises(ProblemDefinitionError, match="two Epsac controllers"):
        ZmpEpsac(c[:1], zc=0.41)
    with pytest.raises(ProblemDefinitionError, match="base must be one of"):
        ZmpEpsac(c, zc=0.41, base="held")
    with pytest.raises(ProblemDefinitionError, match="saturation must be one of"):
        ZmpEpsac(c, zc=0.41, saturation="eq15")
    with pytest.raises(ProblemDefinitionError, match="terminal='dcm' needs"):
        ZmpEpsac(c, zc=0.41, terminal="dcm")
    with pytest.raises(ProblemDefinitionError, match="output bounds declared"):
        ZmpEpsac(c, zc=0.41, zmp_bounds="support")
    with pytest.raises(ProblemDefinitionError, match="base='preview' needs"):
        ZmpEpsac(c, zc=0.41, base="preview")
    with pytest.raises(ProblemDefinitionError, match="bound_rows must be <= N2"):
        ZmpEpsac(c, zc=0.41, bound_rows=51)
    with pytest.raises(ProblemDefinitionError, match="must share N2"):
        ZmpEpsac([c[0], Epsac(m1, 40, Nu=3, structure="realigned")], zc=0.41)
    z = ZmpEpsac(c, zc=0.41)
    tr = walking_plan(1).sample(0.01)
    with pytest.raises(ProblemDefinitionError, match="trajectory.Ts must equal"):
        simulate_walking(z, tr, plant_zc=0.38)


def test_eq16_saturation_keeps_the_next_acceleration_in_bounds():
    plan = walking_plan(2, step_width=0.145)
    tr = plan.sample(TS)
    m = cart_table_model(0.41, TS)
    z = ZmpEpsac(
        [Epsac(m, 400, Nu=10, structure="realigned") for _ in range(2)], zc=0.41, saturation="eq16"
    )
    r = simulate_walking(z, tr, plant_zc=0.41, n_samples=300)
    g, zc = 9.81, 0.41
    X, b = r.state, r.zmp_bounds
    n = len(r.t) - 1
    acc_next = X[1:, :, 2]
    for a in range(2):
        lo = (X[:n, a, 0] - b[1 : n + 1, 2 * a + 1]) * g / zc
        hi = (X[:n, a, 0] - b[1 : n + 1, 2 * a]) * g / zc
        assert np.all(acc_next[:, a] >= lo - 1e-9) and np.all(acc_next[:, a] <= hi + 1e-9)
    assert r.saturated.any()
    m_ = walking_metrics(r, plan)
    assert m_["saturated_samples"] > 0 and m_["samples"] == len(r.t)


def test_simulate_walking_pushes_and_measurement_noise():
    """A velocity kick shows in the plant state at its sample and changes the run; noise
    reaches only what the controller sees (the plant starts identical, the jerks differ) and
    is reproducible with a seeded generator; bad inputs are named."""
    tr = walking_plan(2, step_width=0.145).sample(TS)
    m = cart_table_model(0.41, TS)

    def run(**kw):
        z = ZmpEpsac([Epsac(m, 100, Nu=3, structure="realigned") for _ in range(2)], zc=0.41)
        return simulate_walking(z, tr, plant_zc=0.41, n_samples=120, **kw)

    base = run()
    kicked = run(velocity_kicks={50: [0.1, -0.05]})
    np.testing.assert_allclose(kicked.state[:50], base.state[:50])
    np.testing.assert_allclose(
        kicked.state[50, :, 1] - base.state[50, :, 1], [0.1, -0.05], atol=1e-12
    )
    assert np.abs(kicked.jerk[50:] - base.jerk[50:]).max() > 1e-3
    noisy = run(measurement_noise=0.002, rng=np.random.default_rng(3))
    again = run(measurement_noise=0.002, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(noisy.jerk, again.jerk)
    np.testing.assert_allclose(noisy.state[0], base.state[0])
    assert np.abs(noisy.jerk - base.jerk).max() > 1e-3
    with pytest.raises(ProblemDefinitionError, match="measurement_noise"):
        run(measurement_noise=-1.0)
    with pytest.raises(ProblemDefinitionError, match="velocity_kicks"):
        run(velocity_kicks={10: [0.1, np.nan]})
