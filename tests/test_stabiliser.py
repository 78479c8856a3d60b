"""The DCM/ZMP stabiliser (robust_mpc/locomotion/stabiliser.py): the double-support wrench
distribution, the signs, saturations and leaks of its admittances, its spec section, and
a physics walk in which it makes the difference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion.stabiliser import (
    Stabiliser,
    WrenchDistributor,
    closest_point_in_polygon,
    distribute_wrench,
    shrunk_sole_corners,
)
from robust_mpc.physics.sim import Measurement
from robust_mpc.walking import spec as ws
from robust_mpc.walking.spec import StabiliserSpec, WalkSpec
from robust_mpc.walking.support import SoleGeometry, polygon_violation

SOLE = SoleGeometry()  # COMAN's: x in [-0.07, 0.13], y in [-0.05, 0.05] about the ankle
MARGIN = 0.015
OMEGA = math.sqrt(9.81 / 0.5)
TS = 0.005
#: left foot ahead and turned, right foot behind (a staggered double support)
FEET = ((0.25, 0.08, 0.2), (0.0, -0.08, 0.0))


@pytest.fixture(scope="module")
def distributor():
    return WrenchDistributor(SOLE, margin=MARGIN)


def _inside_sole(p, foot, tol=1e-7) -> bool:
    return bool(polygon_violation(shrunk_sole_corners(foot, SOLE, MARGIN), p) <= tol)


# ---------------------------------------------------------------- wrench distribution
@pytest.mark.parametrize(
    "zmp", [(0.12, 0.0), (0.25, 0.08), (0.0, -0.08), (0.05, -0.1), (0.3, 0.1), (0.1, 0.03)]
)
def test_double_support_split_gives_the_desired_zmp_with_each_cop_in_its_sole(distributor, zmp):
    hull = distributor.hull(FEET)
    assert polygon_violation(hull, np.array(zmp)) <= 1e-9  # these ZMPs are feasible
    w = distribute_wrench(np.array(zmp), feet=FEET, contact=(True, True), distributor=distributor)
    assert w.status == "qp"
    np.testing.assert_allclose(w.zmp, zmp, atol=1e-12)  # not clipped
    assert w.share.sum() == pytest.approx(1.0)
    assert np.all(w.share >= -1e-9)
    loaded = w.share > 1e-5
    net = sum(w.share[i] * w.cops[i] for i in range(2) if loaded[i])
    np.testing.assert_allclose(net, zmp, atol=1e-5)  # the net moment is the desired one
    for i in range(2):
        if loaded[i]:
            assert _inside_sole(w.cops[i], FEET[i])


def test_double_support_split_on_an_ankle_loads_that_foot_only(distributor):
    """The cost is the ankle torques: a desired ZMP on an ankle projection puts the whole
    force on that foot, with no torque; halfway between the ankles it is shared equally."""
    on_left = distribute_wrench(
        np.array(FEET[0][:2]), feet=FEET, contact=(True, True), distributor=distributor
    )
    assert on_left.share[0] == pytest.approx(1.0, abs=1e-4)
    np.testing.assert_allclose(on_left.cops[0], FEET[0][:2], atol=1e-4)
    mid = 0.5 * (np.array(FEET[0][:2]) + np.array(FEET[1][:2]))
    half = distribute_wrench(mid, feet=FEET, contact=(True, True), distributor=distributor)
    np.testing.assert_allclose(half.share, [0.5, 0.5], atol=1e-4)


@pytest.mark.parametrize("contact", [(True, False), (False, True)])
def test_single_support_puts_everything_on_the_stance_foot(distributor, contact):
    i = contact.index(True)
    foot = FEET[i]
    inside = np.array(foot[:2]) + [0.02, 0.01]
    w = distribute_wrench(inside, feet=FEET, contact=contact, distributor=distributor)
    assert w.status == "single"
    assert w.share[i] == 1.0 and w.share[1 - i] == 0.0
    np.testing.assert_allclose(w.cops[i], inside)
    assert np.all(np.isnan(w.cops[1 - i]))
    outside = np.array(foot[:2]) + [0.5, -0.3]  # far off the sole: clipped to its edge
    w = distribute_wrench(outside, feet=FEET, contact=contact, distributor=distributor)
    assert _inside_sole(w.zmp, foot)
    assert polygon_violation(shrunk_sole_corners(foot, SOLE, MARGIN), w.zmp) > -1e-9
    np.testing.assert_allclose(w.cops[i], w.zmp)


@pytest.mark.parametrize("zmp", [(1.0, 0.0), (-0.5, 0.3), (0.1, -2.0), (5.0, 5.0)])
def test_a_desired_zmp_outside_the_polygon_is_clipped_to_it(distributor, zmp):
    hull = distributor.hull(FEET)
    w = distribute_wrench(np.array(zmp), feet=FEET, contact=(True, True), distributor=distributor)
    assert w.status == "qp"
    assert abs(polygon_violation(hull, w.zmp)) <= 1e-9  # on the boundary
    # the nearest point of the polygon: no vertex or edge point is closer
    d = np.linalg.norm(w.zmp - np.array(zmp))
    assert np.all(np.linalg.norm(hull - np.array(zmp), axis=1) >= d - 1e-12)
    net = sum(w.share[i] * w.cops[i] for i in range(2) if w.share[i] > 1e-5)
    np.testing.assert_allclose(net, w.zmp, atol=1e-5)
    for i in range(2):
        if w.share[i] > 1e-5:
            assert _inside_sole(w.cops[i], FEET[i], tol=1e-6)


def test_no_foot_in_contact_gives_no_split(distributor):
    w = distribute_wrench(
        np.array([0.1, 0.0]), feet=FEET, contact=(False, False), distributor=distributor
    )
    assert w.status == "none"
    assert np.all(w.share == 0.0)


def test_closest_point_in_polygon():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(closest_point_in_polygon(square, [0.3, 0.4]), [0.3, 0.4])
    np.testing.assert_allclose(closest_point_in_polygon(square, [2.0, 0.5]), [1.0, 0.5])
    np.testing.assert_allclose(closest_point_in_polygon(square, [-1.0, -1.0]), [0.0, 0.0])


# ---------------------------------------------------------------- admittances
def _meas(*, cops, forces) -> Measurement:
    """A measurement with the foot CoPs (2, 2) and normal forces (2,) given."""
    cops = np.asarray(cops, dtype=float)
    forces = np.asarray(forces, dtype=float)
    total = float(forces.sum())
    ok = forces > 0
    cop = (cops[ok] * forces[ok, None]).sum(axis=0) / total if total > 0 else np.full(2, np.nan)
    return Measurement(
        t=0.0,
        com=np.array([0.0, 0.0, 0.5]),
        com_velocity=np.zeros(3),
        cop=cop,
        normal_force=total,
        foot_forces=forces,
        foot_wrenches=np.zeros((2, 6)),
        foot_cops=np.where(ok[:, None], cops, np.nan),
        base_height=0.6,
        base_tilt=0.0,
        other_contact=False,
    )


def _stabiliser(**values) -> Stabiliser:
    return Stabiliser(StabiliserSpec(enabled=True, **values), sole=SOLE, omega=OMEGA, Ts=TS)


def _run(stab, meas, n, *, feet=((0.0, 0.1, 0.0), (0.0, -0.1, 0.0)), contact=(True, True)):
    """``n`` ticks on a standing robot whose model is at rest on the ZMP (0, 0) (desired
    ZMP at the middle of the feet in double support, the ankle in single support)."""
    centre = np.array(feet[contact.index(True)][:2]) if sum(contact) == 1 else np.zeros(2)
    out = None
    for _ in range(n):
        out = stab.update(
            meas,
            dcm=centre,
            dcm_model=centre,
            zmp_model=centre,
            feet=np.array(feet),
            planned_contact=np.array(contact),
        )
    return out


SS_FEET = ((0.0, 0.1, 0.0), (0.0, -0.1, 0.0))


def test_a_cop_in_front_of_the_desired_one_pitches_the_sole_toe_up():
    """Single support on the left foot (desired CoP: its ankle); the measured CoP 3 cm in
    front: the sole target pitches toe-up (negative pitch about y: the heel presses and the
    CoP moves back); 2 cm to its left: it rolls left edge up (positive roll)."""
    stab = _stabiliser()
    meas = _meas(cops=[[0.03, 0.1], [0.0, -0.1]], forces=[300.0, 0.0])
    out = _run(stab, meas, 5, contact=(True, False))
    assert out.tilt[0, 1] < 0.0 and out.tilt[0, 0] == pytest.approx(0.0, abs=1e-12)
    stab = _stabiliser()
    meas = _meas(cops=[[0.0, 0.12], [0.0, -0.1]], forces=[300.0, 0.0])
    out = _run(stab, meas, 5, contact=(True, False))
    assert out.tilt[0, 0] > 0.0 and out.tilt[0, 1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(out.tilt[1] == 0.0)  # the swing foot is left alone
    # the rate: cop_gain per metre of error at full load (the default gain)
    stab = _stabiliser()
    out = _run(
        stab, _meas(cops=[[0.03, 0.1], [0, -0.1]], forces=[300.0, 0.0]), 1, contact=(True, False)
    )
    assert out.tilt[0, 1] == pytest.approx(-TS * StabiliserSpec(enabled=True).cop_gain * 0.03)


def test_a_foot_with_too_much_force_is_raised_relative_to_the_other():
    """Double support, desired ZMP in the middle (equal shares): the left foot carries
    80 % of the force, so the left sole target goes up and the right one down."""
    stab = _stabiliser()
    meas = _meas(cops=[[0.0, 0.1], [0.0, -0.1]], forces=[240.0, 60.0])
    out = _run(stab, meas, 10)
    np.testing.assert_allclose(out.force_share, [0.5, 0.5], atol=1e-4)
    assert out.sole_height[0] > 0.0 > out.sole_height[1]
    assert out.sole_height[0] == pytest.approx(-out.sole_height[1])
    stab = _stabiliser()
    out = _run(stab, _meas(cops=[[0.0, 0.1], [0.0, -0.1]], forces=[60.0, 240.0]), 10)
    assert out.sole_height[0] < 0.0 < out.sole_height[1]


def test_the_com_admittance_moves_the_com_towards_the_zmp_error():
    """A measured ZMP in front of the desired one is moved back by accelerating the COM
    forward (ZMP = COM - COM acceleration / omega^2): the COM offset grows forward."""
    stab = _stabiliser(com_gain=2.0)
    meas = _meas(cops=[[0.02, 0.1], [0.02, -0.1]], forces=[150.0, 150.0])
    out = _run(stab, meas, 10)
    assert out.com_offset[0] > 0.0
    assert out.com_offset[1] == pytest.approx(0.0, abs=1e-9)
    assert np.all(_run(_stabiliser(), meas, 10).com_offset == 0.0)  # com_gain 0: off


def test_saturation_and_leak():
    """A persistent error drives every correction to its saturation; without contact the
    corrections return to zero with their leak time constants."""
    stab = _stabiliser(com_gain=5.0, force_gain=0.5, cop_gain=20.0, cop_double_support=True)
    sp = stab.spec
    meas = _meas(cops=[[0.04, 0.13], [0.04, -0.07]], forces=[280.0, 20.5])
    out = _run(stab, meas, 2000)
    assert np.max(np.abs(out.tilt)) == pytest.approx(sp.cop_max_angle)
    assert out.sole_height[0] - out.sole_height[1] == pytest.approx(sp.force_max_offset)
    assert np.max(np.abs(out.com_offset)) == pytest.approx(sp.com_max_offset)
    airborne = _meas(cops=[[0.0, 0.0], [0.0, 0.0]], forces=[0.0, 0.0])
    n = int(round(1.0 / TS))  # one second: each decays by about exp(-1 s / leak)
    after = _run(stab, airborne, n)
    for value, start, leak in (
        (after.tilt, out.tilt, sp.cop_leak),
        (after.sole_height, out.sole_height, sp.force_leak),
        (after.com_offset, out.com_offset, sp.com_leak),
    ):
        expected = np.abs(start) * (1.0 - TS / leak) ** n
        np.testing.assert_allclose(np.abs(value), expected, rtol=1e-9, atol=1e-15)
        assert np.all(np.abs(value) <= np.abs(start) * math.exp(-1.0 / leak) * 1.01)


def test_dcm_feedback_and_its_limit():
    """The desired ZMP is the model ZMP plus (1 + dcm_gain / omega) times the DCM error
    (clipped to dcm_error_limit), then clipped to the support polygon."""
    stab = _stabiliser(dcm_gain=3.0, dcm_deadband=0.004)
    meas = _meas(cops=[[0.0, 0.1], [0.0, -0.1]], forces=[150.0, 150.0])
    out = stab.update(
        meas,
        dcm=np.array([0.014, 0.003]),  # 1 cm beyond the dead band in x, inside in y
        dcm_model=np.zeros(2),
        zmp_model=np.zeros(2),
        feet=np.array(SS_FEET),
        planned_contact=np.array([True, True]),
    )
    assert out.zmp_desired[0] == pytest.approx((1.0 + 3.0 / OMEGA) * 0.01)
    assert out.zmp_desired[1] == pytest.approx(0.0, abs=1e-12)
    big = stab.update(
        meas,
        dcm=np.array([0.0, 0.3]),
        dcm_model=np.zeros(2),
        zmp_model=np.zeros(2),
        feet=np.array(SS_FEET),
        planned_contact=np.array([True, True]),
        offset=np.array([0.0, 0.1]),  # the measured robot is 0.1 m to the left of the plan
    )
    assert big.dcm_error[1] == pytest.approx(StabiliserSpec(enabled=True).dcm_error_limit)
    # a foot planned in contact that carries under contact_force is not in contact
    assert stab.contacts(
        _meas(cops=[[0, 0], [0, 0]], forces=[300.0, 5.0]), np.array([True, True])
    ) == (True, False)


# ---------------------------------------------------------------- spec
BAD = {
    "enabled": 1,
    "dcm_gain": -1.0,
    "dcm_integral_gain": 51.0,
    "dcm_average_time": 0.0,
    "frame": "stanse",
    "dcm_deadband": -0.01,
    "dcm_error_limit": 0.0,
    "cop_margin": 0.06,
    "cop_gain": -0.1,
    "cop_double_support": 0,
    "cop_leak": 0.0,
    "cop_max_angle": 0.6,
    "force_gain": 2.0,
    "force_leak": 0.0,
    "force_max_offset": 0.0,
    "com_gain": -1.0,
    "com_leak": 11.0,
    "com_max_offset": 0.0,
    "contact_force": -1.0,
    "solver": "qpoaes",
}


def test_every_field_is_validated_with_a_named_message():
    names = {f.name for f in ws.fields_of(StabiliserSpec)}
    assert names == set(BAD), "a new [stabiliser] field needs a bad value here"
    for name, value in BAD.items():
        with pytest.raises(ProblemDefinitionError, match=rf"stabiliser\.{name}"):
            StabiliserSpec(**{"enabled": True, name: value})
    with pytest.raises(ProblemDefinitionError, match="did you mean 'qpoases'"):
        StabiliserSpec(enabled=True, solver="qpoaes")
    with pytest.raises(ProblemDefinitionError, match="stabiliser has no key 'gain'"):
        WalkSpec.from_dict({"stabiliser": {"gain": 1.0}})


def test_the_section_round_trips_through_toml(tmp_path):
    sc = WalkSpec().with_values({"stabiliser.dcm_gain": 3.5, "stabiliser.enabled": True})
    path = tmp_path / "walk.toml"
    path.write_text(sc.to_toml())
    back = WalkSpec.from_toml(path)
    assert back.stabiliser == sc.stabiliser
    assert back.stabiliser.dcm_gain == 3.5 and back.stabiliser.enabled
    with pytest.raises(ProblemDefinitionError, match="acts only with stabiliser.enabled"):
        WalkSpec().with_values({"stabiliser.enabled": False, "stabiliser.dcm_gain": 3.5})


def test_the_split_is_exact_on_random_feet_and_zmps():
    """Staggered, turned feet and desired ZMPs inside and outside their polygon: the net
    moment is the (clipped) desired ZMP and each loaded CoP lies in its shrunk sole."""
    rng = np.random.default_rng(14)
    dist = WrenchDistributor(SOLE, margin=MARGIN)
    for _ in range(200):
        feet = (
            (rng.uniform(-0.1, 0.3), rng.uniform(0.05, 0.15), rng.uniform(-0.3, 0.3)),
            (rng.uniform(-0.1, 0.3), rng.uniform(-0.15, -0.05), rng.uniform(-0.3, 0.3)),
        )
        p = np.array([rng.uniform(-0.1, 0.4), rng.uniform(-0.2, 0.2)])
        w = distribute_wrench(p, feet=feet, contact=(True, True), distributor=dist)
        assert w.status == "qp"
        assert polygon_violation(dist.hull(feet), w.zmp) <= 1e-9
        net = sum(w.share[i] * w.cops[i] for i in range(2) if w.share[i] > 1e-5)
        np.testing.assert_allclose(net, w.zmp, atol=1e-5)
        for i in range(2):
            if w.share[i] > 1e-5:
                assert (
                    polygon_violation(shrunk_sole_corners(feet[i], SOLE, MARGIN), w.cops[i]) <= 1e-9
                )


# ---------------------------------------------------------------- physics
@pytest.mark.physics
def test_a_push_from_the_front_that_fells_the_walk_without_the_stabiliser_is_survived():
    """An 8-step walk, the paper's projectile 20 % faster (0.5 kg at 13.2 m/s, 6.6 N s) from
    the front at 2.5 s: with the ``[ankle]`` foot damping only the robot falls about 2.1 s
    later; with the stabiliser (default gains) it walks on (the paper's 5.5 N s no longer
    fells it without the stabiliser since a foot that touches down early short of its
    target relifts and finishes its step, ``GroundFinder.relift``). Not a coincidence of
    this push: on the default 16-step walk the stabiliser also survives the front push at
    5.5 s, a 20 % larger one (6.6 N s) and one from the front-right (210 deg), all of which
    fell the walk without it (``scripts/stabiliser_study.py``, docs/stabiliser.md).
    Measured, as there, on the simulator's truth with the footstep-only step adaptation:
    with the state estimate and the timing and path feedback of the default walk this push
    no longer fells the walk without the stabiliser (docs/stabiliser.md)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    values = {
        "gait.n_steps": 8,
        "push.direction_deg": 180.0,
        "push.speed": 13.2,
        "push.time": 2.5,
        "plant.duration": 5.6,
        "sensors.source": "truth",
        "adaptation.timing": False,
        "adaptation.path_feedback": False,
    }
    outcome = {}
    for enabled in (False, True):
        sc = cw.resolved(cw.DEFAULT.with_values({**values, "stabiliser.enabled": enabled}))
        log, ctx, wall = cw.run(sc)
        outcome[enabled] = (log.fallen, log.fall_time)
        if enabled:  # the stabiliser ran every tick, its metrics are in metrics.json
            assert np.isfinite(log.data["zmp_desired"]).all()
            assert "stabiliser_zmp_tracking_rms_mm" in cw.metrics(log, ctx, wall)
    assert outcome[False][0], f"without the stabiliser the push no longer fells it: {outcome}"
    assert outcome[False][1] > 2.6  # the fall follows the push
    assert not outcome[True][0], f"with the stabiliser it falls: {outcome}"


