"""The walker's stages (robust_mpc.locomotion.stages, .ik, .swing) on synthetic inputs,
without a physics engine."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion import stages as st
from robust_mpc.locomotion.options import ImpulsePush, ProjectilePush
from robust_mpc.locomotion.swing import SwingReplanner
from robust_mpc.walking.gait import walking_plan
from robust_mpc.walking.spec import AdaptationSpec, AnkleSpec, FeedbackSpec

ZC = 0.5
OMEGA = math.sqrt(9.81 / ZC)
WIDE = {
    "max_step_length": 2.0,
    "min_step_length": -2.0,
    "min_step_width": 0.0,
    "max_step_width": 2.0,
}


@pytest.fixture(scope="module")
def plan():
    return walking_plan(6, step_length=0.25, step_width=0.145)


def _swing_of(plan, j: int):
    ph = plan.swing_phase(j)
    assert ph.swing is not None and ph.swing[1] == j
    return ph


# ---------------------------------------------------------------- feedback, measurement
def test_feedback_with_gain_one_resets_the_state_to_the_measurement_and_zero_keeps_it():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(2, 3))
    com, vel = rng.normal(size=3), rng.normal(size=2)
    Y = st.feedback(X, com, vel, FeedbackSpec(position_gain=1.0, velocity_gain=1.0))
    np.testing.assert_allclose(Y[:, 0], com[:2], atol=1e-15)
    np.testing.assert_allclose(Y[:, 1], vel, atol=1e-15)
    np.testing.assert_array_equal(Y[:, 2], X[:, 2])
    np.testing.assert_array_equal(st.feedback(X, com, vel, FeedbackSpec()), X)
    half = st.feedback(X, com, vel, FeedbackSpec(position_gain=0.5))
    np.testing.assert_allclose(half[:, 0], 0.5 * (X[:, 0] + com[:2]), atol=1e-15)


def test_velocity_filter_is_a_first_order_low_pass_of_both_velocities():
    alpha = 0.005 / (0.03 + 0.005)
    v, vm = np.zeros(2), np.zeros(2)
    for _ in range(200):  # 1 s = 33 time constants
        v, vm = st.filter_velocities(v, vm, np.array([0.3, -0.1]), np.array([0.2, 0.0]), alpha)
    np.testing.assert_allclose(v, [0.3, -0.1], atol=1e-12)
    np.testing.assert_allclose(vm, [0.2, 0.0], atol=1e-12)
    v1, _ = st.filter_velocities(np.zeros(2), np.zeros(2), np.ones(2), np.ones(2), alpha)
    np.testing.assert_allclose(v1, alpha)


@pytest.mark.parametrize(
    "meas, reason",
    [
        (dict(other_contact=True, base_height=0.45, base_tilt=0.0), "contact other"),
        (dict(other_contact=False, base_height=0.2, base_tilt=0.0), "base too low"),
        (dict(other_contact=False, base_height=0.45, base_tilt=1.0), "base tilted"),
        (dict(other_contact=False, base_height=0.45, base_tilt=0.1), ""),
    ],
)
def test_fall_reason_names_the_first_failed_criterion(meas, reason):
    got = st.fall_reason(SimpleNamespace(**meas), fall_height=0.3, fall_tilt=0.8)
    assert got.startswith(reason) and bool(got) == bool(reason)


def test_dcm_and_model_step():
    xi = st.dcm(np.array([0.1, 0.2, 0.5]), np.array([0.3, -0.4]), OMEGA)
    np.testing.assert_allclose(xi, [0.1 + 0.3 / OMEGA, 0.2 - 0.4 / OMEGA])
    Ts = 0.005
    Ad = np.array([[1, Ts, Ts**2 / 2], [0, 1, Ts], [0, 0, 1]])
    Bd = np.array([[Ts**3 / 6], [Ts**2 / 2], [Ts]])
    X = np.array([[0.1, 0.2, 0.3], [-0.1, 0.0, 0.5]])
    u = np.array([2.0, -1.0])
    Y = st.model_step(X, u, Ad, Bd)
    for i in range(2):
        np.testing.assert_allclose(Y[i], Ad @ X[i] + Bd[:, 0] * u[i], atol=1e-15)


# ---------------------------------------------------------------- step adaptation
def test_a_forward_dcm_error_moves_the_next_footstep_forward_by_exp_omega_t(plan):
    j = 3
    ph = _swing_of(plan, j)
    T = 0.3
    opts = AdaptationSpec(deadband=0.01, max_rate=1.0, **WIDE)
    err = np.array([0.02, 0.0])
    fs = plan.footstep_array
    new = st.adapt_step(
        plan, plan, j, err, time_left=T, omega=OMEGA, zc=ZC, footsteps_nominal=fs, options=opts
    )
    move = new.footstep_array - fs
    expected = math.exp(OMEGA * T) * 0.02 - 0.01  # beyond the soft dead band
    assert expected > 0.02
    assert move[j, 0] == pytest.approx(expected, abs=1e-12)
    assert move[j, 1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(move[:j], 0.0, atol=1e-12)
    np.testing.assert_allclose(move[j + 1 :, 0], expected, atol=1e-12)  # shift_following
    assert ph.t_end - ph.t_start > T


def test_step_adaptation_respects_dead_band_limits_rate_and_freeze_time(plan):
    j = 3
    fs = plan.footstep_array
    kw = dict(omega=OMEGA, zc=ZC, footsteps_nominal=fs)
    small = np.array([0.001, 0.0])  # exp(omega T) * 1 mm < 1 cm dead band
    assert (
        st.adapt_step(
            plan, plan, j, small, time_left=0.3, options=AdaptationSpec(max_rate=1.0), **kw
        )
        is plan
    )
    big = np.array([0.5, 0.0])
    lim = AdaptationSpec(max_rate=1.0)  # max step length 0.40 in the stance frame
    new = st.adapt_step(plan, plan, j, big, time_left=0.3, options=lim, **kw)
    assert new.footsteps[j].x - new.footsteps[j - 1].x == pytest.approx(0.40, abs=1e-12)
    rate = AdaptationSpec(max_rate=0.01, **WIDE)
    new = st.adapt_step(plan, plan, j, big, time_left=0.3, options=rate, **kw)
    assert new.footsteps[j].x - fs[j, 0] == pytest.approx(0.01, abs=1e-12)
    frozen = AdaptationSpec(max_rate=1.0, freeze_time=0.12)
    assert st.adapt_step(plan, plan, j, big, time_left=0.1, options=frozen, **kw) is plan
    off = AdaptationSpec(enabled=False)
    assert st.adapt_step(plan, plan, j, big, time_left=0.3, options=off, **kw) is plan
    lat = AdaptationSpec(max_rate=1.0, lateral=False, **WIDE)
    new = st.adapt_step(plan, plan, j, np.array([0.0, 0.5]), time_left=0.3, options=lat, **kw)
    assert new is plan  # the lateral part is dropped: nothing left to move


def test_a_misspelled_adaptation_reference_raises_naming_the_choices():
    with pytest.raises(ProblemDefinitionError, match="relative"):
        AdaptationSpec(reference="relativ")
    with pytest.raises(ProblemDefinitionError, match="'model'"):
        st.dcm_error(
            "world",
            xi=np.zeros(2),
            xi_nominal=np.zeros(2),
            X=np.zeros((2, 3)),
            vm_filt=np.zeros(2),
            omega=OMEGA,
            stance_measured=np.zeros(2),
            stance_yaw_measured=None,
            stance_planned=(0.0, 0.0, 0.0),
            stance_nominal=np.zeros(2),
        )


def test_relative_dcm_error_ignores_a_world_offset_of_the_real_feet_the_model_one_does_not():
    """The robot walks 3 cm behind the plan (feet and COM): no dynamic error relative to the
    stance sole, a 3 cm error in the world."""
    X = np.array([[0.10, 0.30, 0.0], [0.05, -0.10, 0.0]])
    vm = X[:, 1].copy()
    shift = np.array([-0.03, 0.0])
    xi = X[:, 0] + vm / OMEGA + shift
    kw = dict(
        xi=xi,
        xi_nominal=np.zeros(2),
        X=X,
        vm_filt=vm,
        omega=OMEGA,
        stance_measured=np.array([0.0, 0.07]) + shift,
        stance_yaw_measured=0.0,
        stance_planned=(0.0, 0.07, 0.0),
        stance_nominal=np.array([0.0, 0.07]),
    )
    np.testing.assert_allclose(st.dcm_error("relative", **kw), 0.0, atol=1e-15)
    np.testing.assert_allclose(st.dcm_error("model", **kw), shift, atol=1e-15)
    # a measured sole turned by 0.1 rad: the measured vector is turned back
    kw2 = {**kw, "stance_yaw_measured": -0.1, "stance_measured": np.array([0.0, 0.07])}
    kw2["xi"] = np.array([0.0, 0.07]) + 0.1 * np.array([math.cos(-0.1), math.sin(-0.1)])
    kw2["X"] = np.array([[0.1, 0.0, 0.0], [0.07, 0.0, 0.0]])
    kw2["vm_filt"] = np.zeros(2)
    np.testing.assert_allclose(st.dcm_error("relative", **kw2), 0.0, atol=1e-15)


def test_dcm_baseline_learns_the_first_swing_and_subtracts_it_later():
    b = st.DcmBaseline(10)
    e = np.array([0.02, -0.01])
    np.testing.assert_array_equal(b.correct(e, side=0, sample=3, rate=0.3), 0.0)
    np.testing.assert_allclose(b.correct(e + 0.01, side=0, sample=3, rate=0.3), 0.01)
    np.testing.assert_allclose(b.values[0, 3], e + 0.003)
    # samples past the end share the last one; the other foot is separate
    np.testing.assert_array_equal(b.correct(e, side=1, sample=99, rate=0.3), 0.0)
    assert b.seen[1, 9] == 1 and b.seen[1, 3] == 0


def test_adapt_stage_commits_the_plan_at_swing_start_and_records_the_touchdown(plan):
    j = 2
    ph = _swing_of(plan, j)
    state = SimpleNamespace(
        X=np.zeros((2, 3)),
        vm_filt=np.zeros(2),
        plan=plan,
        plan_committed=None,
        current_swing=None,
        baseline=st.DcmBaseline(100),
        touchdowns=[],
        capture_gap_max=0.0,
    )
    stance = plan.footsteps[j - 1]
    xi = np.array(stance.pose[:2]) + np.array([0.03, 0.0])  # DCM 3 cm ahead of the model's
    state.X[:, 0] = stance.pose[:2]
    kw = dict(
        Ts=0.005,
        xi_nominal=np.zeros(2),
        stance_sole=(np.array(stance.pose[:2]), float(stance.yaw)),
        footsteps_nominal=plan.footstep_array,
        options=AdaptationSpec(),
        omega=OMEGA,
        zc=ZC,
    )
    err = st.adapt(state, phase=ph, t=ph.t_start, xi=xi, **kw)
    np.testing.assert_allclose(err, [0.02, 0.0], atol=1e-12)  # 1 cm error dead band
    assert state.current_swing == j and state.plan_committed is plan
    assert state.plan.footsteps[j].x == pytest.approx(plan.footsteps[j].x + 0.01)  # max_rate
    after = next(p for p in plan.phases if p.t_start >= ph.t_end - 1e-9)
    assert after.swing is None
    err = st.adapt(state, phase=after, t=after.t_start, xi=xi, **kw)
    assert np.all(np.isnan(err))
    assert state.current_swing is None
    assert state.touchdowns == [
        (after.t_start, j, state.plan.footsteps[j].x, state.plan.footsteps[j].y)
    ]


# ---------------------------------------------------------------- pushes
class _PushRecorder:
    """Stands in for a simulator: records the push calls it gets."""

    t = 0.0

    def __init__(self) -> None:
        self.calls: list = []

    def apply_impulse(self, body, impulse, *, duration):
        self.calls.append(("impulse", body, tuple(impulse), duration))

    def launch_projectile_at(self, body, *, height, speed, direction, flight_time):
        self.calls.append(("projectile", body, height, speed, tuple(direction), flight_time))
        return {"launch_t": self.t, "launch_position": [0, 0, 0], "launch_velocity": [1, 0, 0],
                "mass": 0.5}  # fmt: skip


def test_pushes_fire_once_when_due():
    sim = _PushRecorder()
    pushes = [ImpulsePush(t=0.1, impulse=(3.0, 0.0, 0.0)), ProjectilePush(t_hit=0.2, height=0.8)]
    done = [False, False]
    fired = []
    for k in range(60):
        sim.t = k * 0.005
        info = st.fire_pushes(sim, pushes, done, sim.t)
        if info:
            fired.append((k, info["kind"]))
    assert fired == [(20, "impulse"), (30, "projectile")]  # 0.2 s - 50 ms flight
    assert sim.calls == [
        ("impulse", "DWYTorso", (3.0, 0.0, 0.0), 0.01),
        ("projectile", "DWYTorso", 0.8, 11.0, (1.0, 0.0), 0.05),
    ]
    assert done == [True, True]


# ---------------------------------------------------------------- swing, ankle
def test_the_swing_stage_reaches_its_moved_target_at_touchdown_with_zero_velocity(plan):
    j, Ts = 3, 0.005
    ph = _swing_of(plan, j)
    f = plan.footsteps[j].side.index
    moved = plan.with_footstep(j, x=plan.footsteps[j].x + 0.05, y=plan.footsteps[j].y + 0.02)
    swing = SwingReplanner()
    k0, k1 = round(ph.t_start / Ts), round(ph.t_end / Ts)
    path = []
    for k in range(k0, k1):
        p = plan if k < (k0 + k1) // 2 else moved  # the target moves mid-swing
        feet = p.feet((k + 1) * Ts)
        cmd = st.swing_commands(swing, p, ph, feet.position, feet.contact, t=k * Ts, Ts=Ts)
        path.append(cmd[f].copy())
        np.testing.assert_array_equal(cmd[1 - f], feet.position[1 - f])  # stance foot: plan
    path = np.array(path)
    target = np.array(moved.footsteps[j].pose[:2])
    np.testing.assert_allclose(path[-1, :2], target, atol=1e-9)
    np.testing.assert_allclose(swing.state[f][1], 0.0, atol=1e-9)  # velocity at touch-down
    # no jump when the target moves (5 cm): the largest tick-to-tick move stays within 30 %
    # of the unmoved swing's (about 1 cm per tick for a 0.5 m stride)
    steps = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
    nominal = np.linalg.norm(np.diff(plan.feet(np.arange(k0, k1) * Ts + Ts).position[:, f, :2],
                                     axis=0), axis=1)  # fmt: skip
    assert steps.max() < 1.3 * nominal.max()


def _meas(cop, forces=(300.0, 0.0)):
    return SimpleNamespace(
        cop=np.asarray(cop, dtype=float),
        foot_forces=np.asarray(forces),
        normal_force=float(sum(forces)),
    )


def test_the_ankle_stage_lifts_the_toe_when_the_cop_is_ahead_of_the_model_zmp():
    from robust_mpc.locomotion.ik import foot_pose

    opts = AnkleSpec(gain=5.0, leak=0.3, max_angle=0.1, margin=0.02)
    box = (-0.07, 0.13, -0.05, 0.05)
    kw = dict(zmp_model=np.array([0.0, 0.07]), stance_pose=(0.0, 0.07, 0.0), sole_box=box)
    kw.update(options=opts, Ts=0.005)
    tilt = st.ankle(np.zeros((2, 2)), stance=0, meas=_meas([0.03, 0.07]), **kw)
    assert tilt[0, 1] == pytest.approx(0.005 * (-5.0 * 0.03))  # pitch
    assert tilt[0, 0] == pytest.approx(0.0)  # no lateral error: no roll
    toe = foot_pose(np.zeros(3), 0.0, *tilt[0])[:3, 0]
    assert toe[2] > 0  # the sole's x axis points up: toe lifted
    # a CoP to the left (outside) rolls the other way; a lightly loaded foot only leaks
    tilt = st.ankle(np.zeros((2, 2)), stance=0, meas=_meas([0.0, 0.09]), **kw)
    assert tilt[0, 0] > 0
    start = np.full((2, 2), 0.05)
    tilt = st.ankle(start, stance=0, meas=_meas([0.03, 0.07], (100.0, 200.0)), **kw)
    np.testing.assert_allclose(tilt, 0.05 * (1 - 0.005 / 0.3))
    big = st.ankle(np.zeros((2, 2)), stance=0, meas=_meas([0.03, 0.07]), **{**kw, "Ts": 10.0})
    assert big[0, 1] == -0.1  # clipped at max_angle
    assert st.stance_foot(True, np.array([True, False])) == 0
    assert st.stance_foot(True, np.array([False, True])) == 1
    assert st.stance_foot(False, np.array([True, True])) is None


# ---------------------------------------------------------------- IK targets, correction
def test_sole_targets_add_the_correction_and_the_tilt():
    from robust_mpc.locomotion.ik import sole_targets

    cmd = np.array([[0.1, 0.07, 0.0], [0.3, -0.07, 0.02]])
    off = np.array([[0.001, -0.002], [0.0, 0.003]])
    tilt = np.array([[0.0, -0.05], [0.02, 0.0]])
    L, R = sole_targets(cmd, np.array([0.0, 0.3]), tilt, off)
    np.testing.assert_allclose(L[:3, 3], [0.101, 0.068, 0.0])
    np.testing.assert_allclose(R[:3, 3], [0.3, -0.067, 0.02])
    assert L[2, 0] > 0  # pitch -0.05 lifts the left toe
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(0.3)


def test_sole_correction_integrates_the_ik_residual_within_its_limit():
    pytest.importorskip("pinocchio")
    import pinocchio as pin

    from robust_mpc.kinematics.ik import WholeBodyIK
    from robust_mpc.locomotion.ik import SoleCorrection
    from robust_mpc.robots import load

    robot = load("coman")
    ik = WholeBodyIK(
        robot.model,
        left_sole=robot.left_sole,
        right_sole=robot.right_sole,
        torso=robot.torso,
        q_nominal=robot.q_nominal,
    )
    q = np.array(robot.q_nominal)
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    soles = [d.oMf[robot.model.getFrameId(n)].translation.copy() for n in ik_sole_names(robot)]
    cmd = np.array(soles) + np.array([[0.004, 0.0, 0.01], [-0.002, 0.001, 0.0]])
    corr = SoleCorrection(ik, gain=0.5, limit=0.0015)
    off = corr.update(q, cmd, np.zeros((2, 2)))
    np.testing.assert_allclose(off, [[0.0015, 0.0], [-0.001, 0.0005]], atol=1e-12)
    off = corr.update(q, cmd, off)
    np.testing.assert_allclose(off, [[0.0015, 0.0], [-0.0015, 0.001]], atol=1e-12)


def ik_sole_names(robot):
    return robot.left_sole, robot.right_sole
