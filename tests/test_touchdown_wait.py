"""The lift-off of a swing waits for the touch-down of the last one (stages.wait_for_touchdown,
GroundFinder.awaiting): the double support is lengthened while the foot that ended its
swing has no contact, the late foot descends, and the paper's push towards the stance foot
in the double support no longer leaves COMAN with both feet off the floor."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion import stages as st
from robust_mpc.locomotion.swing import GroundFinder
from robust_mpc.locomotion.walker import _check_touchdown_wait
from robust_mpc.walking.gait import walking_plan

TS = 0.005


@pytest.fixture(scope="module")
def plan():
    return walking_plan(6, step_length=0.25, step_width=0.145)


def _swing_then_double_support(plan, j, *, grace: float = 0.0, force: float = 0.0):
    """A walk state whose ground finder swung the foot of footstep ``j`` and ended the
    swing at its planned touch-down with the normal force ``force`` [N] on it; returns
    ``(state, the double support after that swing)``."""
    required = [
        f.name
        for f in dataclasses.fields(st.WalkState)
        if f.init and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    state = st.WalkState(**dict.fromkeys(required))
    state.plan = state.plan_committed = plan
    state.ground = GroundFinder(grace=grace)
    sw = next(p for p in plan.phases if p.swing is not None and p.swing[1] == j)
    foot = plan.footsteps[j].side.index
    cmd = np.zeros((2, 3))
    for k in range(int(round((sw.t_end - sw.t_start) / TS)) + 1):
        t = sw.t_start + k * TS
        forces = np.full(2, 300.0)
        forces[foot] = force if t + TS >= sw.t_end else 0.0
        state.ground.commands(
            cmd,
            swing_foot=foot if t < sw.t_end - 1e-9 else None,
            target=plan.footsteps[j].pose,
            t_lift=sw.t_start,
            t_touchdown=sw.t_end,
            forces=forces,
            t=t,
            Ts=TS,
        )
    ds = next(p for p in plan.phases if p.label == "double" and p.contacts[1] == j)
    return state, ds, foot


@pytest.mark.parametrize("j", [3, 4])  # a left and a right foot
def test_a_late_foot_holds_the_lift_off_until_it_touches_down(plan, j):
    state, ds, foot = _swing_then_double_support(plan, j)
    nominal = plan.timing.double_support
    assert state.ground.awaiting(foot, ds.t_start, 0.0)
    assert not state.ground.awaiting(1 - foot, ds.t_start, 0.0)  # not the foot that swung
    forces = np.full(2, 300.0)
    forces[foot] = 0.0
    t = ds.t_start + 0.05
    assert st.wait_for_touchdown(state, phase=ds, t=t, Ts=TS, forces=forces, max_wait=0.2)
    held = state.plan
    assert held.double_support_duration(j + 1) == pytest.approx(0.05 + TS + nominal)
    # the ZMP reference stays on the old stance foot while the lift-off waits
    ph = held.phases[ds.index]
    old = np.array(plan.footsteps[j - 1].pose[:2])
    assert np.allclose(ph.zmp_start, old) and ph.t_end == pytest.approx(
        ds.t_start + 0.055 + nominal
    )
    # never beyond the longest wait
    assert st.wait_for_touchdown(
        state, phase=ph, t=ds.t_start + 0.5, Ts=TS, forces=forces, max_wait=0.2
    )
    assert state.plan.double_support_duration(j + 1) == pytest.approx(nominal + 0.2)
    capped = state.plan
    assert not st.wait_for_touchdown(
        state, phase=capped.phases[ds.index], t=ds.t_start + 0.6, Ts=TS, forces=forces, max_wait=0.2
    )
    assert state.plan is capped
    # the contact: no more waiting, the plan is left as it is
    forces[foot] = 150.0
    assert not st.wait_for_touchdown(
        state, phase=capped.phases[ds.index], t=ds.t_start + 0.1, Ts=TS, forces=forces, max_wait=0.2
    )


def test_a_foot_on_the_ground_at_the_end_of_its_swing_keeps_the_clock(plan):
    state, ds, foot = _swing_then_double_support(plan, 3, force=200.0)
    assert not state.ground.awaiting(foot, ds.t_start, 200.0)
    forces = np.full(2, 200.0)
    assert not st.wait_for_touchdown(
        state, phase=ds, t=ds.t_start, Ts=TS, forces=forces, max_wait=0.2
    )
    assert state.plan is plan


def test_no_wait_when_off_or_outside_a_double_support(plan):
    state, ds, foot = _swing_then_double_support(plan, 3)
    forces = np.zeros(2)
    assert not st.wait_for_touchdown(
        state, phase=ds, t=ds.t_start, Ts=TS, forces=forces, max_wait=0.0
    )
    single = plan.phases[ds.index + 1]
    assert single.swing is not None
    assert not st.wait_for_touchdown(
        state, phase=single, t=single.t_start, Ts=TS, forces=forces, max_wait=0.2
    )
    assert state.plan is plan


def test_a_late_foot_descends_from_the_end_of_its_swing_until_contact(plan):
    """The ground finder of a walker with the wait (grace 0): the command of a foot still
    in the air after its swing goes down at the descent speed; with no grace set (the
    clock alone) it stays on the expected ground."""
    for grace, sinks in ((0.0, True), (math.inf, False)):
        state, ds, foot = _swing_then_double_support(plan, 3, grace=grace)
        g = state.ground
        z = []
        for k in range(10):
            out = g.commands(
                np.zeros((2, 3)),
                swing_foot=None,
                target=None,
                t_lift=ds.t_start,
                t_touchdown=ds.t_end,
                forces=np.array([300.0, 300.0]) * (np.arange(2) != foot),
                t=ds.t_start + k * TS,
                Ts=TS,
            )
            z.append(out[foot, 2])
        if sinks:
            assert z[-1] == pytest.approx(z[0] - 9 * g.descent_speed * TS)
        else:
            assert np.allclose(z, z[0])


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (-0.1, "touchdown_wait must be a finite time"),
        (math.inf, "finite time"),
        (math.nan, "finite time"),
        ("0.2", "must be a number"),
        (True, "must be a number"),
    ],
)
def test_the_walker_refuses_a_bad_touchdown_wait(value, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        _check_touchdown_wait(value)


def test_the_spec_field_is_validated():
    from robust_mpc.walking.spec import WalkSpec

    assert WalkSpec().gait.touchdown_wait == 0.0
    with pytest.raises(ProblemDefinitionError, match=r"gait.touchdown_wait"):
        WalkSpec().with_values({"gait.touchdown_wait": -0.1})
    with pytest.raises(ProblemDefinitionError, match=r"gait.touchdown_wait"):
        WalkSpec().with_values({"gait.touchdown_wait": 3.0})


@pytest.mark.physics
def test_with_the_wait_the_paper_push_towards_the_stance_foot_in_the_double_support_walks():
    """The paper's ball (5.5 N s) from the right in the double support before a left
    stance rolls COMAN over the outer edge of its left sole. With the clock alone (the
    default) both feet leave the floor and the walk falls at 6.5 s; with the touch-down
    wait and the roll's part of the swing tilt (docs/stepping.md) it walks on. The push
    follows the walk: it arrives in the double support of the plan as the waits moved it,
    and the walk runs to the end of that plan."""
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    values = {"push.phase": "double-support", "push.direction_deg": 90.0}
    sc = WalkSpec().with_values({**values, "gait.touchdown_wait": 0.05, "ik.swing_roll_gain": 1.0})
    log, ctx, wall = coman_walk.run(sc)
    m = coman_walk.metrics(log, ctx, wall)
    assert m["push"]["hit_momentum"][1] == pytest.approx(5.5, rel=0.02)
    assert not m["fallen"], (m["fall_time"], m["fall_reason"])
    assert m["steps_walked"] >= ctx.spec.gait.n_steps
    assert m["final_position_error_m"] < 0.03
    plan, plan0 = ctx.walker.plan, ctx.walker.plan0
    assert plan.duration > plan0.duration + 0.1  # the waits lengthened the walk
    assert log.t[-1] == pytest.approx(plan.duration - sc.generator.Ts, abs=0.011)
    hit = m["push"]["hit_t"]
    point = sc.push.phase_point(plan0)
    assert point is not None and point[1] == "double"
    ds = plan.phases[plan.swing_phase(point[0]).index - 1]
    assert ds.label == "double" and ds.t_start < hit < ds.t_end
    assert hit > sc.push.arrival_time(plan0) + 0.1  # not the initial plan's instant
    # the clock alone: the same push fells it
    log0, ctx0, wall0 = coman_walk.run(WalkSpec().with_values(values))
    assert log0.fallen


def test_a_push_at_a_phase_follows_the_walks_plan(plan):
    """fire_pushes launches a push given by phase at that phase of the plan it is handed
    (the walk's, as adapted so far), not at the initial plan's instant."""
    from robust_mpc.locomotion.options import ImpulsePush

    j = 4
    t0 = plan.phase_instant(j, "single", 0.5)
    later = plan.with_double_support_duration(j, plan.timing.double_support + 0.1)
    assert later.phase_instant(j, "single", 0.5) == pytest.approx(t0 + 0.1)
    with pytest.raises(ProblemDefinitionError, match="which must be 'single' or 'double'"):
        plan.phase_instant(j, "swing", 0.5)

    class Sim:
        def __init__(self):
            self.calls = []

        def apply_impulse(self, body, impulse, duration):
            self.calls.append(body)

    push = ImpulsePush(t=t0, impulse=(1.0, 0.0, 0.0), phase=(j, "single", 0.5))
    sim, done = Sim(), [False]
    assert st.fire_pushes(sim, [push], done, t0 + 0.05, later) == {} and not done[0]
    info = st.fire_pushes(sim, [push], done, t0 + 0.1, later)
    assert done[0] and info["kind"] == "impulse" and info["t"] == pytest.approx(t0 + 0.1)
    # without a plan: the push's own time
    done = [False]
    assert st.fire_pushes(sim, [push], done, t0)["kind"] == "impulse"


@pytest.mark.parametrize(
    "phase",
    [
        (1, "single", 0.5),
        (4, "swing", 0.5),
        (4, "double", 1.5),
        (4.0, "single", 0.5),
        (4, "single"),
    ],
)
def test_a_push_refuses_a_bad_phase(phase):
    from robust_mpc.locomotion.options import ImpulsePush, ProjectilePush

    with pytest.raises(ProblemDefinitionError, match="phase must be None or"):
        ImpulsePush(t=1.0, impulse=(1.0, 0.0, 0.0), phase=phase)
    with pytest.raises(ProblemDefinitionError, match="phase must be None or"):
        ProjectilePush(t_hit=1.0, height=0.7, phase=phase)


def test_the_walk_progress_bar_follows_a_plan_that_grows(capsys):
    """The walk's plan can outgrow its first duration (a waited touch-down, a longer
    swing): the progress bar's total follows and the bar keeps formatting."""
    from robust_mpc.commands.walk import _progress_bar

    bar, progress = _progress_bar(1.0)
    for t in np.arange(0.05, 1.3, 0.05):
        progress(float(t))
    assert bar.total == pytest.approx(1.25)
    bar.refresh()
    bar.close()
