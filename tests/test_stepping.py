"""The stepping strategy: footstep and swing time adapted together, crossing-free lateral
steps, the capture-point bound, the heading and lateral path feedback, and (physics) the
final pose of undisturbed walks and the side pushes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion import stages as st
from robust_mpc.walking import spec as ws
from robust_mpc.walking.gait import Side, walking_plan
from robust_mpc.walking.planner import swing_gap
from robust_mpc.walking.spec import AdaptationSpec
from robust_mpc.walking.step_adaptation import (
    adapt_step_and_timing,
    crossing_free_width,
    path_correction,
    swing_clearance,
)
from robust_mpc.walking.support import SoleGeometry

ZC = 0.5
OMEGA = math.sqrt(9.81 / ZC)


@pytest.fixture(scope="module")
def plan():
    return walking_plan(6, step_length=0.25, step_width=0.145)


def _stance_frame(plan, j, point):
    """``point`` (2,) relative to the stance foot of footstep ``j``: (forward, towards the
    swing foot's side)."""
    s = plan.footsteps[j - 1]
    d = np.asarray(point) - np.array(s.pose[:2])
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    return np.array([c * d[0] + sn * d[1], plan.footsteps[j].side.sign * (-sn * d[0] + c * d[1])])


def _adapt(plan, j, err, *, timing, t_frac=0.3, rate=1.0):
    """One call of the stage on footstep ``j`` with the DCM error ``err`` (world) at
    ``t_frac`` of its swing; the model DCM of the nominal gait relative to the stance."""
    ph = plan.swing_phase(j)
    t = ph.t_start + t_frac * ph.duration
    opts = AdaptationSpec(timing=timing, max_rate=rate, deadband=0.0, error_deadband=0.0)
    fs = plan.footstep_array
    if timing:
        stance = np.array(plan.footsteps[j - 1].pose[:2])
        nominal_dcm = 0.5 * (np.array(plan.footsteps[j].pose[:2]) + stance) - stance
        new, _, gap = st.adapt_step_timing(
            plan,
            plan,
            j,
            np.asarray(err, dtype=float),
            dcm_model=0.3 * nominal_dcm,
            t=t,
            phase=ph,
            Ts=0.005,
            omega=OMEGA,
            footsteps_nominal=fs,
            options=opts,
        )
        return new, gap
    new = st.adapt_step(
        plan,
        plan,
        j,
        np.asarray(err, dtype=float),
        time_left=ph.t_end - t,
        omega=OMEGA,
        zc=ZC,
        footsteps_nominal=fs,
        options=opts,
    )
    return new, 0.0


# ------------------------------------------------------------------ side pushes, crossing
@pytest.mark.parametrize("timing", [False, True])
@pytest.mark.parametrize("j", [3, 4])  # a left and a right swing
@pytest.mark.parametrize("push", [-1.0, 1.0])  # towards -y (right) and +y (left)
@pytest.mark.parametrize("size", [0.01, 0.03, 0.08])
def test_a_side_push_moves_the_next_footstep_its_way_never_across_the_stance_foot(
    plan, timing, j, push, size
):
    new, _ = _adapt(plan, j, [0.0, push * size], timing=timing)
    before = np.array(plan.footsteps[j].pose[:2])
    after = np.array(new.footsteps[j].pose[:2])
    assert (after[1] - before[1]) * push > 0.0  # towards the side pushed
    lateral = _stance_frame(new, j, after)[1]
    wmin = crossing_free_width(0.0, sole_width=plan.sole.width, clearance=0.01)
    assert lateral >= wmin - 1e-9  # on its own side, the soles 1 cm apart at least
    gap = swing_gap(new.footsteps[j - 2], new.footsteps[j - 1], new.footsteps[j], plan.sole)
    assert gap >= 0.01 - 1e-9


def test_a_push_towards_the_stance_foot_stops_at_the_crossing_free_width(plan):
    j = 3
    inwards = -plan.footsteps[j].side.sign
    for timing in (False, True):
        new, _ = _adapt(plan, j, [0.0, inwards * 0.2], timing=timing)
        lateral = _stance_frame(new, j, new.footsteps[j].pose[:2])[1]
        assert lateral == pytest.approx(AdaptationSpec().min_step_width, abs=1e-9)


def test_a_turned_adapted_step_is_moved_out_of_the_stance_sole():
    """A step whose sole is turned towards the stance foot: the swing would sweep within
    the clearance of the stance sole, so the footstep goes outwards until it does not."""
    plan = walking_plan(6, step_length=0.25, step_width=0.145)
    j = 3
    turned = plan.with_poses({j: (plan.footsteps[j].x, plan.footsteps[j].y, -0.6)})
    opts = AdaptationSpec()
    target = np.array(turned.footsteps[j - 1].pose[:2]) + np.array([0.2, 0.12])
    stance = turned.footsteps[j - 1]
    safe = st.crossing_safe(turned, j, target, options=opts)
    moved = turned.with_footstep(j, x=float(safe[0]), y=float(safe[1]))
    gap = swing_gap(moved.footsteps[j - 2], stance, moved.footsteps[j], plan.sole)
    assert gap >= opts.clearance - 1e-9
    assert safe[1] > target[1]  # outwards (footstep 3 is a left one)


def test_the_vectorised_swing_clearance_equals_the_planner_swing_gap():
    from robust_mpc.walking.gait import Footstep

    sole = SoleGeometry()
    box = (-sole.heel, sole.toe, -0.5 * sole.width, 0.5 * sole.width)
    rng = np.random.default_rng(3)
    for _ in range(60):
        a = Footstep(*rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.5, 0.5), Side.LEFT)
        b = Footstep(0.0, 0.0, rng.uniform(-0.5, 0.5), Side.RIGHT)
        c = Footstep(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.5, 0.5), Side.LEFT)
        g1 = swing_gap(a, b, c, sole)
        g2 = swing_clearance(a.pose, b.pose, c.pose, sole_box=box, samples=21)
        assert (g1 > 0) == (g2 > 0)
        if g1 > 0:
            assert g2 == pytest.approx(g1, abs=1e-12)


