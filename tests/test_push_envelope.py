"""The push envelope: push phases, the impulse-ladder search, its report and a tiny sweep.

``push.phase`` / ``push.step`` put the push at a gait phase of a footstep's swing (checked
against the timing by hand for several gaits, and in MuJoCo: the ball arrives then); the
ladder searches of :mod:`robust_mpc.bench.envelope` are tested with a survival function
of known threshold (pure logic, no simulation), non-monotone ladders included; the
report and the polar plot are written from a small table; one tiny real sweep runs end to
end through ``robust-mpc bench envelope`` on the process pool.
"""

from __future__ import annotations

import json
import math
import re

import pytest

from robust_mpc.bench.envelope import (
    Ladder,
    LadderSearch,
    ablation_markdown,
    check_ladder,
    envelope_result,
    merge_results,
    monotone_checks,
    search_ladders,
    write_envelope,
)
from robust_mpc.bench.runner import _SerialExecutor
from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.gait import GaitTiming, walking_plan
from robust_mpc.walking.spec import PUSH_PHASES, PushSpec, WalkSpec

# ------------------------------------------------------------------------------ push phases

GAITS = [(0.6, 0.25, 16), (0.5, 0.2, 6), (0.8, 0.4, 9), (0.7, 0.3, 3)]


def _swing_start(j: int, tc: float, ds: float, hold: float = 0.5) -> float:
    """By hand: the single support reaching footstep j starts after the standing hold, the
    initial double support (one double-support duration) and j - 2 whole step cycles."""
    return hold + ds * tc + (j - 2) * tc


@pytest.mark.parametrize(("tc", "ds", "n"), GAITS)
def test_push_phase_times_follow_the_gait(tc, ds, n):
    plan = walking_plan(n, timing=GaitTiming(step_cycle=tc, double_support_fraction=ds))
    last = len(plan.footsteps) - 1
    for j in sorted({2, 3, last}):
        t0 = _swing_start(j, tc, ds)
        expected = {
            "double-support": t0 - 0.5 * ds * tc,
            "early-single": t0 + 0.2 * (1 - ds) * tc,
            "mid-single": t0 + 0.5 * (1 - ds) * tc,
            "late-single": t0 + 0.8 * (1 - ds) * tc,
        }
        for phase, t in expected.items():
            got = PushSpec(phase=phase, step=j).arrival_time(plan)
            assert got == pytest.approx(t, abs=1e-9), (phase, j)
            kind = "double" if phase == "double-support" else "single"
            assert bool(plan.double_support(got)) == (kind == "double")
    # the default step is the middle swing; "time" is push.time
    mid = 2 + (last - 2) // 2
    assert PushSpec(phase="mid-single").arrival_time(plan) == pytest.approx(
        _swing_start(mid, tc, ds) + 0.5 * (1 - ds) * tc
    )
    assert PushSpec(time=1.25).arrival_time(plan) == 1.25


@pytest.mark.parametrize(("tc", "ds", "n"), GAITS)
def test_a_phase_shift_moves_the_push_by_its_share_of_the_phase(tc, ds, n):
    plan = walking_plan(n, timing=GaitTiming(step_cycle=tc, double_support_fraction=ds))
    durations = {"double": ds * tc, "single": (1 - ds) * tc}
    for phase, (kind, _share) in PUSH_PHASES.items():
        t0 = PushSpec(phase=phase, step=3).arrival_time(plan)
        for shift in (-0.1, 0.05):
            t = PushSpec(phase=phase, step=3, phase_shift=shift).arrival_time(plan)
            assert t - t0 == pytest.approx(shift * durations[kind], abs=1e-9), (phase, shift)
            assert bool(plan.double_support(t)) == (kind == "double")


def test_phase_shift_validation_messages():
    with pytest.raises(ProblemDefinitionError, match=r"push.phase_shift acts only with push.phase"):
        PushSpec(phase_shift=0.1)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"push.phase_shift must keep the push inside its phase: the share 0.8 of "
        r"push.phase='late-single' plus the shift must be in \[0, 1\] \(got phase_shift=0.3",
    ):
        PushSpec(phase="late-single", phase_shift=0.3)
    with pytest.raises(ProblemDefinitionError, match=r"push.phase_shift must be a finite number"):
        PushSpec(phase="mid-single", phase_shift=float("nan"))
    with pytest.raises(ProblemDefinitionError, match=r"push.phase_shift must satisfy"):
        PushSpec(phase="mid-single", phase_shift=-2.0)
    spec = WalkSpec().with_values({"push.phase": "early-single", "push.phase_shift": -0.2})
    assert WalkSpec.from_dict(spec.to_dict()) == spec
    assert PushSpec(phase="early-single", phase_shift=-0.2).phase_point(walking_plan(4))[2] == 0.0


