"""robust_mpc.walking.loop: the one cart-table closed loop and its metrics, on the library's
plans, a user's own footstep list and a user's own ZMP reference arrays."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import ProblemDefinitionError
from robust_mpc.walking import (
    CartTableGenerator,
    GaitPlan,
    GaitTiming,
    ZmpReference,
    simulate,
    walking_metrics,
    walking_plan,
)

TS = 0.005


def _gen(**kw):
    return CartTableGenerator(0.41, TS, **({"N2": 200, "Nu": 5} | kw))


def test_pushes_and_measurement_noise():
    """A velocity kick shows in the plant state at its sample and changes the run; noise
    reaches only what the generator sees (the plant starts identical, the jerks differ) and
    is reproducible with a seeded generator; bad inputs are named."""
    plan = walking_plan(2, step_width=0.145)

    def run(**kw):
        g = _gen(kind="epsac", base="hold", N2=100, Nu=3, saturation="none", zmp_bounds="none")
        return simulate(g, plan, plant_zc=0.41, n_samples=120, **kw)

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
    with pytest.raises(ProblemDefinitionError, match=r"plant_zc must be > 0 m \(got 0.0\)"):
        simulate(_gen(), plan, plant_zc=0.0)


def test_divergence_stops_the_run_and_is_reported():
    plan = walking_plan(2, step_width=0.145)
    g = _gen(kind="preview", saturation="none")
    r = simulate(g, plan, plant_zc=0.41, velocity_kicks={100: [3.0, 0.0]}, divergence=0.05)
    assert r.diverged and 100 < len(r.t) < plan.reference(TS).n_samples
    m = walking_metrics(r, plan)
    assert m["diverged"] and m["samples"] == len(r.t)


def test_a_custom_five_step_footstep_list_runs_through_generator_loop_and_metrics():
    steps = [(0, 0.08, 0), (0, -0.08, 0), (0.2, 0.09, 0.1), (0.4, -0.06, 0.2), (0.6, 0.12, 0.3),
             (0.75, -0.02, 0.3), (0.75, 0.14, 0.3)]  # fmt: skip
    plan = GaitPlan.from_footsteps(steps, first_swing="left", timing=GaitTiming(step_cycle=0.7))
    assert plan.n_steps == 5 and plan.footsteps[0].side.value == "left"
    res = simulate(_gen(), plan, plant_zc=0.41)
    m = walking_metrics(res, plan)
    assert not m["diverged"] and m["samples"] == plan.reference(TS).n_samples
    assert m["zmp_rms_m"] < 0.01 and m["support_violation_max_m"] < 1e-3
    np.testing.assert_allclose(res.com[-1], plan.zmp_reference(plan.duration), atol=0.02)


def test_raw_reference_arrays_run_and_are_measured_against_their_own_bounds():
    """A user's own ZMP reference and support bounds (no GaitPlan): a sway of +/-5 cm in y
    while x creeps forward, bounds +/-4 cm around it."""
    K = 800
    t = np.arange(K) * TS
    ref = np.column_stack([0.1 * t, 0.05 * np.sin(2 * np.pi * t / 1.2) * (t > 0.5)])
    bounds = np.column_stack(
        [ref[:, 0] - 0.04, ref[:, 0] + 0.04, ref[:, 1] - 0.04, ref[:, 1] + 0.04]
    )
    zr = ZmpReference(TS, ref, bounds)
    res = simulate(_gen(), zr, plant_zc=0.41)
    m = walking_metrics(res)
    assert m["samples"] == K and not m["diverged"]
    assert m["zmp_max_error_m"] < 0.04 and m["support_violation_max_m"] == 0.0
    assert m["support_margin_min_m"] > 0.0
    # the metrics on the arrays: a ZMP 1 cm outside the box is a 1 cm violation
    shifted = res.__class__(**{**res.__dict__, "zmp": res.zmp_reference + [0.05, 0.0]})
    assert walking_metrics(shifted)["support_violation_max_m"] == pytest.approx(0.01)
    # driving the generator yourself: its windows from the arrays give the loop's jerks
    gen = _gen()
    X = res.state[0].copy()
    gen.reset(X)
    for k in range(5):
        u = gen.jerk(res.state[k], *zr.windows(k, gen.horizon), zmp=res.zmp[k])
        np.testing.assert_allclose(u, res.jerk[k], rtol=1e-12, atol=1e-12)
    w_ref, w_bnd = zr.windows(K - 2, 10)
    assert w_ref.shape == (11, 2) and w_bnd.shape == (11, 4)
    np.testing.assert_array_equal(w_ref[2:], np.repeat(ref[-1:], 9, axis=0))
    # the library's plans give the same ZmpReference from the plan or its samples
    plan = walking_plan(2)
    a, b = plan.reference(TS), plan.sample(TS).reference()
    np.testing.assert_array_equal(a.zmp_reference, b.zmp_reference)
    np.testing.assert_array_equal(a.zmp_bounds, b.zmp_bounds)


def test_user_inputs_get_named_errors():
    ref = np.zeros((10, 2))
    bnd = np.tile([-0.1, 0.1, -0.1, 0.1], (10, 1))
    with pytest.raises(ProblemDefinitionError, match=r"zmp_reference must have shape \(n, 2\)"):
        ZmpReference(TS, np.zeros((10, 3)), bnd)
    with pytest.raises(ProblemDefinitionError, match=r"zmp_bounds must have shape \(10, 4\)"):
        ZmpReference(TS, ref, bnd[:9])
    with pytest.raises(ProblemDefinitionError, match=r"zmp_reference must be finite \(got nan"):
        ZmpReference(TS, np.full((10, 2), np.nan), bnd)
    with pytest.raises(ProblemDefinitionError, match=r"x_min <= x_max .* at sample 3"):
        ZmpReference(TS, ref, np.where(np.arange(10)[:, None] == 3, bnd[:, ::-1], bnd))
    with pytest.raises(ProblemDefinitionError, match=r"Ts must be > 0 s"):
        ZmpReference(0.0, ref, bnd)
    with pytest.raises(ProblemDefinitionError, match=r"the reference's Ts must equal"):
        simulate(_gen(), ZmpReference(0.01, ref, bnd), plant_zc=0.41)
    with pytest.raises(ProblemDefinitionError, match="reference must be a GaitPlan"):
        simulate(_gen(), ref, plant_zc=0.41)
    with pytest.raises(ProblemDefinitionError, match=r"x0 must have shape \(2, 3\)"):
        simulate(_gen(), ZmpReference(TS, ref, bnd), plant_zc=0.41, x0=np.zeros(3))
    with pytest.raises(ProblemDefinitionError, match=r"poses must have shape \(n, 3\)"):
        GaitPlan.from_footsteps([(0, 0), (0, 1), (1, 0)])
    with pytest.raises(ProblemDefinitionError, match=r"poses must be finite"):
        GaitPlan.from_footsteps([(0, 0, 0), (0, 1, np.nan), (1, 0, 0)])
    with pytest.raises(ProblemDefinitionError, match="at least 1 step"):
        GaitPlan.from_footsteps([(0, 0, 0), (0, 1, 0)])
    with pytest.raises(ProblemDefinitionError, match="first_swing must be 'left' or 'right'"):
        GaitPlan.from_footsteps([(0, 0, 0), (0, 1, 0), (1, 0, 0)], first_swing="up")
    with pytest.raises(ProblemDefinitionError, match="support must be a GaitPlan or None"):
        walking_metrics(simulate(_gen(), ZmpReference(TS, ref, bnd), plant_zc=0.41), support=3)