# ------------------------------------------------------------------ timing, capture bound
KW = {
    "time_left": 0.3,
    "time_reference": 0.3,
    "time_bounds": (0.12, 0.3),
    "omega": OMEGA,
    "step_box": (-0.15, 0.4, 0.11, 0.3),
    "capture_box": (-0.06, 0.12, -0.04, 0.04),
    "timing_weight": 0.5,
    "offset_weight": 10.0,
    "swing_duration": 0.45,
}
RN = np.array([0.03, 0.02])
FN = np.array([0.25, 0.145])


def test_undisturbed_the_nominal_step_and_timing_are_kept(plan):
    res = adapt_step_and_timing(RN, RN, FN, **KW)
    np.testing.assert_allclose(res.step, FN, atol=1e-12)
    assert res.time_left == pytest.approx(0.3, abs=1e-12)
    assert res.capture_gap == 0.0
    j = 3
    new, gap = _adapt(plan, j, [0.0, 0.0], timing=True)
    assert new is plan and gap == 0.0


@pytest.mark.parametrize("size", [0.03, 0.06, 0.1])
def test_a_large_forward_dcm_error_shortens_the_swing_and_lengthens_the_step(size):
    res = adapt_step_and_timing(RN + [size, 0.0], RN, FN, **KW)
    assert res.time_left < 0.3 - 0.02
    assert res.step[0] > FN[0] + 0.05
    small = adapt_step_and_timing(RN + [0.5 * size, 0.0], RN, FN, **KW)
    assert small.time_left > res.time_left  # the bigger error, the earlier the step


def test_the_stage_shortens_the_swing_for_a_large_error_at_two_ticks_per_tick(plan):
    j = 3
    ph = plan.swing_phase(j)
    new, _ = _adapt(plan, j, [0.08, 0.0], timing=True)
    assert new.swing_phase(j).duration == pytest.approx(ph.duration - 0.01, abs=1e-9)
    later = new.swing_phase(j + 1)  # the rest of the plan moves with the touch-down
    assert later.t_start == pytest.approx(plan.swing_phase(j + 1).t_start - 0.01, abs=1e-9)


def test_a_shortened_swing_never_recedes_at_the_freeze_bound(plan):
    """A forward DCM error growing by 1 m/s from a tenth of the swing on (a push): the
    touch-down comes earlier and then stays, tick after tick, until the swing freezes; it
    never moves later (the dead band on the timing change once moved it a tick later every
    tick while the wanted time sat at the freeze bound: the swing went back to its nominal
    length and the foot hovered)."""
    j = 3
    opts = AdaptationSpec(timing=True, max_rate=1.0, deadband=0.0, error_deadband=0.0)
    p = c = plan
    ph0 = plan.swing_phase(j)
    t, ends = ph0.t_start + 0.085, []
    for _ in range(200):
        ph = c.swing_phase(j)
        if t + opts.freeze_time >= ph.t_end:
            break
        elapsed = t - ph0.t_start
        p, c, _ = st.adapt_step_timing(
            p,
            c,
            j,
            np.array([0.04 + (elapsed - 0.085), 0.0]),
            dcm_model=np.array([0.045 + 0.4 * (elapsed - 0.085), 0.0]),
            t=t,
            phase=ph,
            Ts=0.005,
            omega=OMEGA,
            footsteps_nominal=plan.footstep_array,
            options=opts,
        )
        ends.append(c.swing_phase(j).t_end)
        t += 0.005
    assert 5 < len(ends) < 200, "the swing never froze"
    assert np.all(np.diff(ends) <= 1e-9), np.diff(ends).max()
    assert ends[-1] < ph0.t_end - 0.1