def test_the_default_step_of_the_paper_walk_is_footstep_10_left_stance():
    plan = walking_plan(16, timing=GaitTiming(step_cycle=0.6, double_support_fraction=0.25))
    t = PushSpec(phase="early-single").arrival_time(plan)
    assert t == pytest.approx(5.45 + 0.2 * 0.45)
    ph = plan.phases[int(plan.phase_index(t))]
    assert ph.swing == (8, 10) and plan.footsteps[ph.contacts[0]].side.value == "left"


def test_push_phase_validation_messages():
    with pytest.raises(ProblemDefinitionError, match=r"push.phase must be one of 'time', "):
        PushSpec(phase="mid-singel")
    with pytest.raises(ProblemDefinitionError, match=r"did you mean 'mid-single'"):
        PushSpec(phase="mid-singel")
    with pytest.raises(ProblemDefinitionError, match=r"push.time acts only with push.phase"):
        PushSpec(phase="mid-single", time=3.0)
    with pytest.raises(ProblemDefinitionError, match=r"push.step acts only with push.phase"):
        PushSpec(step=4)
    with pytest.raises(ProblemDefinitionError, match=r"push.step must satisfy 2 <= step"):
        PushSpec(phase="mid-single", step=1)
    with pytest.raises(ProblemDefinitionError, match=r"push.phase does not apply to push.kind"):
        PushSpec(kind="none", phase="mid-single")
    plan = walking_plan(4)
    with pytest.raises(
        ProblemDefinitionError, match=r"push.step must be a footstep of the plan, 2 <= step <= 6"
    ):
        PushSpec(phase="late-single", step=7).arrival_time(plan)
    spec = WalkSpec().with_values({"push.phase": "double-support", "push.step": 12})
    assert WalkSpec.from_dict(spec.to_dict()) == spec


@pytest.mark.physics
@pytest.mark.parametrize(
    ("kind", "phase", "step"), [("projectile", "late-single", 3), ("impulse", "double-support", 4)]
)
def test_the_push_arrives_at_its_phase_in_mujoco(kind, phase, step):
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    values = {
        "gait.n_steps": 4,
        "gait.step_cycle": 0.7,
        "gait.double_support_fraction": 0.3,
        "push.kind": kind,
        "push.phase": phase,
        "push.step": step,
        "push.direction_deg": 90.0,
    }
    values.update({"push.speed": 4.0} if kind == "projectile" else {"push.impulse": 2.0})
    spec = WalkSpec().with_values(values)
    ctx = cw.build(spec)
    t_push = spec.push.arrival_time(ctx.plan)
    assert t_push == pytest.approx(
        _swing_start(step, 0.7, 0.3) + {"late-single": 0.8 * 0.7 * 0.7}.get(phase, -0.5 * 0.21)
    )
    log = ctx.walker.run(t_push + 0.1)
    t_arrival = log.push["hit_t"] if kind == "projectile" else log.push["t"]
    # the ball touches the torso within a few ms of the planned time (the torso moves
    # while it flies); the impulse starts at the first 5 ms tick at or after it
    assert abs(t_arrival - t_push) <= (0.01 if kind == "projectile" else 0.005 + 1e-9)


@pytest.mark.physics
def test_a_push_step_outside_the_plan_is_refused_at_build():
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    spec = WalkSpec().with_values({"gait.n_steps": 3, "push.phase": "mid-single", "push.step": 40})
    with pytest.raises(ProblemDefinitionError, match=r"push.step must be a footstep of the plan"):
        cw.build(spec)


# ------------------------------------------------------------------------- ladder search


def _threshold_fn(k: int):
    """Survival of a ladder whose rungs 0..k survive (monotone)."""
    return lambda i: i <= k


def _drive(search: LadderSearch, survives) -> list[int]:
    order = []
    while (i := search.next()) is not None:
        order.append(i)
        search.record(i, survives(i))
    return order


@pytest.mark.parametrize("n", [1, 2, 7, 8])
def test_every_search_finds_the_threshold_of_a_monotone_ladder(n):
    for k in range(-1, n):
        results = {}
        for mode in ("ascend", "bisect", "full"):
            s = LadderSearch(n, mode)
            order = _drive(s, _threshold_fn(k))
            results[mode] = s.threshold
            if mode == "ascend":
                assert order == list(range(min(n, k + 2)))
            elif mode == "bisect":
                assert len(order) <= math.ceil(math.log2(n + 1))
            else:
                assert order == list(range(n)) and s.monotone is True
        assert results == {"ascend": k, "bisect": k, "full": k}, (n, k)


