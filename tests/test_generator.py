"""robust_mpc.walking.generator: the one cart-table generator (EPSAC, Robust EPSAC, preview),
its options, the preview roll-out, eq. (16), the interface the physics walker calls."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import MeasurementError, ProblemDefinitionError
from robust_mpc.walking.cart_table import cart_table_model, dcm_reference, jerk_bounds
from robust_mpc.walking.gait import walking_plan
from robust_mpc.walking.generator import CartTableGenerator, PreviewRollout
from robust_mpc.walking.loop import simulate, walking_metrics
from robust_mpc.walking.preview import design_preview_controller, preview_jerk_sequence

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


def test_the_preview_rollout_equals_the_preview_jerk_sequence_loop():
    """The one roll-out (a matrix product) against the reference loop, both call forms."""
    gains = design_preview_controller(0.41, TS)
    ro = PreviewRollout(gains, 400)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(2, 3)) * 0.01
    ref = np.cumsum(rng.normal(size=(ro.n_reference, 2)) * 1e-3, axis=0)
    esum, off = rng.normal(size=2) * 0.01, rng.normal(size=2)
    want = preview_jerk_sequence(gains, X, ref, n_samples=400, error_integral=esum, offset=off)
    scale = np.abs(want).max()
    got = ro.sequence(X, ref, error_integral=esum, offset=off)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * scale)
    # __call__ pads a short reference with its last value, as preview_jerk_sequence does
    short = ref[:100]
    want2 = preview_jerk_sequence(gains, X, short, n_samples=400, error_integral=esum, offset=off)
    np.testing.assert_allclose(ro(X, short, error_integral=esum, offset=off), want2, atol=1e-9)
    with pytest.raises(ProblemDefinitionError, match="n_samples must be an integer >= 1"):
        PreviewRollout(gains, 0)


def test_unconstrained_first_is_the_same_qp_solution():
    plan = walking_plan(2, step_width=0.145)
    runs = []
    for uf in (False, True):
        gen = CartTableGenerator(
            0.41,
            TS,
            kind="epsac",
            base="hold",
            N2=200,
            parameterization="blocking",
            saturation="none",
            unconstrained_first=uf,
        )
        runs.append(simulate(gen, plan, plant_zc=0.41, n_samples=150))
    assert np.allclose(runs[0].jerk, runs[1].jerk, atol=1e-6 * np.abs(runs[0].jerk).max())
    assert "optimal" in runs[1].status_counts


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "mpc"}, r"kind must be one of 'epsac', 'robust-epsac', 'preview' \(got 'mpc'\)"),
        ({"base": "held"}, r"base must be one of 'hold', 'shifted', 'preview' \(got 'held'\)"),
        ({"saturation": "eq15"}, r"saturation must be one of 'none', 'eq16' \(got 'eq15'\)"),
        ({"zmp_bounds": "hull"}, r"zmp_bounds must be one of 'none', 'support', 'reference'"),
        ({"bound_constraints": "firm"}, r"bound_constraints must be one of 'soft', 'hard'"),
        ({"terminal": "cp"}, r"terminal must be one of 'none', 'dcm' \(got 'cp'\)"),
        ({"structure": "parallel"}, r"structure must be one of 'realigned', 'independent'"),
        (
            {"kind": "epsac", "parameterization": "pulses"},
            r"parameterization must be one of 'epsac', 'blocking', 'laguerre' \(got 'pulses'\)",
        ),
        ({"parameterization": "blocking"}, r"kind='robust-epsac' .* needs parameterization="),
        ({"Nu": 12, "N2": 10}, r"Nu must satisfy 1 <= Nu <= N2 \(got Nu=12, N2=10\)"),
        ({"bound_rows": 401}, r"bound_rows must be <= N2 \(got 401, N2=400\)"),
        ({"terminal_rows": 0}, r"terminal_rows must be an integer >= 1 \(got 0\)"),
        ({"bound_margin": 0.0}, r"bound_margin must be > 0 m \(got 0.0\)"),
        ({"alpha": 1.0}, r"alpha must lie in \[0, 1\) \(got 1.0\)"),
        ({"unconstrained_first": 1}, r"unconstrained_first must be a bool \(got 1\)"),
        ({"epsac_options": 3}, r"epsac_options must be a mapping or None \(got int\)"),
        ({"N2": 0}, r"N2 must be an integer >= 1 \(got 0\)"),
        ({"base": "hold", "R": 0.0}, r"R must be > 0 \(got 0.0\)"),
        ({"preview_time": -1.0}, r"preview_time must be > 0 s \(got -1.0\)"),
        ({"blocking_growth": 0.0}, r"blocking_growth must be > 0 \(got 0.0\)"),
        ({"laguerre_pole": 1.0}, r"laguerre_pole must lie in \[0, 1\) \(got 1.0\)"),
        ({"solver": "qpoasis"}, r"solver must be one of .*qpoases.* \(got 'qpoasis'\)"),
        ({"slack_weight": (1.0,)}, r"slack_weight must be a pair"),
        ({"zc": 0.0}, r"zc must be > 0 m \(got 0.0\)"),
    ],
)
def test_every_option_is_validated(kwargs, match):
    kw = {"zc": 0.41} | kwargs
    with pytest.raises(ProblemDefinitionError, match=match):
        CartTableGenerator(kw.pop("zc"), TS, **kw)


def test_the_physics_walker_interface():
    """What the walker calls: reset(state, window), jerk(state, ref (H+1, 2), bounds
    (H+1, 4)) -> (2,), zmp(state), model.Ad/Bd/g, horizon, name, zc, Ts and the counters."""
    gen = CartTableGenerator(0.5, TS, N2=100, Nu=5)
    assert (gen.name, gen.zc, gen.Ts) == ("robust-epsac", 0.5, TS)
    assert gen.horizon == 100 + gen.preview_gains.NL  # preview base: the roll-out's window
    plan = walking_plan(3, step_width=0.145)
    t = np.arange(gen.horizon + 1) * TS
    X = np.zeros((2, 3))
    X[:, 0] = plan.zmp_reference(0.0)
    gen.reset(X, plan.zmp_reference(t))
    for k in range(40):
        tk = t + k * TS
        u = gen.jerk(X, plan.zmp_reference(tk), plan.zmp_bounds(tk))
        assert u.shape == (2,) and np.all(np.isfinite(u))
        X = X @ gen.model.Ad.T + u[:, None] * gen.model.Bd[:, 0]
    assert gen.zmp(X).shape == (2,) and gen.model.g == pytest.approx(9.81)
    assert gen.saturated == 0 and gen.fallbacks == 0  # the nominal start never saturates
    with pytest.raises(MeasurementError, match="zmp must be 2 finite numbers"):
        gen.jerk(X, plan.zmp_reference(t), plan.zmp_bounds(t), zmp=[np.nan, 0.0])
    with pytest.raises(ProblemDefinitionError, match=r"zmp_reference must have shape \(n, 2\)"):
        gen.jerk(X, np.zeros((10, 2)), plan.zmp_bounds(t))
    with pytest.raises(ProblemDefinitionError, match=r"bounds must have shape \(n, 4\)"):
        gen.jerk(X, plan.zmp_reference(t), np.zeros((gen.horizon + 1, 2)))
    with pytest.raises(
        ProblemDefinitionError, match=r"state must be a finite array of shape \(2, 3\)"
    ):
        gen.jerk(np.full((2, 3), np.nan), plan.zmp_reference(t), plan.zmp_bounds(t))
    pv = CartTableGenerator(0.5, TS, kind="preview", saturation="none")
    assert pv.name == "preview" and pv.horizon == pv.preview_gains.NL and pv.controllers == ()
    tp = t[: pv.horizon + 1]
    assert pv.jerk(X, plan.zmp_reference(tp), plan.zmp_bounds(tp)).shape == (2,)
    with pytest.raises(
        ProblemDefinitionError, match=r"state must be a finite array of shape \(2, 3\)"
    ):
        pv.jerk(np.full((2, 3), np.nan), plan.zmp_reference(tp), plan.zmp_bounds(tp))


def test_eq16_saturation_keeps_the_next_acceleration_in_bounds():
    """Eq. (16) as read in docs/conventions.md: the acceleration the applied jerk produces at
    the next sample lies in [(x - p_max) g / zc, (x - p_min) g / zc] with the current x and
    the bounds of the next sample; jerk_bounds gives the same interval."""
    plan = walking_plan(2, step_width=0.145)
    gen = CartTableGenerator(
        0.41, TS, kind="epsac", base="hold", zmp_bounds="none", saturation="eq16"
    )
    r = simulate(gen, plan, plant_zc=0.41, n_samples=300)
    g, zc = 9.81, 0.41
    X, b = r.state, r.zmp_bounds
    n = len(r.t) - 1
    acc_next = X[1:, :, 2]
    for a in range(2):
        lo = (X[:n, a, 0] - b[1 : n + 1, 2 * a + 1]) * g / zc
        hi = (X[:n, a, 0] - b[1 : n + 1, 2 * a]) * g / zc
        assert np.all(acc_next[:, a] >= lo - 1e-9) and np.all(acc_next[:, a] <= hi + 1e-9)
        ulo, uhi = jerk_bounds(X[:n, a], b[1 : n + 1, 2 * a], b[1 : n + 1, 2 * a + 1], zc=zc, Ts=TS)
        sat = r.saturated[:n, a]
        assert np.all((r.jerk[:n, a] >= ulo - 1e-9) & (r.jerk[:n, a] <= uhi + 1e-9))
        on_edge = np.isclose(r.jerk[:n, a], ulo) | np.isclose(r.jerk[:n, a], uhi)
        assert np.all(on_edge[sat])
    assert r.saturated.any()
    m_ = walking_metrics(r, plan)
    assert m_["saturated_samples"] == int(r.saturated.any(axis=1).sum()) > 0
    off = simulate(
        CartTableGenerator(
            0.41, TS, kind="epsac", base="hold", zmp_bounds="none", saturation="none"
        ),
        plan,
        plant_zc=0.41,
        n_samples=300,
    )
    assert not off.saturated.any() and np.abs(off.jerk - r.jerk).max() > 1.0


def test_terminal_dcm_and_hard_bounds_run():
    plan = walking_plan(2, step_width=0.145)
    for kw in (
        {"terminal": "dcm", "zmp_bounds": "none"},
        {"zmp_bounds": "reference", "bound_constraints": "hard", "bound_rows": 50},
    ):
        gen = CartTableGenerator(0.41, TS, kind="epsac", base="shifted", N2=100, **kw)
        r = simulate(gen, plan, plant_zc=0.41, n_samples=60)
        assert r.jerk.shape == (60, 2) and np.all(np.isfinite(r.jerk))


def test_epsac_options_cannot_override_the_generators_own_settings():
    with pytest.raises(ProblemDefinitionError, match="epsac_options must not set"):
        CartTableGenerator(0.41, TS, kind="epsac", epsac_options={"structure": "independent"})
    with pytest.raises(ProblemDefinitionError, match="unconstrained_first"):
        CartTableGenerator(0.41, TS, kind="epsac", epsac_options={"unconstrained_first": False})
