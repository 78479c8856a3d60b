"""The physics walker (robust_mpc.locomotion): swing re-planning, fast preview roll-out,
step adaptation direction and growth, and physics episodes that must not fall."""

from __future__ import annotations

import numpy as np
import pytest


def test_quintic_to_target_meets_the_boundary_conditions_and_is_consistent():
    from robust_mpc.locomotion.swing import quintic_to_target

    p0, v0, a0, tgt, T = (
        np.array([0.1, 0.0]),
        np.array([0.3, -0.1]),
        np.array([1.0, 0.5]),
        np.array([0.5, 0.1]),
        0.4,
    )
    p, v, a = quintic_to_target(p0, v0, a0, tgt, T, T)
    np.testing.assert_allclose(p, tgt, atol=1e-12)
    np.testing.assert_allclose(v, 0, atol=1e-12)
    np.testing.assert_allclose(a, 0, atol=1e-10)
    p1, v1, a1 = quintic_to_target(p0, v0, a0, tgt, T, 0.1)
    p2, _, _ = quintic_to_target(p1, v1, a1, tgt, T - 0.1, 0.1)  # re-plan from the middle
    p3, _, _ = quintic_to_target(p0, v0, a0, tgt, T, 0.2)
    np.testing.assert_allclose(p2, p3, atol=1e-12)


def test_fast_rollout_equals_preview_jerk_sequence():
    from robust_mpc.walking.generator import PreviewRollout
    from robust_mpc.walking.preview import design_preview_controller, preview_jerk_sequence

    g = design_preview_controller(0.5, 0.005)
    rng = np.random.default_rng(3)
    X = rng.normal(size=(2, 3)) * 0.01
    ref = np.cumsum(rng.normal(size=(700, 2)) * 1e-3, axis=0)
    a = preview_jerk_sequence(
        g, X, ref, n_samples=400, error_integral=[0.01, -0.02], offset=[0.1, 0.2]
    )
    b = PreviewRollout(g, 400)(
        X, ref, error_integral=np.array([0.01, -0.02]), offset=np.array([0.1, 0.2])
    )
    np.testing.assert_allclose(b, a, atol=1e-9 * np.abs(a).max())


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.0, -1.0), (-0.7, -0.7)])
def test_step_adaptation_moves_the_footstep_along_the_push_and_grows_with_it(direction):
    """The DCM law of the walker (A2): a COM velocity change dv moves the next footstep by
    exp(omega T) dv / omega (before the limits), along the push, more for a bigger push."""
    from robust_mpc.walking.step_adaptation import StepLimits, adapt_next_footstep

    d = np.asarray(direction) / np.linalg.norm(direction)
    zc, T = 0.5, 0.3
    om = np.sqrt(9.81 / zc)
    stance, nxt = np.array([0.0, 0.07]), np.array([0.25, -0.07])
    moves = []
    for dv in (0.05, 0.1, 0.2):
        res = adapt_next_footstep(
            np.array([0.05, 0.03]),
            np.array([0.4, -0.1]) + dv * d,
            stance=stance,
            nominal_next=nxt,
            time_to_touchdown=T,
            zc=zc,
            nominal_dcm=np.array([0.05, 0.03]) + np.array([0.4, -0.1]) / om,
            limits=StepLimits(
                max_step_length=2, min_step_length=-2, min_step_width=0.0, max_step_width=2
            ),
        )
        move = np.asarray(res.footstep) - nxt
        moves.append(move)
        np.testing.assert_allclose(move, np.exp(om * T) * dv * d / om, atol=1e-9)
        assert move @ d > 0
    assert np.linalg.norm(moves[0]) < np.linalg.norm(moves[1]) < np.linalg.norm(moves[2])


@pytest.mark.physics
def test_short_physics_episode_stands_and_walks_two_steps():
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    sc = cw.DEFAULT.with_values(
        {"gait.n_steps": 2, "push.kind": "none", "generator.kind": "preview", "plant.duration": 2.0}
    )
    log, ctx, wall = cw.run(sc)
    m = cw.metrics(log, ctx, wall)
    assert not log.fallen, m["fall_reason"]
    assert m["steps_walked"] >= 2
    assert m["pelvis_height_min"] > sc.plant.fall_height
    assert np.nanmax(log.base_tilt) < np.radians(10)
    assert log.com[-1, 0] > 0.2  # it moved forward