def test_a_non_monotone_ladder_is_flagged_and_the_threshold_needs_all_smaller_rungs():
    pattern = [True, True, False, True, True, False, False, False]
    full = LadderSearch(len(pattern), "full")
    _drive(full, lambda i: pattern[i])
    assert full.threshold == 1 and full.monotone is False
    ascend = LadderSearch(len(pattern), "ascend")
    assert _drive(ascend, lambda i: pattern[i]) == [0, 1, 2]
    assert ascend.threshold == 1 and ascend.monotone is None
    # bisection assumes monotonicity: it lands on a rung survived above the fall
    bis = LadderSearch(len(pattern), "bisect")
    _drive(bis, lambda i: pattern[i])
    assert bis.threshold == 4 and bis.monotone is None


def test_ladder_search_validation():
    with pytest.raises(ProblemDefinitionError, match=r"search must be one of 'ascend'"):
        LadderSearch(3, "binary")
    with pytest.raises(ProblemDefinitionError, match=r"at least one rung \(got n=0\)"):
        LadderSearch(0)
    s = LadderSearch(3)
    s.record(0, True)
    with pytest.raises(ProblemDefinitionError, match=r"rung 0 is not an unrun rung"):
        s.record(0, False)
    with pytest.raises(ProblemDefinitionError, match=r"strictly increasing order"):
        check_ladder([2.0, 2.0, 4.0])
    with pytest.raises(ProblemDefinitionError, match=r"one point per rung"):
        Ladder(labels={}, impulses=(1.0, 2.0), points=(None,))
    assert monotone_checks(10, 3) == [0, 4, 9] and monotone_checks(2, 5) == [0, 1]
    assert monotone_checks(7, 0) == []


# a fake survival table: (direction, phase, controller) -> the largest rung survived
RUNGS = (2.0, 4.0, 5.5, 7.0, 8.5, 11.0)
CELLS = {
    (0.0, "double-support", "A"): 4,
    (0.0, "mid-single", "A"): 5,
    (90.0, "double-support", "A"): 1,
    (90.0, "mid-single", "A"): 2,
    (0.0, "double-support", "B"): -1,
    (0.0, "mid-single", "B"): 3,
    (90.0, "double-support", "B"): 2,
    (90.0, "mid-single", "B"): 0,
}


def fake_run(point: tuple) -> dict:
    """The evaluation of one rung of the fake table (module level: picklable)."""
    d, phase, ctrl, i = point
    if (d, phase, ctrl) == (90.0, "mid-single", "A") and i == 4:
        return {"status": "ok", "survived": True, "fall_time_s": None}  # non-monotone
    ok = i <= CELLS[(d, phase, ctrl)]
    return {"status": "ok", "survived": ok, "fall_time_s": None if ok else 6.0 + i}


def _fake_ladders() -> list[Ladder]:
    out = []
    for (d, phase, ctrl), _ in CELLS.items():
        values = {"generator.kind": ctrl, "adaptation.enabled": True}
        out.append(
            Ladder(
                labels={"direction_deg": d, "phase": phase, "controller": ctrl, **values},
                impulses=RUNGS,
                points=tuple((d, phase, ctrl, i) for i in range(len(RUNGS))),
            )
        )
    return out


def test_the_envelope_table_report_and_polar_plot_of_a_small_table(tmp_path):
    ladders = _fake_ladders()
    check = [3]  # (90, mid-single, A) on every rung
    searched = search_ladders(ladders, fake_run, executor=_SerialExecutor(), check=check)
    res = envelope_result(ladders, searched, meta={"search": "ascend"}, columns=["fall_time_s"])
    by = {(ld["direction_deg"], ld["phase"], ld["controller"]): ld for ld in res["ladders"]}
    for cell, k in CELLS.items():
        assert by[cell]["largest_survived_Ns"] == (RUNGS[k] if k >= 0 else None)
    assert by[(90.0, "mid-single", "A")]["monotone"] is False
    assert res["meta"]["non_monotone"] == 1 and res["meta"]["monotone_checked"] == 1
    env = res["envelope"]
    assert env["A"]["by_direction_worst_phase_Ns"] == {"0": 8.5, "90": 4.0}
    assert env["B"]["by_direction_worst_phase_Ns"] == {"0": 0.0, "90": 2.0}
    assert env["A"]["by_phase_worst_direction_Ns"] == {"double-support": 4.0, "mid-single": 5.5}
    assert (env["A"]["worst_Ns"], env["B"]["worst_Ns"]) == (4.0, 0.0)
    # runs: ascend stops at the first fall; the checked ladder runs every rung
    assert len(res["runs"]) == sum(min(len(RUNGS), k + 2) for k in CELLS.values()) + (
        len(RUNGS) - (CELLS[(90.0, "mid-single", "A")] + 2)
    )
    falls = [r for r in res["runs"] if not r["survived"]]
    assert all(r["fall_time_s"] is not None for r in falls)
    md = ablation_markdown(res, row_key="generator.kind", title="Push envelope")
    assert md.startswith("# Push envelope\n")
    assert "| A | 4 |" in md and "| B | 0 |" in md
    assert "| A | 4 | 5.5 | 4 |" in md  # per phase: double support, mid single, worst
    assert "not monotone" in md
    paths = write_envelope(tmp_path / "env", res, row_key="generator.kind", stem="push_envelope")
    assert paths["png"].name == "push_envelope.png"
    assert json.loads(paths["json"].read_text())["envelope"] == json.loads(json.dumps(env))
    png = paths["png"].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    # two disjoint tables merge into the same envelope; a ladder twice is refused
    a, b = (envelope_result(ladders[i::2], searched[i::2]) for i in (0, 1))
    merged = merge_results([a, b])
    assert merged["envelope"] == env and merged["meta"]["runs"] == len(res["runs"])
    with pytest.raises(ProblemDefinitionError, match=r"hold the ladder .* twice"):
        merge_results([a, a])