@pytest.mark.physics
def test_the_default_walk_survives_the_front_push_at_early_single_support_with_the_stabiliser():
    """The default walk (state estimate, step and timing adaptation, path feedback) is the
    walk with the stabiliser: the paper's projectile from the front early in the middle
    swing fells it more than 3 s later without the stabiliser and not with it (the 180 deg
    row of the paper-push grid, ``problems/scenarios/paper_push_grid.toml``). The swing
    foot held against the base pitch saves this push as well, so both walks run without it
    (``ik.swing_pitch_gain = 0``, docs/stabiliser.md)."""
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    assert WalkSpec().stabiliser.enabled  # on by default
    values = {
        "push.phase": "early-single",
        "push.direction_deg": 180.0,
        "plant.duration": 9.6,
        "ik.swing_pitch_gain": 0.0,
    }
    outcome = {}
    for enabled in (False, True):
        log, _, _ = cw.run(cw.DEFAULT.with_values({**values, "stabiliser.enabled": enabled}))
        outcome[enabled] = (log.fallen, log.fall_time, log.push.get("hit_t"))
    fallen, t_fall, t_hit = outcome[False]
    assert fallen and t_fall > t_hit + 1.0, f"without the stabiliser: {outcome}"
    assert not outcome[True][0], f"with the stabiliser it falls: {outcome}"


def test_the_ankle_admittance_acts_in_double_support_only_when_asked():
    meas = _meas(cops=[[0.03, 0.1], [0.03, -0.1]], forces=[150.0, 150.0])
    assert np.all(_run(_stabiliser(cop_double_support=False), meas, 5).tilt == 0.0)
    tilt = _run(_stabiliser(), meas, 5).tilt
    assert tilt[0, 1] < 0.0 and tilt[1, 1] < 0.0  # both CoPs 3 cm in front: both toe-up