@pytest.mark.physics
def test_walker_adapts_the_step_after_a_push_in_its_direction():
    """In the loop: a forward impulse in single support (swing of footstep 5, 2.45-2.9 s)
    lengthens that step, more for a bigger push, and leaves the other steps nominal.
    Measured: +0.045 m for 4 N s, +0.081 m for 6 N s. The footstep law alone (the timing
    adaptation, on by default, also shortens the swing and so lengthens the step less:
    +0.027 m for 4 N s)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    moves = []
    for imp in (4.0, 6.0):
        sc = cw.DEFAULT.with_values(
            {
                "gait.n_steps": 5,
                "generator.kind": "preview",
                "push.kind": "impulse",
                "push.time": 2.5,
                "push.impulse": imp,
                "plant.duration": 3.0,
                "adaptation.timing": False,
                "stabiliser.enabled": False,  # the footstep law alone takes the push
                "posture.enabled": False,
            }
        )
        log, ctx, wall = cw.run(sc)
        d = np.diff(log.footsteps[:, 0]) - np.diff(log.footsteps_nominal[:, 0])
        assert not log.fallen
        assert d[4] > 0.03
        np.testing.assert_allclose(d[:4], 0.0, atol=0.01)
        moves.append(d[4])
    assert moves[1] > moves[0]


def test_plan_windows_equal_the_plan_evaluated_every_tick():
    """The cached windows (one vectorised evaluation per chunk, refreshed on a re-plan)
    are the plan's own values at every tick."""
    from robust_mpc.locomotion.windows import PlanWindows
    from robust_mpc.walking.gait import walking_plan

    plan = walking_plan(4, step_length=0.25, step_width=0.145)
    Ts, H = 0.005, 50
    pw = PlanWindows(Ts, H, chunk=17)
    moved = plan.with_footstep(3, x=0.6, y=0.09, shift_following=True)
    for k in list(range(0, 400, 7)) + [401, 402, 403]:
        p = plan if k < 200 else moved
        ref, bnd = pw.windows(p, k)
        t = np.arange(k, k + H + 1) * Ts
        np.testing.assert_array_equal(ref, p.zmp_reference(t))
        np.testing.assert_array_equal(bnd, p.zmp_bounds(t))
        pos, yaw, contact = pw.feet_at(p, k + 1)
        f = p.feet((k + 1) * Ts)
        np.testing.assert_array_equal(pos, f.position)
        np.testing.assert_array_equal(yaw, f.yaw)
        np.testing.assert_array_equal(contact, f.contact)
        assert pw.phase_at(p, k) is p.evaluate(k * Ts).phase
        z = np.array([0.1 + 0.001 * k, 0.02])
        assert pw.support_violation(p, k, z) == pytest.approx(
            float(p.support_violation(np.array([k * Ts]), z[None])[0]), abs=1e-12
        )


def test_fast_ik_solve_equals_the_ik_qp():
    """Unconstrained minimiser when inside the joint-step box = the QP's solution."""
    import pinocchio as pin

    from robust_mpc.kinematics.ik import WholeBodyIK
    from robust_mpc.locomotion.ik import fast_ik_solve
    from robust_mpc.robots import load

    robot = load("coman")
    ik = WholeBodyIK(
        robot.model,
        left_sole=robot.left_sole,
        right_sole=robot.right_sole,
        torso=robot.torso,
        q_nominal=robot.q_nominal,
    )
    d = robot.model.createData()
    q0 = np.array(robot.q_nominal)
    pin.framesForwardKinematics(robot.model, d, q0)
    L = d.oMf[robot.model.getFrameId(robot.left_sole)].homogeneous.copy()
    R = d.oMf[robot.model.getFrameId(robot.right_sole)].homogeneous.copy()
    com = pin.centerOfMass(robot.model, d, q0) + np.array([0.01, -0.005, 0.0])
    L[0, 3] += 0.01
    a = ik.solve(q0, com=com, left=L, right=R, max_iterations=2).q
    b = fast_ik_solve(ik, q0, com=com, left=L, right=R, max_iterations=2)
    np.testing.assert_allclose(b, a, atol=1e-7)