def test_ladders_run_concurrently_on_the_process_pool():
    import concurrent.futures as cf
    import multiprocessing

    ladders = _fake_ladders()
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        pooled = search_ladders(ladders, fake_run, executor=ex, search="bisect")
    serial = search_ladders(ladders, fake_run, executor=_SerialExecutor(), search="bisect")
    assert [s.threshold for s, _ in pooled] == [s.threshold for s, _ in serial]
    assert [sorted(r) for _, r in pooled] == [sorted(r) for _, r in serial]


# ----------------------------------------------------------------------------- the command


def test_the_shipped_envelope_scenarios_and_the_command_validation(capsys):
    from robust_mpc.cli import main

    assert main(["bench", "envelope", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "192 ladders, at most 1536 runs" in out
    assert "robust-epsac, no adaptation, 315 deg, late-single: 2, 4, 5.5, 7, 8.5, 11, 14, 17" in out
    assert main(["bench", "envelope", "push_envelope_quick", "--dry-run"]) == 0
    assert "8 ladders, at most 64 runs" in capsys.readouterr().out
    # `bench run all` leaves the envelopes (1536 walks) to `bench envelope`
    from robust_mpc.commands.bench import resolve

    names = {p.stem for p in resolve(["all"])}
    assert "physics_push_sweep" in names and not names & {"push_envelope", "push_envelope_quick"}
    assert [p.stem for p in resolve(["push_envelope"])] == ["push_envelope"]
    for extra, message in [
        (["--sweep", "push.dir=[0.0]"], r"--sweep push.dir: not a swept key .*'push.speed'"),
        (["--sweep", "push.phase=[]"], r"--sweep push.phase must be a non-empty list"),
        (["--sweep", 'push.phase=["middle"]'], r"push.phase must be one of 'time', "),
        (["--check-monotone", "-1"], r"--check-monotone must be >= 0"),
        (["--steps-after", "-2"], r"--steps-after must be >= 0"),
        (["preview"], r"threshold_of names the swept ladder key"),
    ]:
        assert main(["bench", "envelope", *extra, "--dry-run"]) != 0
        assert re.search(message, capsys.readouterr().err), (extra, message)


@pytest.mark.physics
def test_a_tiny_envelope_end_to_end_on_the_process_pool(tmp_path, capsys):
    pytest.importorskip("mujoco")
    from robust_mpc.cli import main

    out = tmp_path / "env"
    args = ["bench", "envelope", "push_envelope_quick", "--out", str(out), "--jobs", "2"]
    args += ["--sweep", "push.direction_deg=[0.0]", "--sweep", 'push.phase=["mid-single"]']
    args += ["--sweep", "push.speed=[4.0, 60.0]", "--set", "gait.n_steps=4"]
    args += ["--steps-after", "2", "--check-monotone", "0", "--no-progress"]
    assert main(args) == 0
    res = json.loads((out / "push_envelope.json").read_text())
    assert res["meta"]["backend"] == "process" and res["meta"]["ladders"] == 1
    (ld,) = res["ladders"]
    assert ld["controller"] == "robust-epsac, adaptation" and ld["rungs_Ns"] == [2.0, 30.0]
    first = res["runs"][0]
    # 2 N s from behind in mid single support is survived; the walk stops 2 cycles later
    assert first["survived"] and first["impulse_Ns"] == 2.0
    assert first["simulated_s"] == pytest.approx(first["push_time_s"] + 2 * 0.6, abs=0.006)
    assert ld["largest_survived_Ns"] == (30.0 if res["runs"][-1]["survived"] else 2.0)
    assert (out / "push_envelope.md").read_text().startswith("# Push envelope")
    assert (out / "push_envelope.png").stat().st_size > 10_000
