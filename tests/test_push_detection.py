"""Push detection from the momentum balance and the freeze release it drives: the spec's
checks, the stage law inside the freeze window, and on the physics walk the detection of a
real impulse (MuJoCo, the documented sensor noise and delay) and its absence without one."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion import stages as st
from robust_mpc.walking.gait import GaitPlan, walking_plan
from robust_mpc.walking.spec import AdaptationSpec, EstimatorSpec, WalkSpec

ZC = 0.5
OMEGA = math.sqrt(9.81 / ZC)


def test_push_release_needs_the_push_detection_of_the_estimator():
    with pytest.raises(ProblemDefinitionError, match=r"adaptation\.push_release needs") as e:
        WalkSpec().with_values({"adaptation.push_release": True})
    assert "push_force=0.0" in str(e.value)
    with pytest.raises(ProblemDefinitionError, match="source='truth'"):
        WalkSpec().with_values(
            {
                "adaptation.push_release": True,
                "estimator.push_force": 300.0,
                "sensors.source": "truth",
            }
        )
    spec = WalkSpec().with_values({"adaptation.push_release": True, "estimator.push_force": 300.0})
    assert spec.adaptation.push_release and spec.estimator.push_force == 300.0


def test_push_detection_options_are_validated_with_named_errors():
    with pytest.raises(ProblemDefinitionError, match=r"estimator\.push_rearm acts only with"):
        EstimatorSpec(push_rearm=0.5)
    with pytest.raises(ProblemDefinitionError, match="push_force"):
        EstimatorSpec(push_force=-1.0)
    with pytest.raises(ProblemDefinitionError, match="push_force"):
        EstimatorSpec(push_force=math.nan)
    with pytest.raises(ProblemDefinitionError, match="push_release"):
        AdaptationSpec(push_release="yes")  # type: ignore[arg-type]
    assert EstimatorSpec(push_force=200.0, push_rearm=0.5).push_rearm == 0.5


@pytest.fixture(scope="module")
def plan() -> GaitPlan:
    return walking_plan(6, step_length=0.25, step_width=0.145)


@pytest.mark.parametrize("timing", [False, True])
def test_a_released_swing_moves_its_footstep_inside_the_freeze_window(plan, timing):
    """0.08 s before the touch-down (inside the 0.12 s freeze) a DCM error 5 cm forward
    and 3 cm sideways leaves the footstep alone, unless the swing is released; released,
    the footstep moves sideways towards the error, not forward (the next step takes that),
    and the touch-down time stays."""
    j = 3
    ph = plan.swing_phase(j)
    t = ph.t_end - 0.08
    err = np.array([0.05, -0.03])
    opts = AdaptationSpec(timing=timing, max_rate=1.0, deadband=0.0, error_deadband=0.0)
    fs = plan.footstep_array
    out = []
    for released in (False, True):
        if timing:
            new, committed, _ = st.adapt_step_timing(
                plan,
                plan,
                j,
                err,
                dcm_model=np.array([0.05, 0.02]),
                t=t,
                phase=ph,
                Ts=0.005,
                omega=OMEGA,
                footsteps_nominal=fs,
                options=opts,
                released=released,
            )
            assert committed.swing_phase(j).t_end == pytest.approx(ph.t_end, abs=1e-12)
        else:
            new = st.adapt_step(
                plan,
                plan,
                j,
                err,
                time_left=ph.t_end - t,
                omega=OMEGA,
                zc=ZC,
                footsteps_nominal=fs,
                options=opts,
                released=released,
            )
        out.append(new)
    assert out[0] is plan
    moved = out[1].footstep_array[j] - fs[j]
    assert moved[1] < -0.01, moved  # towards the error
    assert moved[0] == pytest.approx(0.0, abs=1e-9), moved  # the walk heads along x
    assert np.hypot(*moved[:2]) < 0.1
    # outside the freeze the same error moves the footstep forward as well
    early = st.adapt_step(
        plan,
        plan,
        j,
        err,
        time_left=0.3,
        omega=OMEGA,
        zc=ZC,
        footsteps_nominal=fs,
        options=opts,
    )
    assert early.footstep_array[j, 0] - fs[j, 0] > 0.01


@functools.cache
def _walk(push_time: float | None, release: bool = True):
    """A 4-step walk (swings 1.85-2.3 s to footstep 4, 2.45-2.9 s to footstep 5) with the
    push detection on, ``push_time`` a 5.5 N s impulse from the left (None: no push)."""
    from robust_mpc.problems import coman_walk

    values: dict = {"gait.n_steps": 4, "estimator.push_force": 300.0, "push.kind": "none"}
    if release:
        values["adaptation.push_release"] = True
    if push_time is not None:
        values.update(
            {
                "push.kind": "impulse",
                "push.impulse": 5.5,
                "push.time": push_time,
                "push.direction_deg": 270.0,
            }
        )
    log, ctx, _ = coman_walk.run(WalkSpec().with_values(values))
    return log, ctx


@pytest.mark.physics
def test_a_walk_without_a_push_detects_none():
    from robust_mpc.problems import coman_walk

    log, ctx = _walk(None)
    assert not log.fallen
    assert log.info["push_detections"] == []
    force = np.hypot(*log.est_external_force.T)  # the logged estimate, every tick
    assert np.all(np.isfinite(force)) and force.max() < 300.0, force.max()
    assert coman_walk.metrics(log, ctx, 1.0)["push_detections_s"] == []


@pytest.mark.physics
def test_an_impulse_is_detected_within_10_ms_and_once():
    """5.5 N s sideways at 1.9 s (the sensors 5 ms late): one detection, 0-10 ms after the
    impulse; the disturbed steps after it do not count as more pushes."""
    log, _ = _walk(1.9)
    found = log.info["push_detections"]
    assert len(found) == 1, found
    assert 0.0 <= found[0] - 1.9 <= 0.010 + 1e-9, found
    force = np.hypot(*log.est_external_force.T)
    before = log.t < 1.9
    assert force[before].max() < 300.0 < force[~before][:4].max(), force[~before][:4]


@pytest.mark.physics
def test_a_push_inside_the_freeze_window_moves_the_footstep_only_with_the_release():
    """The impulse 80 ms before the touch-down of footstep 4 (inside the 0.12 s freeze):
    without the release the footstep stays where it was when the swing froze, with it the
    footstep moves towards the push (to the right, -y) before the touch-down."""
    t_push = 2.22
    held, _ = _walk(t_push, release=False)
    freed, _ = _walk(t_push, release=True)
    assert held.info["push_detections"] == freed.info["push_detections"]
    assert 0.0 <= freed.info["push_detections"][0] - t_push <= 0.010 + 1e-9
    dy = freed.footsteps[4, 1] - held.footsteps[4, 1]
    assert dy < -0.005, (dy, held.footsteps[4], freed.footsteps[4])