@pytest.mark.physics
def test_paper_push_returns_to_the_nominal_gait_and_falls_without_adaptation():
    """Default scenario (Robust EPSAC, 16 steps, 0.5 kg ball at 11 m/s at 5.5 s): the first
    step after the push is lengthened, steps k+3 .. k+5 are back at 0.25 m, no fall;
    without step adaptation and without the stabiliser (the paper's setting) the same push
    makes it fall. Measured: 0.307 m, then 0.25 m for every later step. With the stabiliser
    on, the walk without step adaptation survives this push (docs/push_envelope.md), and so
    it does with the swing foot held against the base pitch (the paper has neither)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    log, ctx, wall = cw.run(cw.DEFAULT)
    m = cw.metrics(log, ctx, wall)
    assert not log.fallen, m["fall_reason"]
    assert m["steps_walked"] == 17
    L = np.asarray(m["step_lengths"])
    k = m["first_step_after_push"] - 1  # index in the step lengths
    assert L[k] > 0.27  # the pushed step grows
    after = L[k + 3 : k + 6]
    assert abs(after.mean() - 0.25) < 0.02
    assert np.all(np.abs(after - 0.25) < 0.03)
    log2, _, _ = cw.run(
        cw.DEFAULT.with_values(
            {
                "adaptation.enabled": False,
                "stabiliser.enabled": False,
                "ik.swing_pitch_gain": 0.0,
            }
        )
    )
    assert log2.fallen


def test_contact_polygon_margins_use_the_planned_contacts_at_the_measured_poses():
    """Left sole at (0, 0.07), right sole at (0.25, -0.07), 0.20 x 0.10 m, heel 0.07 m.
    The planned-contact polygon is placed where the soles are, not where the plan put
    them; a CoP on a sole the plan has lifted is outside by its distance to the other."""
    from robust_mpc.exceptions import ProblemDefinitionError
    from robust_mpc.locomotion.recorder import contact_polygon_margins
    from robust_mpc.walking.support import SoleGeometry

    sole = SoleGeometry(length=0.20, width=0.10, heel=0.07)
    poses = np.tile([[0.0, 0.07, 0.0], [0.25, -0.07, 0.0]], (5, 1, 1))
    cop = np.array(
        [
            [0.01, 0.07],  # centre of the left sole, left planned and loaded
            [0.01, 0.07],  # same CoP, but the plan has only the right sole
            [0.12, 0.0],  # between the soles, double support
            [0.128, 0.07],  # 2 mm from the left toe
            [np.nan, np.nan],
        ]
    )  # nothing touches
    forces = np.array([[300, 0], [300, 0], [150, 150], [300, 0], [0, 0]], dtype=float)
    contact = np.array([[1, 0], [0, 1], [1, 1], [1, 0], [1, 0]], dtype=float)
    margin, viol = contact_polygon_margins(cop, forces, poses, contact, sole)
    np.testing.assert_allclose(margin[[0, 1, 3]], [0.05, 0.05, 0.002], atol=1e-9)
    assert margin[2] > 0.05
    assert viol[0] == pytest.approx(-0.05)
    # outside the right sole (x 0.18 .. 0.38, y -0.12 .. -0.02): 0.17 m behind its heel
    # (the distance beyond the nearest edge line)
    assert viol[1] == pytest.approx(0.17)
    assert viol[2] < 0 and viol[3] == pytest.approx(-0.002)
    assert np.isnan(margin[4]) and np.isnan(viol[4])
    # moving the measured soles moves the polygon with them
    shifted = poses.copy()
    shifted[:, 0, 0] += 0.10
    _, viol2 = contact_polygon_margins(cop, forces, shifted, contact, sole)
    assert viol2[0] == pytest.approx(0.02)  # 2 cm behind the moved heel
    with pytest.raises(ProblemDefinitionError, match="sole_poses"):
        contact_polygon_margins(cop, forces, poses[:, :, :2], contact, sole)


@pytest.mark.physics
@pytest.mark.slow
def test_walk_without_push_keeps_the_cop_in_the_support_polygon():
    """Issue 6's first criterion, default gait without a push: 16 steps, no fall, pelvis
    above the threshold, the measured CoP inside the support polygon of the planned
    contacts at the measured sole poses outside the contact-change transients (measured: 7
    samples of 2270, all at the closing step, whose swing sole lands 55 ms early), the stance
    sole never tipping (measured: at most 0.8 degrees) and the feet landing on the plan
    (measured steps 0.2484-0.2519 m; last footstep 0.1 mm off the plan in x)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    log, ctx, wall = cw.run(cw.DEFAULT.with_values({"push.kind": "none"}))
    m = cw.metrics(log, ctx, wall)
    assert not log.fallen, m["fall_reason"]
    assert m["steps_walked"] >= 16
    assert m["pelvis_height_min"] > cw.DEFAULT.plant.fall_height
    assert m["cop_samples"] > 2000
    assert m["cop_outside_support_polygon_not_transient"] <= 0.01 * m["cop_samples"]
    assert m["stance_sole_tilt_max_deg"] < 3.0
    # the measured footsteps are where the feet landed: 0.25 m steps, no drift from the plan
    L = np.asarray(m["step_lengths_measured"][:-1])
    assert len(L) >= 14 and np.all(np.abs(L - 0.25) < 0.005)
    # the last advancing footstep: its late touch-down (the swing sole hovers a few mm above
    # its command and the foot loads 0.1 s into the double support) continues the descent
    # 40 ms after the swing (the ground finder of docs/terrain.md): measured 22 mm forward
    # with the ankle foot damping, 33 mm with the stabiliser (the default)
    assert abs(m["footstep_placement_error_mm"][-2][0]) < 40.0


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"ik.sole_correction": 1.5}, "ik.sole_correction"),
        ({"ik.sole_correction": -0.1}, "ik.sole_correction"),
        ({"generator.kind": "pid"}, "generator.kind"),
        ({"push.kind": "kick"}, "push.kind"),
        ({"plant.physics_dt": 0.002}, "plant.physics_dt"),
        ({"generator.parameterization": "laguerre"}, "parameterization"),
    ],
)
def test_walk_spec_rejects_bad_options_by_name(changes, match):
    from robust_mpc.exceptions import ProblemDefinitionError
    from robust_mpc.problems import coman_walk as cw

    with pytest.raises(ProblemDefinitionError, match=match):
        cw._make_generator(cw.DEFAULT.with_values(changes))


