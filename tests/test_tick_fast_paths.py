"""The per-tick fast paths give the numbers of the plain paths: the generator's precomputed
base response (``Epsac.step(base_response=...)``, both axes filtered in one pass), the
forced response of several sequences at once, the reference of a full preview without
the filter, nested one-BLAS-thread regions, the IK's posture terms without products, the
support polygon's edges cached across re-plans and the simulator's contact sums."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import Epsac, LinearModel, ProblemDefinitionError
from robust_mpc.blas import _blas_libraries, single_blas_thread, single_threaded
from robust_mpc.prediction import ForcedResponse
from robust_mpc.walking.gait import walking_plan
from robust_mpc.walking.generator import CartTableGenerator
from robust_mpc.walking.loop import simulate

TS = 0.005


def _walk(precompute_base: bool):
    """A cart-table walk whose ZMP bounds are active (tight reference bounds, a plant COM
    5 cm below the model's): the QP back-end solves most steps."""
    gen = CartTableGenerator(
        0.41,
        TS,
        N2=200,
        zmp_bounds="reference",
        bound_margin=0.004,
        precompute_base=precompute_base,
    )
    return gen, simulate(gen, walking_plan(2, step_width=0.145), plant_zc=0.36, n_samples=300)


def test_the_precomputed_base_response_is_the_plain_path_on_a_walk_with_active_bounds():
    gen_fast, fast = _walk(True)
    gen_plain, plain = _walk(False)
    assert gen_fast._forced is not None  # the fast path ran
    assert (plain.slack > 0).sum() > 100  # the bounds are active on many steps
    np.testing.assert_array_equal(fast.jerk, plain.jerk)
    np.testing.assert_array_equal(fast.slack, plain.slack)
    np.testing.assert_array_equal(fast.state, plain.state)
    for a in range(2):
        np.testing.assert_array_equal(
            gen_fast.last_results[a].y_base, gen_plain.last_results[a].y_base
        )


def test_precompute_base_is_validated():
    with pytest.raises(ProblemDefinitionError, match=r"precompute_base must be a bool \(got 1\)"):
        CartTableGenerator(0.41, TS, precompute_base=1)  # type: ignore[arg-type]


def test_forced_response_columns_equal_one_call_per_column():
    m = LinearModel.from_transfer_function([0.2, 0.1], [1.0, -1.5, 0.56], Ts=1.0, domain="z")
    Obs, T = m.free_response_matrices(50)
    fr = ForcedResponse.build(m.A, m.B, m.C, m.D, T, 50)
    assert fr is not None
    u = np.random.default_rng(1).normal(size=(50, 3))
    got = fr.columns(u)
    assert got.shape == (3, 50)
    for k in range(3):
        np.testing.assert_array_equal(got[k], fr(u[:, k : k + 1]))
    mimo = LinearModel(np.eye(2) * 0.5, np.eye(2), np.eye(2), np.zeros((2, 2)), Ts=1.0)
    fr2 = ForcedResponse.build(mimo.A, mimo.B, mimo.C, mimo.D, mimo.free_response_matrices(5)[1], 5)
    assert fr2 is not None
    with pytest.raises(ProblemDefinitionError, match=r"single-input single-output .*ny=2, nu=2"):
        fr2.columns(np.zeros((5, 2)))


def _controller(**kw):
    m = LinearModel.from_transfer_function([0.1, 0.05], [1.0, -1.2, 0.4], Ts=0.1, domain="z")
    return Epsac(m, 30, 4, y_min=-np.inf, y_max=np.inf, **kw)


def test_a_step_with_its_base_response_is_the_step_without_it():
    rng = np.random.default_rng(2)
    c1, c2 = _controller(), _controller()
    for _ in range(20):
        y, w = rng.normal(), rng.normal(size=(30, 1))
        ub = rng.normal(size=(30, 1))
        hi = np.full((30, 1), 0.5 + rng.random())  # active at some steps
        forced = c2._forced(ub)  # T vec(u_base) from a zero state
        r1 = c1.step(y, w, u_base=ub, y_max=hi)
        r2 = c2.step(y, w, u_base=ub, y_max=hi, base_response=forced)
        np.testing.assert_array_equal(r1.u_sequence, r2.u_sequence)
        np.testing.assert_array_equal(r1.y_base, r2.y_base)
        assert r1.cost == r2.cost


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"base_response": np.zeros(30)}, r"base_response needs u_base and a linear model"),
        (
            {"u_base": np.zeros((30, 1)), "base_response": np.zeros(29)},
            r"base_response must be a finite array of shape \(30,\) \(got \(29,\)\)",
        ),
        (
            {"u_base": np.zeros((30, 1)), "base_response": np.full(30, np.nan)},
            r"base_response must be a finite array of shape \(30,\) \(got a non-finite array\)",
        ),
    ],
)
def test_the_base_response_is_checked(kw, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        _controller().step(0.0, 1.0, **kw)


def test_a_full_preview_reference_is_the_set_point_on_the_predicted_rows():
    c = Epsac(
        LinearModel.from_transfer_function([0.1], [1.0, -0.9], Ts=0.1, domain="z"), 12, 3, N1=3
    )
    w = np.linspace(0.0, 1.0, 12)[:, None]
    r = c.step(0.0, w)
    np.testing.assert_array_equal(r.reference[:, 0], w[2:, 0])
    with pytest.raises(ProblemDefinitionError, match="w must contain only finite numbers"):
        c.step(0.0, np.full((12, 1), np.inf))


def test_one_blas_thread_regions_nest():
    libs = _blas_libraries()
    before = [lc.num_threads for lc in libs]
    seen = []

    @single_threaded
    def inner():
        seen.append([lc.num_threads for lc in libs])

    with single_blas_thread():
        inner()
        with single_blas_thread():
            inner()
        assert all(lc.num_threads == 1 for lc in libs)
    inner()
    assert all(n == 1 for row in seen for n in row)
    assert [lc.num_threads for lc in libs] == before


def test_the_ik_qp_is_the_sum_of_the_task_products():
    pytest.importorskip("pinocchio")
    from robust_mpc.kinematics.tasks import PostureTask
    from robust_mpc.problems.coman_walk import DEFAULT, _ik, resolved
    from robust_mpc.robots.physics import walking_robot
    from robust_mpc.robots.profiles import profile

    sc = resolved(DEFAULT)
    robot = walking_robot(sc.plant.robot, com_height=sc.plant.com_height)
    q0 = np.array(robot.q_nominal)
    ik = _ik(sc, robot, robot.model.createData(), q0, base_link=profile(sc.plant.robot).base_body)
    assert any(type(t) is PostureTask for t in ik.tasks)
    import pinocchio as pin

    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.integrate(ik.model, q0, 0.05 * rng.normal(size=ik.model.nv))
        got = ik.build_qp(q)
        nv = ik.model.nv
        h, g = np.zeros((nv, nv)), np.zeros(nv)
        for t in ik.tasks:
            j, r = t.jacobian(ik.model, ik.data), t.residual(ik.model, ik.data)
            h += (2.0 * t.weight) * (j.T @ j)
            g += (2.0 * t.weight) * (j.T @ r)
        h[np.diag_indices(nv)] += 2.0 * ik.weights.damping
        np.testing.assert_array_equal(got["H"], h)
        np.testing.assert_array_equal(got["g"], g)


def test_the_cached_support_polygon_gives_polygon_violation_across_re_plans():
    from robust_mpc.locomotion.windows import PlanWindows
    from robust_mpc.walking.support import convex_hull, polygon_violation, sole_corners

    plan = walking_plan(4, step_length=0.25, step_width=0.145)
    moved = plan.with_footstep(3, x=0.6, y=0.09, shift_following=True)
    pw = PlanWindows(TS, 50, chunk=17)
    rng = np.random.default_rng(4)
    for k in range(0, 500, 3):
        p = plan if k < 250 else moved
        i = pw.at(p, k)
        ph = p.phases[int(pw.phase[i])]
        pts = np.vstack([sole_corners(*p.footsteps[j].pose, p.sole) for j in ph.contacts])
        z = rng.normal(size=2) * 0.1 + [0.1, 0.0]
        want = float(polygon_violation(convex_hull(pts), z[None])[0])
        assert pw.support_violation(p, k, z) == want  # the same numbers
    assert np.isnan(pw.support_violation(plan, 0, np.array([np.nan, 0.0])))


@pytest.mark.physics
def test_the_contact_sums_of_measure_are_those_of_one_contact_at_a_time():
    """``Simulator.measure`` against the per-contact products it replaces (np.cross, array
    sums), standing and stepping on one foot."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    ctx = coman_walk.build(coman_walk.resolved(WalkSpec().with_values({"gait.n_steps": 1})))
    sim, walker = ctx.sim, ctx.walker
    state = walker.start(120)
    for k in range(120):
        assert walker.tick(k, state)
        if k % 10:
            continue
        m, d, p = sim.model, sim.data, sim.physics
        feet, wrenches = np.zeros(2), np.zeros((2, 6))
        mom, fz = np.zeros(2), 0.0
        cf = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            g = g2 if sim._ground_geoms[g1] else g1 if sim._ground_geoms[g2] else -1
            if g < 0 or not sim._foot_geoms[g]:
                continue
            sim._mj.mj_contactForce(m, d, i, cf)
            if cf[0] <= 0:
                continue
            fz += float(cf[0])
            mom += cf[0] * c.pos[:2]
            f = c.frame.reshape(3, 3).T @ cf[:3]
            f = -f if g == g1 else f
            kf = int(sim._geom_foot[g])
            feet[kf] += cf[0]
            wrenches[kf, :3] += f
            wrenches[kf, 3:] += np.cross(c.pos - d.xpos[p.foot_bodies[kf]], f)
        meas = sim.measure()
        assert fz > 0 and meas.normal_force == fz
        np.testing.assert_array_equal(meas.foot_forces, feet)
        np.testing.assert_array_equal(meas.foot_wrenches, wrenches)
        np.testing.assert_array_equal(meas.cop, mom / fz)


def test_the_convex_hull_in_scalar_arithmetic_is_numpys_row_by_row_hull():
    from robust_mpc.walking.support import _convex_hull_of_rows, convex_hull

    rng = np.random.default_rng(5)
    for t in range(400):
        pts = [
            rng.normal(size=(8, 2)),
            np.round(rng.normal(size=(10, 2)), 1),  # duplicates and collinear points
            rng.normal(size=(2, 2)),
            np.zeros((0, 2)),
        ][t % 4]
        want = _convex_hull_of_rows(np.unique(pts, axis=0))
        got = convex_hull(pts)
        assert got.shape == want.shape
        np.testing.assert_array_equal(got, want)