def test_the_capture_bound_holds_when_it_can_and_reports_the_gap_when_not():
    # reachable: the DCM offset at touch-down lies in the next sole's bound for some ZMP
    res = adapt_step_and_timing(RN + [0.04, 0.01], RN, FN, **KW)
    assert res.capture_gap == 0.0
    tau = math.exp(OMEGA * res.time_left)
    bn = RN * math.exp(OMEGA * 0.3) - FN
    dev = np.asarray(res.dcm_offset) - bn
    cap = np.array(KW["capture_box"]).reshape(2, 2)
    assert np.all(dev >= cap[:, 0] - 1e-9) and np.all(dev <= cap[:, 1] + 1e-9)
    assert tau > 1.0
    # beyond reach (towards the stance foot, past the crossing-free width): a gap, the
    # narrowest step and the earliest touch-down
    far = adapt_step_and_timing(RN + [0.0, -0.08], RN, FN, **KW)
    assert far.capture_gap > 0.0
    assert far.step[1] == pytest.approx(0.11)
    assert far.time_left == pytest.approx(0.12)
    # the stance sole's ZMP range widens the bound: the same error becomes capturable
    wide = adapt_step_and_timing(
        RN + [0.0, -0.08], RN, FN, stance_box=(-0.06, 0.12, -0.04, 0.04), **KW
    )
    assert wide.capture_gap < far.capture_gap


# ------------------------------------------------------------------ path feedback
def test_the_path_correction_lands_the_drifted_robot_on_the_nominal_footsteps(plan):
    fs = plan.footstep_array
    j = 4
    # the robot stands 2 cm left, 1 cm back and turned 2 deg from the planned stance foot
    P = fs[j - 1]
    stance = (P[0] - 0.01, P[1] + 0.02, P[2] + math.radians(2.0))
    out = path_correction(fs, fs, j, stance_measured=stance, gain=1.0, max_shift=1.0, max_turn=1.0)
    np.testing.assert_array_equal(out[:j], fs[:j])
    # where the robot lands: the commanded footsteps through the drift D = M P^-1
    d = math.radians(2.0)
    c, s = math.cos(d), math.sin(d)
    t = np.array(stance[:2]) - np.array([c * P[0] - s * P[1], s * P[0] + c * P[1]])
    for i in range(j, len(fs)):
        real = np.array([c * out[i, 0] - s * out[i, 1], s * out[i, 0] + c * out[i, 1]]) + t
        np.testing.assert_allclose(real, fs[i, :2], atol=1e-12) if i == j else None
        assert out[i, 2] + d == pytest.approx(fs[i, 2], abs=1e-12)
    # step lengths are kept (a rigid motion of the rest of the plan)
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(out[j:, :2], axis=0), axis=1),
        np.linalg.norm(np.diff(fs[j:, :2], axis=0), axis=1),
        atol=1e-12,
    )
    small = path_correction(
        fs, fs, j, stance_measured=stance, gain=1.0, max_shift=0.005, max_turn=0.01
    )
    assert np.linalg.norm(small[j, :2] - fs[j, :2]) <= 0.005 + 1e-12
    assert abs(small[j, 2] - fs[j, 2]) <= 0.01 + 1e-12


def test_the_path_feedback_stage_moves_the_plan_at_lift_off(plan):
    j = 3
    fs = plan.footstep_array
    P = fs[j - 1]
    moved = st.path_feedback(
        plan,
        j,
        (np.array([P[0], P[1] + 0.01]), float(P[2])),
        footsteps_nominal=fs,
        options=AdaptationSpec(path_gain=1.0),
    )
    np.testing.assert_allclose(moved.footstep_array[j:, 1], fs[j:, 1] - 0.01, atol=1e-12)
    np.testing.assert_allclose(moved.footstep_array[:j], fs[:j], atol=0)


