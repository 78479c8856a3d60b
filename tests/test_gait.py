"""Gait planning: footsteps, phases, ZMP reference, support polygons, swing feet, plots."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking.gait import (
    Footstep,
    GaitPlan,
    GaitTiming,
    Side,
    SupportKind,
    footstep_sequence,
    walking_plan,
)
from robust_mpc.walking.support import (
    SoleGeometry,
    convex_hull,
    point_in_polygon,
    polygon_violation,
    sole_box,
    sole_corners,
)
from robust_mpc.walking.swing import swing_foot_trajectory

TS = 0.005


@pytest.fixture(scope="module")
def plan() -> GaitPlan:
    return walking_plan(10, step_length=0.25, step_width=0.15, timing=GaitTiming(step_cycle=0.6))


# ---------------------------------------------------------------- footsteps
def test_footstep_positions_follow_step_length_and_width(plan):
    fs = plan.footstep_array
    assert fs.shape == (13, 3)  # 2 initial + 10 steps + closing step
    np.testing.assert_allclose(fs[:2, :2], [[0.0, -0.075], [0.0, 0.075]])
    np.testing.assert_allclose(fs[2:12, 0], 0.25 * np.arange(1, 11))
    np.testing.assert_allclose(np.abs(fs[:, 1]), 0.075)
    assert np.all(np.sign(fs[2:12:2, 1]) == -1) and np.all(np.sign(fs[3:12:2, 1]) == 1)
    np.testing.assert_allclose(
        fs[11:13, :2], [[2.5, 0.075], [2.5, -0.075]]
    )  # closing step: side by side
    sides = [f.side for f in plan.footsteps]
    assert sides[0] is Side.RIGHT and all(a != b for a, b in zip(sides, sides[1:], strict=False))
    assert plan.n_steps == 11


def test_turning_footsteps_keep_step_width_across_the_heading():
    steps = footstep_sequence(6, step_length=0.2, step_width=0.16, yaw_per_step=0.1)
    yaws = np.array([f.yaw for f in steps])
    np.testing.assert_allclose(yaws[2:8], 0.1 * np.arange(1, 7))
    # each footstep sits step_width/2 beside its path point; consecutive path points are
    # step_length apart
    centres = []
    for f in steps[2:8]:
        centres.append(
            [f.x + math.sin(f.yaw) * f.side.sign * 0.08, f.y - math.cos(f.yaw) * f.side.sign * 0.08]
        )
    d = np.linalg.norm(np.diff(np.array(centres), axis=0), axis=1)
    np.testing.assert_allclose(d, 0.2, atol=1e-12)


# ---------------------------------------------------------------- timing
def test_double_and_single_support_are_25_and_75_percent_in_samples(plan):
    traj = plan.sample(TS)
    ds = traj.double_support
    # run lengths of the contact state
    change = np.flatnonzero(np.diff(ds.astype(int))) + 1
    runs = np.diff(np.concatenate([[0], change, [len(ds)]]))
    kinds = ds[np.concatenate([[0], change])]
    inner_ds = runs[1:-1][kinds[1:-1]]  # walking double supports (not the first/last stand)
    ss = runs[~kinds]
    assert set(ss.tolist()) == {90}  # 0.75 * 0.6 s / 5 ms
    assert set(inner_ds.tolist()) == {30}  # 0.25 * 0.6 s / 5 ms
    assert len(ss) == plan.n_steps
    # the initial stand: 0.5 s hold + 0.15 s start double support; final: 0.15 s + 0.5 s
    assert runs[0] == 130 and runs[-1] == 131  # the last sample t = duration included


def test_double_support_fraction_is_a_parameter():
    p = walking_plan(4, timing=GaitTiming(step_cycle=0.8, double_support_fraction=0.1))
    singles = [ph for ph in p.phases if ph.kind is SupportKind.SINGLE]
    doubles = [ph for ph in p.phases if ph.label == "double"]
    assert all(math.isclose(ph.duration, 0.72) for ph in singles)
    assert all(math.isclose(ph.duration, 0.08) for ph in doubles)


# ---------------------------------------------------------------- ZMP reference and support
def test_zmp_reference_inside_support_polygon_and_bounds_at_every_sample(plan):
    traj = plan.sample(TS)
    viol = plan.support_violation(traj.t, traj.zmp_reference)
    assert viol.max() <= -0.04  # at least 4 cm inside the polygon (ankle is 5 cm from the side)
    z, b = traj.zmp_reference, traj.zmp_bounds
    assert np.all(b[:, 0] <= z[:, 0]) and np.all(z[:, 0] <= b[:, 1])
    assert np.all(b[:, 2] <= z[:, 1]) and np.all(z[:, 1] <= b[:, 3])


def test_interpolated_bounds_lie_inside_the_support_polygon(plan):
    traj = plan.sample(TS)
    worst = -np.inf
    for k in range(0, traj.n_samples, 7):
        x0, x1, y0, y1 = traj.zmp_bounds[k]
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        poly = plan.support_polygon(traj.t[k])
        worst = max(worst, polygon_violation(poly, corners).max())
    assert worst <= 1e-12


def test_hull_bounds_are_the_bounding_box_of_the_polygon():
    plan = walking_plan(3, bounds_mode="hull")
    ph = next(p for p in plan.phases if p.label == "double")
    t = 0.5 * (ph.t_start + ph.t_end)
    poly = plan.support_polygon(t)
    np.testing.assert_allclose(
        plan.zmp_bounds(t), [poly[:, 0].min(), poly[:, 0].max(), poly[:, 1].min(), poly[:, 1].max()]
    )
    # and the box pokes out of the hull (it is only a necessary condition)
    x0, x1, y0, y1 = plan.zmp_bounds(t)
    assert polygon_violation(poly, np.array([[x0, y0], [x1, y1]])).min() > 0.05


def test_zmp_moves_linearly_in_double_support(plan):
    ph = next(p for p in plan.phases if p.label == "double")
    t = np.linspace(ph.t_start, ph.t_end - 1e-6, 7)
    z = plan.zmp_reference(t)
    s = (t - ph.t_start) / ph.duration
    expected = np.array(ph.zmp_start) + s[:, None] * (np.array(ph.zmp_end) - np.array(ph.zmp_start))
    np.testing.assert_allclose(z, expected, atol=1e-9)
    first, last = plan.phases[0], plan.phases[-1]
    np.testing.assert_allclose(first.zmp_start, [0.0, 0.0])  # centre of the two feet
    np.testing.assert_allclose(last.zmp_end, [2.5, 0.0])


def test_preview_window_is_k_plus_one_to_k_plus_n2_padded(plan):
    traj = plan.sample(TS)
    K = traj.n_samples
    w = traj.zmp_window(10, 400)
    np.testing.assert_array_equal(w, traj.zmp_reference[11:411])
    w_end = traj.zmp_window(K - 5, 400)
    np.testing.assert_array_equal(w_end[:4], traj.zmp_reference[K - 4 :])
    np.testing.assert_array_equal(w_end[4:], np.repeat(traj.zmp_reference[-1:], 396, axis=0))
    np.testing.assert_allclose(plan.zmp_window(K - 5, 400, Ts=TS), w_end, atol=1e-12)
    np.testing.assert_allclose(
        plan.bounds_window(200, 50, Ts=TS), traj.bounds_window(200, 50), atol=1e-12
    )


def test_support_polygon_is_the_hull_of_the_soles_in_contact(plan):
    ss = next(p for p in plan.phases if p.kind is SupportKind.SINGLE)
    poly = plan.support_polygon(0.5 * (ss.t_start + ss.t_end))
    np.testing.assert_allclose(poly[:, 0].min(), -0.07)
    np.testing.assert_allclose(poly[:, 0].max(), 0.13)
    np.testing.assert_allclose(np.ptp(poly[:, 1]), 0.10)
    ds = next(p for p in plan.phases if p.label == "double")
    poly = plan.support_polygon(0.5 * (ds.t_start + ds.t_end))
    assert len(poly) == 6  # two offset rectangles
    area = 0.5 * abs(
        np.dot(poly[:, 0], np.roll(poly[:, 1], -1)) - np.dot(poly[:, 1], np.roll(poly[:, 0], -1))
    )
    # two soles 0.25 m apart in x and 0.15 m in y: hull = 2 soles + the parallelogram between
    assert area > 2 * 0.02


def test_convex_hull_and_point_in_polygon_against_scipy():
    scipy_spatial = pytest.importorskip("scipy.spatial")
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(40, 2))
    hull = convex_hull(pts)
    ref = pts[scipy_spatial.ConvexHull(pts).vertices]
    assert {tuple(np.round(p, 12)) for p in hull} == {tuple(np.round(p, 12)) for p in ref}
    q = rng.normal(size=(200, 2)) * 1.5
    inside = scipy_spatial.Delaunay(ref).find_simplex(q) >= 0
    np.testing.assert_array_equal(point_in_polygon(hull, q), inside)


def test_sole_geometry_corners_and_box():
    sole = SoleGeometry()
    c = sole_corners(1.0, 0.5, 0.0, sole)
    np.testing.assert_allclose(c.min(axis=0), [0.93, 0.45])
    np.testing.assert_allclose(c.max(axis=0), [1.13, 0.55])
    b = sole_box(0.0, 0.0, math.pi / 2, sole)
    np.testing.assert_allclose(b, [-0.05, 0.05, -0.07, 0.13], atol=1e-12)


# ---------------------------------------------------------------- swing feet
def test_swing_trajectory_boundary_conditions_and_apex():
    T, h = 0.45, 0.05
    start, end = (0.0, -0.075, 0.0), (0.5, -0.075, 0.2)
    sw = swing_foot_trajectory(
        np.array([1.0, 1.0 + T / 2, 1.0 + T]), start, end, t_lift=1.0, duration=T, height=h
    )
    np.testing.assert_allclose(sw.position[0], [0.0, -0.075, 0.0], atol=1e-15)
    np.testing.assert_allclose(sw.position[2], [0.5, -0.075, 0.0], atol=1e-15)
    np.testing.assert_allclose(sw.velocity[[0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(sw.acceleration[[0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(sw.yaw[[0, 2]], [0.0, 0.2])
    np.testing.assert_allclose(sw.position[1], [0.25, -0.075, h])  # apex at mid-swing
    assert abs(sw.velocity[1, 2]) < 1e-12
    # apex is the maximum, and derivatives are consistent with finite differences
    t = np.linspace(1.0, 1.0 + T, 2001)
    s = swing_foot_trajectory(t, start, end, t_lift=1.0, duration=T, height=h)
    assert s.position[:, 2].max() <= h + 1e-15
    dt = t[1] - t[0]
    np.testing.assert_allclose(
        np.gradient(s.position[:, 0], dt)[5:-5], s.velocity[5:-5, 0], atol=1e-4
    )
    np.testing.assert_allclose(
        np.gradient(s.velocity[:, 2], dt)[5:-5], s.acceleration[5:-5, 2], atol=1e-2
    )


def test_plan_feet_swing_and_rest(plan):
    ss = plan.swing_phase(4)
    a, b = ss.swing
    assert (a, b) == (2, 4)
    mid = plan.feet(0.5 * (ss.t_start + ss.t_end))
    col = plan.footsteps[4].side.index
    np.testing.assert_allclose(mid.position[col], [0.5 * (0.25 + 0.75), -0.075, plan.swing_height])
    assert not mid.contact[col] and mid.contact[1 - col]
    np.testing.assert_allclose(mid.position[1 - col], [0.5, 0.075, 0.0])
    after = plan.feet(ss.t_end + 1e-6)
    np.testing.assert_allclose(after.position[col], [0.75, -0.075, 0.0], atol=1e-9)
    assert after.contact.all()
    traj = plan.sample(TS)
    # no swing foot ever touches down early or lifts twice: z > 0 only in single support
    z = traj.feet.position[..., 2]
    assert np.all(z[traj.double_support] == 0.0)


def test_next_touchdown_and_evaluate(plan):
    ss = plan.swing_phase(3)
    s = plan.evaluate(ss.t_start + 0.1)
    assert s.next_footstep == 3 and math.isclose(s.time_to_touchdown, ss.duration - 0.1)
    assert s.phase.kind is SupportKind.SINGLE and s.support_polygon.shape == (4, 2)
    ds = plan.evaluate(ss.t_end + 0.05)
    assert ds.next_footstep == 4
    assert plan.evaluate(plan.duration).next_footstep is None
    assert not s.zmp_reference.flags.writeable


# ---------------------------------------------------------------- online re-planning
def test_moving_a_footstep_changes_only_what_it_should(plan):
    j = 5
    new = plan.with_footstep(j, x=plan.footsteps[j].x + 0.07, y=plan.footsteps[j].y - 0.02)
    assert new.footsteps[j].x == pytest.approx(plan.footsteps[j].x + 0.07)
    assert all(new.footsteps[i] == plan.footsteps[i] for i in range(len(plan.footsteps)) if i != j)
    assert new.phases[-1].t_end == plan.phases[-1].t_end  # timing kept
    a, b = plan.sample(TS), new.sample(TS)
    t = a.t
    t_first = plan.swing_phase(j).t_start  # swing towards footstep j
    t_last = plan.swing_phase(j + 2).t_end  # swing away from footstep j
    ds_j = next(p for p in plan.phases if p.label == "double" and p.contacts == (j - 1, j))
    ds_j1 = next(p for p in plan.phases if p.label == "double" and p.contacts == (j, j + 1))
    zdiff = np.any(a.zmp_reference != b.zmp_reference, axis=1)
    # the ZMP reference changes exactly from double support j-1 -> j to j -> j+1
    assert np.all(~zdiff[(t < ds_j.t_start) | (t > ds_j1.t_end)])
    assert np.all(zdiff[(t > ds_j.t_start + 1e-6) & (t < ds_j1.t_end - 1e-6)])
    fdiff = np.any(a.feet.position != b.feet.position, axis=(1, 2))
    assert np.all(~fdiff[(t < t_first) | (t > t_last)])
    assert np.any(fdiff[(t > t_first) & (t < t_first + 0.1)])
    # shifting with the following footsteps keeps the later step lengths
    sh = plan.with_footstep(j, x=plan.footsteps[j].x + 0.05, shift_following=True)
    np.testing.assert_allclose(
        np.diff(sh.footstep_array[j:, 0]), np.diff(plan.footstep_array[j:, 0])
    )
    np.testing.assert_allclose(sh.footstep_array[:j], plan.footstep_array[:j])


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"step_length": float("nan")}, r"step_length must be finite \(got nan\)"),
        ({"step_width": 0.0}, r"step_width must be > 0 m \(got 0.0\)"),
        ({"step_width": float("nan")}, r"step_width must be finite"),
        (
            {"yaw_per_step": [0.1, 0.2]},
            r"yaw_per_step must have shape \(n\)|yaw_per_step must have shape \(3,?\)",
        ),
        ({"first_swing": "middle"}, r"first_swing must be 'left' or 'right'"),
        ({"swing_height": -0.01}, r"swing_height must be >= 0 m \(got -0.01\)"),
        ({"zmp_transition": "cubic"}, r"zmp_transition must be 'linear' or 'smooth'"),
        ({"bounds_mode": "box"}, r"bounds_mode must be 'interpolated' or 'hull'"),
        ({"zmp_offset": (0.0, float("nan"))}, r"zmp_offset must be finite"),
    ],
)
def test_walking_plan_validation(kwargs, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        walking_plan(3, **kwargs)


@pytest.mark.parametrize("n", [0, -2])
def test_step_count_must_be_at_least_one(n):
    with pytest.raises(
        ProblemDefinitionError, match=rf"n_steps must be an integer >= 1 \(got {n}\)"
    ):
        footstep_sequence(n)


def test_step_count_must_be_an_integer():
    with pytest.raises(
        ProblemDefinitionError, match=r"n_steps must be an integer >= 1 \(got 2.5\)"
    ):
        footstep_sequence(2.5)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"step_cycle": 0.0}, r"step_cycle must be > 0 s \(got 0.0\)"),
        ({"step_cycle": float("nan")}, r"step_cycle must be finite \(got nan\)"),
        (
            {"double_support_fraction": 0.0},
            r"double_support_fraction must lie in the open interval \(0, 1\) \(got 0.0\)",
        ),
        (
            {"double_support_fraction": 1.0},
            r"double_support_fraction must lie in the open interval \(0, 1\) \(got 1.0\)",
        ),
        ({"double_support_fraction": float("nan")}, r"double_support_fraction must be finite"),
        ({"hold_start": -0.1}, r"hold_start must be >= 0 s \(got -0.1\)"),
        ({"hold_end": float("inf")}, r"hold_end must be finite \(got inf\)"),
        ({"start_duration": 0.0}, r"start_duration must be > 0 s \(got 0.0\)"),
        ({"stop_duration": -1.0}, r"stop_duration must be > 0 s \(got -1.0\)"),
    ],
)
def test_timing_validation(kwargs, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        GaitTiming(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"length": 0.0}, r"sole length must be > 0 m \(got 0.0\)"),
        ({"width": -0.1}, r"sole width must be > 0 m \(got -0.1\)"),
        ({"length": float("nan")}, r"sole length must be finite \(got nan\)"),
        ({"heel": 0.3}, r"sole heel must satisfy 0 <= heel <= length \(got heel=0.3, length=0.2\)"),
    ],
)
def test_sole_validation(kwargs, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        SoleGeometry(**kwargs)


def test_plan_structure_validation(plan):
    f = plan.footsteps
    with pytest.raises(ProblemDefinitionError, match=r"at least 1 step \(got 2 footsteps\)"):
        GaitPlan(f[:2])
    with pytest.raises(ProblemDefinitionError, match=r"footstep sides must alternate"):
        GaitPlan((f[0], f[1], f[3]))
    with pytest.raises(ProblemDefinitionError, match=r"footstep x must be finite \(got nan\)"):
        Footstep(float("nan"), 0.0)
    with pytest.raises(ProblemDefinitionError, match=r"footstep side must be 'left' or 'right'"):
        Footstep(0.0, 0.0, side="up")  # type: ignore[arg-type]
    with pytest.raises(
        ProblemDefinitionError, match=r"index must be an integer in 0 .. 12 \(got 13\)"
    ):
        plan.with_footstep(13, x=0.0)
    with pytest.raises(ProblemDefinitionError, match=r"x must be finite \(got nan\)"):
        plan.with_footstep(3, x=float("nan"))
    with pytest.raises(ProblemDefinitionError, match=r"Ts must be > 0 s \(got 0.0\)"):
        plan.sample(0.0)
    with pytest.raises(ProblemDefinitionError, match=r"Ts must be > 0 s \(got -0.005\)"):
        plan.zmp_window(0, 10, Ts=-0.005)
    with pytest.raises(ProblemDefinitionError, match=r"N2 must be an integer >= 1 \(got 0\)"):
        plan.sample(TS).zmp_window(0, 0)
    with pytest.raises(ProblemDefinitionError, match=r"t must be finite"):
        plan.zmp_reference(np.array([0.0, np.nan]))


# ---------------------------------------------------------------- figures
def test_gait_figures_render(plan, artifacts_dir):
    from robust_mpc.viz.gait_plots import plot_gait_top_view, plot_zmp_time

    traj = plan.sample(TS)
    fig = plot_gait_top_view(plan, zmp=traj.zmp_reference, com=traj.zmp_reference, title="plan")
    ax = fig.axes[0]
    assert len(ax.patches) == len(plan.footsteps) + sum(
        p.label in ("double", "start", "stop") for p in plan.phases
    )
    fig.savefig(artifacts_dir / "gait_top_view.png", dpi=80)
    fig2 = plot_zmp_time(plan, zmp=traj.zmp_reference)
    assert len(fig2.axes) == 2
    fig2.savefig(artifacts_dir / "gait_zmp_time.png", dpi=80)