@pytest.mark.physics
def test_walker_rejects_a_bad_sole_correction():
    pytest.importorskip("mujoco")
    from robust_mpc.exceptions import ProblemDefinitionError
    from robust_mpc.locomotion import Walker
    from robust_mpc.problems import coman_walk as cw

    ctx = cw.build(
        cw.DEFAULT.with_values(
            {"gait.n_steps": 2, "push.kind": "none", "generator.kind": "preview"}
        )
    )
    w = ctx.walker
    kw = dict(joint_q_index=w.jq, q0=w.q, com_height=w.com_height)
    for bad, match in ((2.0, "sole_correction must be"), (float("nan"), "sole_correction must be")):
        with pytest.raises(ProblemDefinitionError, match=match):
            Walker(ctx.sim, ctx.ik, ctx.plan, ctx.generator, sole_correction=bad, **kw)
    with pytest.raises(ProblemDefinitionError, match="sole_correction_limit"):
        Walker(ctx.sim, ctx.ik, ctx.plan, ctx.generator, sole_correction_limit=0.0, **kw)


@pytest.mark.physics
def test_sole_correction_lands_the_feet_where_the_plan_puts_them():
    """Without the compensation of the IK's sole residual the swing sole lands 4-6 mm short
    of each planned 0.25 m step and the feet drift from the plan; with it the measured steps
    are 0.25 m to about 2 mm. Measured (4 steps): steps -5.8, -4.1, -4.5, -2.8 mm off without,
    -1.6, +0.7, +0.3, +1.9 mm with; x error of the last advancing footstep -17.3 mm without,
    +0.8 mm with; the correction peaks at 8 mm."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    out = {}
    for gain in (0.0, 1.0):
        sc = cw.DEFAULT.with_values(
            # the IK's residual alone: the controller reads the truth (no sensor noise) and
            # the footstep-only law (the path feedback would take the drift back too)
            {
                "gait.n_steps": 4,
                "push.kind": "none",
                "ik.sole_correction": gain,
                "sensors.source": "truth",
                "adaptation.path_feedback": False,
                "adaptation.timing": False,
                "stabiliser.enabled": False,
            }
        )
        log, ctx, wall = cw.run(sc)
        m = cw.metrics(log, ctx, wall)
        assert not log.fallen, m["fall_reason"]
        L = np.asarray(m["step_lengths_measured"])[:4]
        assert len(L) == 4
        out[gain] = (L - 0.25, m["footstep_placement_error_mm"][5][0])
        if gain > 0:
            assert np.nanmax(np.abs(log.sole_correction)) < 0.02  # inside its bound
    short, drift = out[0.0]
    exact, drift1 = out[1.0]
    assert short.mean() < -0.0015  # with the ground finder's late descent: -2.2 mm
    assert np.all(np.abs(exact) < 0.003)
    # with the ground finder's late descent: -9.7 mm without, +8.8 mm with the correction
    assert drift < -8.0 and abs(drift1) < 10.0


class _OnlyTheInterface:
    """Forwards to a simulator only what :class:`WalkingSimulator` declares."""

    def __init__(self, sim) -> None:
        from robust_mpc.physics.interface import WalkingSimulator

        self._sim = sim
        self._allowed = {
            n for n in dir(WalkingSimulator) if not n.startswith("_") and n != "register"
        }
        self.used: set[str] = set()

    def __getattr__(self, name: str):
        if name not in self._allowed:
            raise AttributeError(f"the walker used {name!r}, not in WalkingSimulator")
        self.used.add(name)
        return getattr(self._sim, name)


@pytest.mark.physics
def test_the_walker_uses_only_the_walking_simulator_interface():
    """A projectile push and 1.6 s of walking through a proxy that refuses everything the
    protocol does not declare; the walk is the same as with the simulator itself."""
    pytest.importorskip("mujoco")
    from robust_mpc.locomotion import ProjectilePush
    from robust_mpc.problems import coman_walk as cw

    sc = cw.DEFAULT.with_values(
        {"gait.n_steps": 2, "generator.kind": "preview", "plant.duration": 1.6}
    )
    logs = []
    for proxy in (False, True):
        ctx = cw.build(sc)
        w = ctx.walker
        w.pushes = (ProjectilePush(t_hit=1.2, height=ctx.push_height, speed=3.0),)
        if proxy:
            w.sim = _OnlyTheInterface(ctx.sim)
        logs.append(w.run(sc.plant.duration))
    assert {"measure", "set_targets", "advance", "body_pose", "launch_projectile_at"} <= (
        w.sim.used
    )
    assert logs[1].push["kind"] == "projectile" and "hit_t" in logs[1].push
    np.testing.assert_array_equal(logs[0].com, logs[1].com)
    np.testing.assert_array_equal(logs[0].q_measured, logs[1].q_measured)


def test_stage_errors_of_the_walker_options():
    from robust_mpc.exceptions import ProblemDefinitionError
    from robust_mpc.locomotion import ImpulsePush, ProjectilePush
    from robust_mpc.walking.spec import AdaptationSpec

    with pytest.raises(ProblemDefinitionError, match="one of.*did you mean 'nominal'"):
        AdaptationSpec(reference="nominall")
    with pytest.raises(ProblemDefinitionError, match="ProjectilePush.speed"):
        ProjectilePush(t_hit=1.0, height=0.6, speed=-3.0)
    with pytest.raises(ProblemDefinitionError, match="ProjectilePush.direction"):
        ProjectilePush(t_hit=1.0, height=0.6, direction=(0.0, 0.0))
    with pytest.raises(ProblemDefinitionError, match="ImpulsePush.impulse"):
        ImpulsePush(t=1.0, impulse=(1.0, float("nan"), 0.0))