# ------------------------------------------------------------------ plan timing
def test_a_swing_duration_moves_the_later_phases_and_is_validated(plan):
    new = plan.with_swing_duration(3, 0.35)
    assert new.swing_duration(3) == pytest.approx(0.35)
    assert new.swing_duration(4) == pytest.approx(plan.timing.single_support)
    assert new.duration == pytest.approx(plan.duration - 0.1)
    assert new.swing_phase(5).t_start == pytest.approx(plan.swing_phase(5).t_start - 0.1)
    with pytest.raises(ProblemDefinitionError, match=r"swing duration must be"):
        plan.with_swing_duration(3, 0.0)
    with pytest.raises(ProblemDefinitionError, match=r"footstep index must be an integer in"):
        plan.with_swing_duration(1, 0.3)
    import dataclasses

    with pytest.raises(ProblemDefinitionError, match=r"swing_durations must give one duration"):
        dataclasses.replace(plan, swing_durations=(0.3,))


def test_a_double_support_duration_moves_the_later_phases_and_holds_the_zmp_sideways(plan):
    """A lengthened double support: the later phases move with its end, the ZMP reference
    moves forward in its first nominal double-support time and sideways in its last one
    (it stays on the foot that lifts off next meanwhile)."""
    ds = plan.timing.double_support
    new = plan.with_double_support_duration(4, 0.5)
    assert new.double_support_duration(4) == pytest.approx(0.5)
    assert new.double_support_duration(5) == pytest.approx(ds)
    assert new.swing_phase(4).t_start == pytest.approx(plan.swing_phase(4).t_start + 0.5 - ds)
    assert new.duration == pytest.approx(plan.duration + 0.5 - ds)
    t0 = plan.swing_phase(3).t_end  # the double support before the swing to footstep 4
    lift, stance = plan.footsteps[2], plan.footsteps[3]
    mid = new.zmp_reference(t0 + 0.25)
    assert mid[0] == pytest.approx(stance.x, abs=1e-9)  # forward: on the stance foot
    assert mid[1] == pytest.approx(lift.y, abs=1e-9)  # sideways: on the lifting foot
    np.testing.assert_allclose(new.zmp_reference(t0 + 0.5 - 1e-9), stance.pose[:2], atol=1e-6)
    np.testing.assert_allclose(  # before and after it the plan is the nominal one, shifted
        new.zmp_reference(new.swing_phase(4).t_start + 0.1),
        plan.zmp_reference(plan.swing_phase(4).t_start + 0.1),
        atol=1e-12,
    )
    first = new.zmp_reference(t0 + 0.01)
    assert first[1] == pytest.approx(lift.y, abs=1e-9) and first[0] < stance.x
    with pytest.raises(ProblemDefinitionError, match=r"double-support duration must be"):
        plan.with_double_support_duration(4, 0.0)
    with pytest.raises(ProblemDefinitionError, match=r"footstep index must be an integer in"):
        plan.with_double_support_duration(1, 0.3)


