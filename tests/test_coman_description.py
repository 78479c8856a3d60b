"""Our COMAN description: loads in Pinocchio, numbers of the reference table, postures."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.robots.coman import (
    COMAN,
    build_models,
    build_urdf,
    com_height_for_knee,
    half_sitting,
    stance,
    variant,
)


@pytest.fixture(scope="module")
def models():
    return build_models()


def test_loads_with_one_free_flyer_and_23_actuated_joints(models):
    model, visual, collision = models
    assert (model.nq, model.nv) == (30, 29)
    kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]
    assert kinds.count("JointModelFreeFlyer") == 1 and kinds[0] == "JointModelFreeFlyer"
    assert len(kinds) - 1 == 23
    assert len(COMAN.actuated_joints) == 23
    for name in ("l_sole", "r_sole", "torso", "l_ankle", "r_toe", "gaze"):
        assert model.existFrame(name)
    assert len(visual.geometryObjects) >= 30  # pelvis, torso, head, legs, feet, arms


def test_total_mass_is_the_reference_28_89_kg(models):
    model = models[0]
    mass = pin.computeTotalMass(model)
    assert mass == pytest.approx(28.893, rel=0.01)
    assert mass == pytest.approx(COMAN.total_mass, abs=1e-9)
    legs = sum(
        COMAN.link(n).inertial.mass
        for n in ("RHipMot", "RThighUpLeg", "RThighLowLeg", "RLowLeg", "RFootmot", "RFoot")
    )
    assert legs == pytest.approx(6.4235, abs=1e-3)


def test_sole_is_0_20_by_0_10_about_the_ankle(models):
    model, visual, _ = models
    foot = visual.geometryObjects[visual.getGeometryId("RFoot_0")]
    size = 2.0 * np.asarray(foot.geometry.halfSide)
    assert size[:2] == pytest.approx([0.20, 0.10], abs=1e-12)
    # bottom face at the sole frame, x from -0.07 to 0.13 about the ankle
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    gdata = pin.GeometryData(visual)
    pin.updateGeometryPlacements(model, data, visual, gdata)
    centre = gdata.oMg[visual.getGeometryId("RFoot_0")].translation
    sole = data.oMf[model.getFrameId("r_sole")].translation
    assert centre[2] - 0.5 * size[2] == pytest.approx(sole[2], abs=1e-12)
    assert centre[0] - 0.5 * size[0] - sole[0] == pytest.approx(-0.07, abs=1e-12)
    assert centre[0] + 0.5 * size[0] - sole[0] == pytest.approx(0.13, abs=1e-12)


def test_straight_stance_heights_match_the_reference_table(models):
    model = models[0]
    q = stance(model, knee=0.0, arms=False)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    for side in ("l_sole", "r_sole"):
        assert data.oMf[model.getFrameId(side)].translation[2] == pytest.approx(0.0, abs=1e-12)
    pelvis = data.oMi[1].translation[2]
    com = pin.centerOfMass(model, data, q)[2]
    assert pelvis == pytest.approx(0.5168, abs=0.005)
    assert com == pytest.approx(0.542, abs=0.005)
    # hips 0.0726 m either side, ankles 0.09 m above the soles
    ly = data.oMf[model.getFrameId("l_sole")].translation[1]
    assert ly == pytest.approx(0.0726, abs=1e-9)
    assert data.oMf[model.getFrameId("l_ankle")].translation[2] == pytest.approx(0.09)


@pytest.mark.parametrize("height, knee_deg", [(0.50, 59), (0.47, 77), (0.41, 107)])
def test_half_sitting_reaches_the_requested_com_height(models, height, knee_deg):
    model = models[0]
    hs = half_sitting(model, height)
    data = model.createData()
    assert pin.centerOfMass(model, data, np.asarray(hs.q))[2] == pytest.approx(height, abs=1e-6)
    assert hs.knee_degrees == pytest.approx(knee_deg, abs=1.5)  # the reference table
    pin.framesForwardKinematics(model, data, np.asarray(hs.q))
    for side in ("l_sole", "r_sole"):
        m = data.oMf[model.getFrameId(side)]
        assert m.translation[2] == pytest.approx(0.0, abs=1e-9)
        assert m.rotation == pytest.approx(np.eye(3), abs=1e-9)  # flat feet
    torso = data.oMf[model.getFrameId("torso")].rotation
    assert torso == pytest.approx(np.eye(3), abs=1e-9)  # upright


def test_com_height_decreases_with_the_knee_bend(models):
    model = models[0]
    h = [com_height_for_knee(model, k) for k in np.linspace(0.0, 1.9, 8)]
    assert np.all(np.diff(h) < 0)


@pytest.mark.parametrize("height", [0.38, 0.60, float("nan")])
def test_unreachable_com_height_is_refused(models, height):
    with pytest.raises(ProblemDefinitionError, match=r"com_height must be within \[0\.40"):
        half_sitting(models[0], height)


def test_left_side_mirrors_the_right(models):
    model = models[0]
    hs = half_sitting(model, 0.47)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(hs.q))
    lf = data.oMf[model.getFrameId("l_ankle")].translation
    rf = data.oMf[model.getFrameId("r_ankle")].translation
    assert lf == pytest.approx(rf * [1, -1, 1], abs=1e-12)
    assert COMAN.joint("LHipLat").lower == -COMAN.joint("RHipLat").upper
    ri, li = COMAN.link("RLowLeg").inertial, COMAN.link("LLowLeg").inertial
    assert li.com == (ri.com[0], -ri.com[1], ri.com[2])
    assert li.inertia[1] == -ri.inertia[1] and li.inertia[4] == -ri.inertia[4]


def test_mass_and_com_variants_change_the_model():
    heavy = variant(COMAN, mass_scale={"DWYTorso": 1.2})
    m0 = build_models(COMAN)[0]
    m1 = build_models(heavy)[0]
    assert pin.computeTotalMass(m1) - pin.computeTotalMass(m0) == pytest.approx(
        0.2 * 6.3617175, abs=1e-6
    )
    shifted = variant(COMAN, com_shift={"DWYTorso": (0.02, 0.0, 0.0)})
    m2 = build_models(shifted)[0]
    q = stance(m0)
    c0 = pin.centerOfMass(m0, m0.createData(), q)
    c2 = pin.centerOfMass(m2, m2.createData(), q)
    assert c2[0] - c0[0] == pytest.approx(0.02 * 6.3617175 / COMAN.total_mass, abs=1e-9)
    assert COMAN.link("DWYTorso").inertial.mass == 6.3617175  # the original is untouched


def test_bad_variants_are_refused():
    with pytest.raises(ProblemDefinitionError, match="link must be one of"):
        variant(COMAN, mass_scale={"Head": 2.0})
    with pytest.raises(ProblemDefinitionError, match=r"mass_scale\['RFoot'\] must be a finite"):
        variant(COMAN, mass_scale={"RFoot": -1.0})
    with pytest.raises(ProblemDefinitionError, match="must be 3 numbers"):
        variant(COMAN, com_shift={"RFoot": (0.1, 0.2)})
    with pytest.raises(ProblemDefinitionError, match="collision must be one of"):
        build_urdf(COMAN, collision="some")


def test_mujoco_compiles_the_generated_urdf(tmp_path):
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjModel.from_xml_string(build_urdf(COMAN, collision="feet", floating_base=True))
    assert float(m.body_mass.sum()) == pytest.approx(28.893, rel=0.01)
    assert (m.njnt, m.nq, m.nv) == (24, 30, 29)  # free joint + 23
