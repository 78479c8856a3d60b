"""Perturbations of the physics walk: terrain (slope, floor step), friction, mass scale.

The terrain geometry and the spec's fields and flags run without a physics engine; the
``physics`` tests build the MuJoCo model of the walk (``problems/coman_walk.py``) and walk
short episodes over the terrain the walker does not know.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _sensing import floor_step_walk

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion.swing import GroundFinder
from robust_mpc.physics.terrain import Terrain
from robust_mpc.walking.spec import TerrainSpec, WalkSpec


def _plan(n_steps: int = 6, step_length: float = 0.25):
    from robust_mpc.walking.gait import GaitTiming, walking_plan
    from robust_mpc.walking.support import SoleGeometry

    return walking_plan(
        n_steps,
        step_length=step_length,
        step_width=0.146,
        timing=GaitTiming(step_cycle=0.6, double_support_fraction=0.25),
        sole=SoleGeometry(length=0.2, width=0.1, heel=0.07),
    )


# ------------------------------------------------------------------------------ geometry
def test_a_slope_rises_along_its_direction_by_its_angle():
    t = Terrain(slope_deg=3.0, origin=(0.5, 0.0), direction=(1.0, 0.0))
    assert t.height_at(0.5, 0.3) == pytest.approx(0.0)
    assert t.height_at(1.5, -0.2) == pytest.approx(math.tan(math.radians(3.0)))
    assert t.height_at(0.0, 0.0) == pytest.approx(-0.5 * math.tan(math.radians(3.0)))
    down = Terrain(slope_deg=-3.0)
    assert down.height_at(1.0, 0.0) == pytest.approx(-math.tan(math.radians(3.0)))
    turned = Terrain(slope_deg=5.0, direction=(0.0, 2.0))  # normalised: uphill along +y
    assert turned.direction == (0.0, 1.0)
    assert turned.height_at(3.0, 1.0) == pytest.approx(math.tan(math.radians(5.0)))
    z = turned.height_at(np.zeros(3), np.array([-1.0, 0.0, 1.0]))
    assert z.shape == (3,) and z[0] < 0 < z[2]


@pytest.mark.parametrize("height", [0.02, -0.02])
def test_the_floor_step_edge_lies_between_the_previous_toe_and_the_footstep_heel(height):
    from robust_mpc.problems.coman_walk import terrain_of
    from robust_mpc.walking.support import sole_corners

    plan = _plan(6)
    spec = WalkSpec().with_values({"terrain.floor_step": height, "terrain.floor_step_at": 4})
    t = terrain_of(spec, plan)
    assert t.step_height == height and t.edge_normal == pytest.approx((1.0, 0.0))
    new = sole_corners(*plan.footsteps[4].pose, plan.sole)
    old = sole_corners(*plan.footsteps[3].pose, plan.sole)
    assert np.all(t.height_at(new[:, 0], new[:, 1]) == height)  # footstep 4 on the new level
    assert np.all(t.height_at(old[:, 0], old[:, 1]) == 0.0)  # footstep 3 on the old one
    toe, heel = old[:, 0].max(), new[:, 0].min()
    assert t.edge_point[0] == pytest.approx(0.5 * (toe + heel))
    # the default: the middle footstep of the plan
    mid = terrain_of(WalkSpec().with_values({"terrain.floor_step": height}), plan)
    assert mid.edge_point[0] == pytest.approx(
        0.5 * (plan.footsteps[3].x + 0.13 + plan.footsteps[4].x - 0.07)
    )


def test_a_slope_turns_about_the_start_and_a_flat_spec_is_the_plain_floor():
    from robust_mpc.problems.coman_walk import terrain_of

    plan = _plan(4)
    t = terrain_of(WalkSpec().with_values({"terrain.slope_deg": -3.0}), plan)
    start = 0.5 * (np.array(plan.footsteps[0].pose[:2]) + np.array(plan.footsteps[1].pose[:2]))
    assert t.height_at(*start) == pytest.approx(0.0)
    assert t.height_at(start[0] + 1.0, start[1]) == pytest.approx(-math.tan(math.radians(3)))
    assert terrain_of(WalkSpec(), plan).flat


def test_the_ground_finder_follows_a_slope_and_not_a_floor_step():
    g = GroundFinder()
    g.landings = [(0.0, 0.0, 0.1, 0.0), (0.0, 0.0, -0.1, 0.0)]
    g.landings.append((1.0, 0.25, -0.1, 0.0131))
    g.slope = g._fit_slope(0.0)
    assert g.slope == pytest.approx(0.0131 / 0.25)
    assert g.expected_height((0.5, 0.1), 0.0) == pytest.approx(0.0262)
    g.landings = [(0.0, 0.25, 0.1, 0.0), (1.0, 0.5, -0.1, 0.0), (2.0, 0.75, 0.1, 0.02)]
    assert g._fit_slope(0.0) == 0.0  # an edge: the last touch-down's height only
    g.landings = [(0.0, 2.0, 0.1, 0.0), (1.0, 2.25, -0.1, 0.0), (2.0, 2.5, 0.1, 0.0047)]
    assert g._fit_slope(0.0) == 0.0  # a kink of a few mm (a foot landed on its edge)
    g.landings = [(0.0, 2.0, 0.1, 0.0), (1.0, 2.25, -0.1, 0.0131), (2.0, 2.5, 0.1, 0.0259)]
    assert g._fit_slope(0.0) == pytest.approx(0.0259 / 0.5, rel=0.02)  # a 3 deg ramp
    g.start(-math.radians(3.0))  # soles measured pitched toe up at the start
    assert g.slope == pytest.approx(math.tan(math.radians(3.0)))
    flat = GroundFinder()
    flat.start(0.002)
    assert flat.slope == 0.0 and flat.pitch == 0.0


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"terrain.slope_deg": 12.0}, r"terrain.slope_deg must satisfy -10 <= slope_deg <= 10"),
        ({"terrain.floor_step": 0.1}, r"terrain.floor_step must satisfy -0.08 <= floor_step"),
        ({"terrain.friction": 0.0}, r"terrain.friction must satisfy 0 < friction <= 5"),
        ({"terrain.floor_step_at": 1, "terrain.floor_step": 0.02}, r"floor_step_at must"),
        ({"terrain.floor_step_at": 3}, r"floor_step_at acts only with a floor step"),
        ({"terrain.slope_deg": 2.0, "terrain.floor_step": 0.02}, r"exclude each other"),
        ({"plant.mass_scale": 0.0}, r"plant.mass_scale must satisfy 0.2 <= mass_scale <= 5"),
        ({"terrain.slope": 3.0}, r"terrain has no key 'slope'; did you mean 'slope_deg'\?"),
        ({"terrain.friction": "high"}, r"terrain.friction must be a finite number"),
    ],
)
def test_every_perturbation_field_names_its_mistake(values, match):
    with pytest.raises(ProblemDefinitionError, match=match):
        WalkSpec().with_values(values)


def test_the_terrain_object_and_the_plan_refuse_what_they_cannot_build():
    with pytest.raises(ProblemDefinitionError, match="a slope or a floor step, not both"):
        Terrain(slope_deg=1.0, step_height=0.01)
    with pytest.raises(ProblemDefinitionError, match="slope_deg must satisfy"):
        Terrain(slope_deg=45.0)
    with pytest.raises(ProblemDefinitionError, match="edge_normal must be a non-zero"):
        Terrain(step_height=0.01, edge_normal=(0.0, 0.0))
    from robust_mpc.problems.coman_walk import terrain_of

    plan = _plan(4)  # footsteps 0 .. 6, the last one beside footstep 5
    spec = WalkSpec().with_values({"terrain.floor_step": 0.02, "terrain.floor_step_at": 6})
    with pytest.raises(
        ProblemDefinitionError, match=r"floor_step_at must be a footstep index in 2 \.\. 5"
    ):
        terrain_of(spec, plan)


def test_the_flags_are_aliases_of_the_fields():
    from robust_mpc.cli import build_parser
    from robust_mpc.commands.walk import spec_from_args

    args = build_parser().parse_args(
        ["walk", "--slope", "-3", "--friction", "0.3", "--mass-scale", "1.2"]
    )
    spec = spec_from_args(args)
    assert spec.terrain.slope_deg == -3.0 and spec.terrain.friction == 0.3
    assert spec.plant.mass_scale == 1.2
    spec = spec_from_args(build_parser().parse_args(["walk", "--floor-step", "0.02"]))
    assert spec.terrain.floor_step == 0.02
    assert spec == spec_from_args(
        build_parser().parse_args(["walk", "--terrain.floor_step", "0.02"])
    )
    with pytest.raises(ProblemDefinitionError, match="plant.mass_scale must satisfy"):
        spec_from_args(build_parser().parse_args(["walk", "--mass-scale", "9"]))
    assert TerrainSpec.from_dict({"slope_deg": 3}).slope_deg == 3.0


def test_the_cli_refuses_a_bad_perturbation_in_one_line(tmp_path):
    import shutil
    import subprocess

    exe = shutil.which("robust-mpc")
    if exe is None:
        pytest.skip("the robust-mpc console script is missing")
    proc = subprocess.run(
        [exe, "walk", "--slope", "15", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "terrain.slope_deg must satisfy -10 <= slope_deg <= 10 [deg] (got 15.0)" in proc.stderr
    proc = subprocess.run(
        [exe, "walk", "--slopes", "3", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2 and "did you mean '--slope'" in proc.stderr


# ------------------------------------------------------------------------------ physics
@pytest.mark.physics
def test_mass_scale_scales_the_simulated_robot_only_and_friction_reaches_the_geoms():
    import pinocchio as pin

    from robust_mpc.problems import coman_walk

    base = coman_walk.build(WalkSpec().with_values({"gait.n_steps": 2, "push.kind": "none"}))
    values = {"gait.n_steps": 2, "plant.mass_scale": 1.2, "terrain.friction": 0.3}
    heavy = coman_walk.build(WalkSpec().with_values(values))
    m0, m1 = base.physics.model, heavy.physics.model
    bodies = base.physics.robot_bodies
    assert heavy.physics.robot_mass == pytest.approx(1.2 * base.physics.robot_mass)
    np.testing.assert_allclose(m1.body_mass[bodies], 1.2 * m0.body_mass[bodies])
    np.testing.assert_allclose(m1.body_inertia[bodies], 1.2 * m0.body_inertia[bodies])
    pb = heavy.physics.projectile_body  # the ball keeps its mass
    assert m1.body_mass[pb] == pytest.approx(0.5)
    # the controller's models keep the nominal masses
    total = [pin.computeTotalMass(c.robot.model) for c in (base, heavy)]
    assert total[0] == pytest.approx(total[1]) == pytest.approx(base.physics.robot_mass, rel=1e-3)
    geoms = [heavy.physics.floor_geom, *heavy.physics.robot_geoms]
    assert np.all(m1.geom_friction[geoms, 0] == 0.3)
    assert np.all(m0.geom_friction[geoms, 0] == 1.0)


@pytest.mark.physics
def test_an_upright_robot_on_a_slope_is_standing_and_a_lying_one_has_fallen():
    from robust_mpc.locomotion.stages import fall_reason
    from robust_mpc.problems import coman_walk

    ctx = coman_walk.build(WalkSpec().with_values({"gait.n_steps": 2, "terrain.slope_deg": -3.0}))
    sim, terrain = ctx.sim, ctx.physics.terrain
    assert [g for g in ctx.physics.ground_geoms] == [ctx.physics.floor_geom]
    q = sim.joint_positions()
    far = np.array([6.0, 0.0])  # 31 cm below the start: the absolute height reads a fall
    ground = terrain.height_at(*far)
    pos, quat = sim.base_pose()
    sim.set_configuration([far[0], far[1], pos[2] + ground + 0.002], quat, q)
    sim.advance(0.2)
    meas = sim.measure()
    p = sim.base_pose()[0]
    assert meas.foot_forces.min() > 50.0 and not meas.other_contact
    assert meas.base_height < ctx.spec.plant.fall_height  # the old, absolute check
    here = terrain.height_at(p[0], p[1])
    assert fall_reason(meas, fall_height=0.3, fall_tilt=0.8, ground_height=here) == ""
    lying = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # 90 deg pitch
    sim.set_configuration([far[0], far[1], ground + 0.2], lying, q)
    sim.advance(0.3)
    meas = sim.measure()
    p = sim.base_pose()[0]
    reason = fall_reason(
        meas, fall_height=0.3, fall_tilt=0.8, ground_height=terrain.height_at(*p[:2])
    )
    assert reason in ("contact other than the soles", "base too low", "base tilted")


def _walk(values: dict):
    from robust_mpc.problems import coman_walk

    spec = WalkSpec().with_values({"gait.n_steps": 4, "push.kind": "none", **values})
    log, ctx, wall = coman_walk.run(spec)
    return log, ctx, coman_walk.metrics(log, ctx, wall)


@pytest.mark.physics
@pytest.mark.parametrize("height", [0.02, -0.02])
def test_a_floor_step_up_and_down_is_walked_and_found_by_touch_down(height):
    # the default edge: before footstep 3, the middle one of the 7 footsteps of 4 steps
    log, ctx, m = _walk({"terrain.floor_step": height, "plant.duration": 2.7})
    assert not log.fallen, log.fall_reason
    landed = ctx.walker.ground.landings  # (t, x, y, z): footsteps 0, 1, then 2, 3, ...
    assert len(landed) >= 5
    assert landed[2][3] == pytest.approx(0.0, abs=0.005)  # footstep 2 on the old level
    # footsteps 3 and 4 on the new level (the encoders' measure: within 8 mm)
    assert landed[3][3] == pytest.approx(height, abs=0.008)
    assert landed[4][3] == pytest.approx(height, abs=0.008)
    per = m["perturbations"]
    assert per["floor_step_m"] == height and per["floor_step_at"] == 3
    assert m["outcome"]["fallen"] is False and m["outcome"]["stance_slip_max_mm"] >= 0.0
    assert m["outcome"]["pelvis_height_above_ground_min_m"] > ctx.spec.plant.fall_height


@pytest.mark.physics
def test_a_slope_is_walked_with_the_soles_and_the_com_following_it():
    log, ctx, m = _walk({"terrain.slope_deg": 3.0, "plant.duration": 2.4})
    assert not log.fallen, log.fall_reason
    g = ctx.walker.ground
    rise = math.tan(math.radians(3.0))
    assert g.slope == pytest.approx(rise, rel=0.2)
    assert g.pitch == pytest.approx(-math.atan(rise), rel=0.2)
    x, z = g.landings[-1][1], g.landings[-1][3]
    assert z == pytest.approx(rise * x, abs=0.008)
    assert m["perturbations"]["slope_deg"] == 3.0
    assert m["perturbations"]["friction"] == 1.0 and m["perturbations"]["mass_scale"] == 1.0


@pytest.mark.physics
@pytest.mark.parametrize("height", [0.02, -0.02])
def test_a_six_step_walk_over_a_floor_step_on_the_state_estimate_does_not_fall(height):
    # the edge before footstep 3 of 6 steps, the controller on the state estimate of the
    # robot's sensors (the default source) with their documented noise and delay
    log, ctx, _ = floor_step_walk(height)
    assert ctx.spec.sensors.source == "estimate" and ctx.walker.sensing is not None
    assert not log.fallen, (log.fall_time, log.fall_reason)
    landed = ctx.walker.ground.landings  # (t, x, y, z): footsteps 0, 1, then 2, 3, ...
    assert landed[2][3] == pytest.approx(0.0, abs=0.005)
    for k in (3, 4, 5):  # on the new level
        assert landed[k][3] == pytest.approx(height, abs=0.008), landed


def _swing_over_a_step(finder: GroundFinder, *, touch_at: float, height: float = 0.02):
    """Foot 0 swung from x = 0 to 0.5 m in 0.45 s (the plan's bump 4 cm, the horizontal
    a quintic blend) over a floor ``height`` higher from ``touch_at`` of the swing on:
    its commanded heights and horizontal positions per tick."""
    Ts, T, zs, xs = 0.005, 0.45, [], []
    for k in range(int(round(T / Ts)) + 10):
        t = k * Ts
        u = min((t + Ts) / T, 1.0)
        x = 0.5 * u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        cmd = np.array([[x, 0.1, 64 * 0.04 * u**3 * (1 - u) ** 3], [0.25, -0.1, 0.0]])
        forces = np.array([100.0 if u > touch_at else 0.0, 300.0])
        out = finder.commands(
            cmd,
            swing_foot=0 if t < T else None,
            target=(0.5, 0.1, 0.0),
            t_lift=0.0,
            t_touchdown=T,
            forces=forces,
            t=t,
            Ts=Ts,
            measure=lambda f: height if f == 0 else 0.0,
        )
        zs.append(out[0, 2])
        xs.append(out[0, 0])
    return np.array(zs), np.array(xs)


def test_an_early_touch_down_on_higher_ground_short_of_the_target_relifts_the_foot():
    g = GroundFinder()
    z, x = _swing_over_a_step(g, touch_at=0.72)
    landed = int(np.argmax(x > 0.5 * 0.72**3 * (10 - 15 * 0.72 + 6 * 0.72**2)))
    after = z[landed + 1 :]
    assert g.height[0] == pytest.approx(0.02)
    assert after.min() >= 0.02 - 1e-9  # never pressed below the ground found
    assert after.max() == pytest.approx(0.02 + g.relift, abs=0.002)  # over it while moving
    assert z[-1] == pytest.approx(0.02, abs=1e-6)  # down on it at the end of the swing
    # without a relift the foot stays where it touched (settling to the height found)
    off, _ = _swing_over_a_step(GroundFinder(relift=0.0), touch_at=0.72)
    assert np.all(np.diff(off[landed + 1 :]) <= 1e-12) and off[-1] == pytest.approx(0.02)
    # near the target (within relift_distance) it does not lift over the height found
    near, xn = _swing_over_a_step(GroundFinder(), touch_at=0.995)
    assert near[int(np.argmax(xn > 0.5 - 1e-4)) :].max() <= 0.02 + 1e-9


@pytest.mark.physics
def test_the_ground_found_after_the_papers_push_stays_flat_on_a_flat_floor():
    """The paper's ball at 5.5 s: the foot that lands after it touches the floor rolled on
    its edge and reads a few mm high. That kink is not a slope: the touch-downs after it
    keep one height, and no slope is found (a slope found there confirmed itself at every
    landing within the snap of it, and the ground found climbed 19 mm over the last 2 m
    of a flat floor)."""
    from robust_mpc.problems import coman_walk as cw

    ctx = cw.build(cw.DEFAULT)
    log = ctx.walker.run()
    assert not log.fallen
    g = ctx.walker.ground
    after = np.array([z for (t, _, _, z) in g.landings if t > 5.5])
    assert len(after) >= 8
    assert g.slope == 0.0 and g.pitch == 0.0
    assert np.ptp(after) < 0.002
    assert abs(g.level) < 0.01