def _double_support_state(plan, j, lateral):
    """A walk state in the double support before the swing to footstep ``j``, the model
    DCM over the stance foot, the measured one ``lateral`` [m] from it towards the foot
    that lifts off; returns ``(state, phase, t, xi)`` (the stage reads only the model
    state and the plan)."""
    import dataclasses

    ph = next(p for p in plan.phases if p.label == "double" and p.contacts[1] == j - 1)
    stance = np.array(plan.footsteps[j - 1].pose[:2])
    X = np.zeros((2, 3))
    X[:, 0] = stance + [0.03, 0.0]
    required = [
        f.name
        for f in dataclasses.fields(st.WalkState)
        if f.init and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    state = st.WalkState(**dict.fromkeys(required))
    state.X, state.vm_filt, state.plan, state.plan_committed = X, np.zeros(2), plan, plan
    side = math.copysign(1.0, plan.footsteps[j - 2].y - stance[1])
    return state, ph, ph.t_end - 0.005, X[:, 0] + [0.0, side * lateral]


@pytest.mark.parametrize("j", [4, 5])  # a right and a left stance
def test_the_lift_off_waits_while_the_next_step_cannot_capture_sideways(plan, j):
    opts = AdaptationSpec(double_support_timing=True, max_double_support=0.6)
    kw = {"Ts": 0.005, "omega": OMEGA, "options": opts}
    # undisturbed: the nominal timing
    state, ph, t, xi = _double_support_state(plan, j, 0.0)
    st.hold_double_support(state, phase=ph, t=t, xi=xi, **kw)
    assert state.plan is plan
    # the DCM 8 cm from the stance foot towards the lifting one: the step cannot catch it,
    # the double support is lengthened
    state, ph, t, xi = _double_support_state(plan, j, 0.08)
    st.hold_double_support(state, phase=ph, t=t, xi=xi, **kw)
    assert state.plan.double_support_duration(j) == pytest.approx(0.6)
    held = state.plan
    ph2 = held.phases[ph.index]
    t2 = t + 0.1
    # the gap shrinks: still waiting
    closer = state.X[:, 0] + 0.9 * (xi - state.X[:, 0])
    st.hold_double_support(state, phase=ph2, t=t2, xi=closer, **kw)
    assert state.plan is held
    # the DCM back over the stance sole: the ZMP moves to the stance foot in a nominal
    # double support from now
    back = state.X[:, 0].copy()
    st.hold_double_support(state, phase=state.plan.phases[ph.index], t=t2, xi=back, **kw)
    assert state.plan.double_support_duration(j) == pytest.approx(
        t2 - ph.t_start + plan.timing.double_support
    )
    # disabled: never
    state, ph, t, xi = _double_support_state(plan, j, 0.08)
    st.hold_double_support(
        state, phase=ph, t=t, xi=xi, Ts=0.005, omega=OMEGA, options=AdaptationSpec()
    )
    assert state.plan is plan


# ------------------------------------------------------------------ spec validation
@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"timing": "yes"}, r"adaptation.timing"),
        ({"min_swing_duration": 0.0}, r"adaptation.min_swing_duration"),
        ({"max_swing_duration": 5.0}, r"adaptation.max_swing_duration"),
        ({"timing_weight": 0.0}, r"adaptation.timing_weight"),
        ({"offset_weight": -1.0}, r"adaptation.offset_weight"),
        ({"capture_margin": 0.2}, r"adaptation.capture_margin"),
        ({"clearance": -0.01}, r"adaptation.clearance"),
        ({"path_feedback": 1.5}, r"adaptation.path_feedback"),
        ({"path_gain": 0.0}, r"adaptation.path_gain"),
        ({"path_max_shift": 1.0}, r"adaptation.path_max_shift"),
        ({"path_max_turn": -0.1}, r"adaptation.path_max_turn"),
        ({"double_support_timing": "yes"}, r"adaptation.double_support_timing"),
        ({"max_double_support": -0.1}, r"adaptation.max_double_support"),
    ],
)
def test_the_new_adaptation_fields_are_validated(values, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        ws.AdaptationSpec(**values)


# ------------------------------------------------------------------ physics
@pytest.mark.physics
@pytest.mark.parametrize("direction", [90.0, -90.0])
def test_a_side_push_in_the_loop_moves_the_next_footstep_its_way(direction):
    """A 4 N s impulse from the side in the swing of footstep 5 (2.45-2.9 s): that
    footstep moves towards the side pushed (at least 5 mm more than in the same walk
    without the push, whose path feedback moves it too), the soles stay apart
    (crossing-free), no fall."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    values = {"gait.n_steps": 6, "plant.duration": 3.6}
    sc = cw.DEFAULT.with_values(
        {
            **values,
            "push.time": 2.5,
            "push.kind": "impulse",
            "push.impulse": 4.0,
            "push.direction_deg": direction,
        }
    )
    log, ctx, wall = cw.run(sc)
    assert not log.fallen, log.fall_reason
    m = cw.metrics(log, ctx, wall)
    calm, _, _ = cw.run(cw.DEFAULT.with_values({**values, "push.kind": "none"}))
    dy = log.footsteps[5, 1] - calm.footsteps[5, 1]
    assert dy * math.copysign(1.0, math.sin(math.radians(direction))) > 0.005
    assert m["adapted_sole_gap_min_mm"] >= 10.0 - 1e-6


@pytest.mark.physics
@pytest.mark.parametrize(
    "values",
    [
        {"gait.n_steps": 6},
        {"gait.n_steps": 6, "gait.step_length": 0.3, "gait.step_cycle": 0.7},
    ],
)
def test_an_undisturbed_walk_ends_on_the_planned_final_pose(values):
    """Within 3 cm and 2 deg of the plan's final pose (the centre of the last two
    footsteps of the nominal plan), the timing nominal."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    sc = cw.DEFAULT.with_values({"push.kind": "none", **values})
    log, ctx, wall = cw.run(sc)
    m = cw.metrics(log, ctx, wall)
    assert not log.fallen, log.fall_reason
    assert m["final_position_error_m"] < 0.03
    assert abs(m["final_heading_error_deg"]) < 2.0
    assert m["swing_duration_change_max_ms"] < 20.0
