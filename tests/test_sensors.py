"""The sensor model: noise, bias and delay statistics as the spec says, seeded; the
[sensors] spec fields and flags."""

from __future__ import annotations

import argparse
import dataclasses

import mujoco
import numpy as np
import pytest
from _sensing import standing

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.physics.sensors import (
    SensorParameters,
    Sensors,
    delay_ticks,
    quaternion_product,
)
from robust_mpc.walking import spec as ws

NO_DELAY = {"imu_delay": 0.0, "encoder_delay": 0.0, "ft_delay": 0.0}


def _rotvec(q):
    """Rotation vector of a unit quaternion (w x y z) [rad]."""
    q = q if q[0] >= 0 else -q
    s = np.linalg.norm(q[1:])
    return np.zeros(3) if s < 1e-15 else 2.0 * np.arctan2(s, q[0]) * q[1:] / s


@pytest.mark.physics
def test_noise_and_bias_are_what_the_parameters_say():
    ctx = standing()
    params = SensorParameters(seed=7, **NO_DELAY)
    sensors = Sensors(ctx.sim, params, Ts=0.005)
    meas = ctx.sim.measure()
    truth = sensors.truth(meas)
    N = 3000
    reads = [sensors.read(meas) for _ in range(N)]
    b = sensors.biases
    err = {
        "gyro": np.array([r.gyro for r in reads]) - truth["gyro"] - b["gyro"],
        "accel": np.array([r.accelerometer for r in reads]) - truth["accel"] - b["accel"],
        "encoder": np.array([r.joint_positions for r in reads]) - truth["encoder"] - b["encoder"],
        "force": np.array([r.ft_wrenches[:, :3] for r in reads]) - truth["ft"][:, :3] - b["force"],
        "torque": np.array([r.ft_wrenches[:, 3:] for r in reads])
        - truth["ft"][:, 3:]
        - b["torque"],
    }
    conj = truth["orientation"] * np.array([1, -1, -1, -1])
    err["orientation"] = (
        np.array([_rotvec(quaternion_product(conj, r.orientation)) for r in reads])
        - b["orientation"]
    )
    for name, e in err.items():
        std = getattr(params, f"{name}_noise")
        flat = e.reshape(N, -1)
        # white: zero mean (the bias is the constant part), the documented std, no memory
        assert np.all(np.abs(flat.mean(axis=0)) < 5 * std / np.sqrt(N)), name
        assert abs(flat.std() / std - 1.0) < 0.05, (name, flat.std(), std)
        lag1 = np.mean(flat[1:] * flat[:-1]) / np.mean(flat * flat)
        assert abs(lag1) < 0.05, (name, lag1)


@pytest.mark.physics
def test_biases_are_constant_per_run_seeded_and_have_the_documented_spread():
    sim = standing().sim
    meas = sim.measure()
    a = Sensors(sim, SensorParameters(seed=3), Ts=0.005)
    b = Sensors(sim, SensorParameters(seed=3), Ts=0.005)
    c = Sensors(sim, SensorParameters(seed=4), Ts=0.005)
    ra, rb, rc = a.read(meas), b.read(meas), c.read(meas)
    assert np.array_equal(ra.ft_wrenches, rb.ft_wrenches)
    assert np.array_equal(ra.joint_positions, rb.joint_positions)
    assert not np.array_equal(ra.joint_positions, rc.joint_positions)
    gyro = np.array(
        [Sensors(sim, SensorParameters(seed=s), Ts=0.005).biases["gyro"] for s in range(400)]
    )
    assert abs(gyro.std() / SensorParameters().gyro_bias - 1.0) < 0.08
    force = np.array(
        [Sensors(sim, SensorParameters(seed=s), Ts=0.005).biases["force"] for s in range(400)]
    )
    assert abs(force.std() / SensorParameters().force_bias - 1.0) < 0.08


@pytest.mark.physics
def test_noise_scale_zero_reads_the_truth_and_scales_every_std():
    sim = standing().sim
    meas = sim.measure()
    spec = ws.SensorsSpec(noise_scale=0.0, delay=0.0)
    sensors = Sensors(sim, SensorParameters.from_spec(spec), Ts=0.005)
    truth, r = sensors.truth(meas), sensors.read(meas)
    assert np.allclose(r.orientation, truth["orientation"], atol=1e-15)
    assert np.array_equal(r.joint_positions, truth["encoder"])
    assert np.array_equal(r.ft_wrenches, truth["ft"])
    half = SensorParameters.from_spec(ws.SensorsSpec(noise_scale=0.5))
    assert half.gyro_noise == 0.5 * ws.SensorsSpec().gyro_noise
    assert half.force_bias == 0.5 * ws.SensorsSpec().force_bias
    # the F/T sensors read the contact wrench of the feet in the foot frames
    assert np.allclose(
        np.linalg.norm(r.ft_wrenches[:, :3], axis=1),
        np.linalg.norm(meas.foot_wrenches[:, :3], axis=1),
    )


@pytest.mark.physics
def test_the_delay_shifts_each_reading_by_its_number_of_ticks():
    ctx = standing()
    sim, Ts = ctx.sim, 0.005
    spec = ws.SensorsSpec(noise_scale=0.0, delay=0.012, encoder_delay=0.008)
    params = SensorParameters.from_spec(spec)
    sensors = Sensors(sim, params, Ts=Ts)
    assert sensors.delays == {"imu": 2, "encoder": 4, "ft": 2}
    truths, reads = [], []
    sim_state = (sim.data.qpos.copy(), sim.data.qvel.copy(), sim.data.time)
    try:
        for _ in range(12):
            meas = sim.measure()
            truths.append(sensors.truth(meas))
            reads.append(sensors.read(meas))
            sim.advance(Ts)
    finally:
        sim.data.qpos[:], sim.data.qvel[:] = sim_state[0], sim_state[1]
        sim.data.time = sim_state[2]
        mujoco.mj_forward(sim.model, sim.data)
    for k in range(4, 12):
        assert np.array_equal(reads[k].joint_positions, truths[k - 4]["encoder"])
        assert np.array_equal(reads[k].ft_wrenches, truths[k - 2]["ft"])
        assert np.array_equal(reads[k].gyro, truths[k - 2]["gyro"])
        assert reads[k].encoder_time == pytest.approx(reads[k].t - 4 * Ts)
    # the encoders moved while the robot settled: the shift is visible
    assert not np.array_equal(truths[0]["encoder"], truths[8]["encoder"])
    assert delay_ticks(0.0124, Ts) == 2 and delay_ticks(0.0126, Ts) == 3


def test_sensor_parameters_name_bad_values():
    with pytest.raises(
        ProblemDefinitionError, match=r"gyro_noise must be a finite number >= 0 \(got -1"
    ):
        SensorParameters(gyro_noise=-1.0)
    with pytest.raises(ProblemDefinitionError, match="ft_delay must be a finite number >= 0"):
        SensorParameters(ft_delay=float("nan"))
    with pytest.raises(ProblemDefinitionError, match="seed must be an integer >= 0"):
        SensorParameters(seed=-2)


def _bad_values(f: ws.SpecField):
    """Values the field must refuse."""
    if f.kind == "bool":
        return ["yes"]
    if f.kind == "str":
        return ["estimat"]
    out = ["a", float("nan")]
    if f.info.low is not None:
        out.append(f.info.low - 1.0)
    if f.info.high is not None:
        out.append(f.info.high * 2 + 1)
    if f.kind == "int":
        out.append(1.5)
    return out


@pytest.mark.parametrize("cls", [ws.SensorsSpec, ws.EstimatorSpec])
def test_every_sensors_and_estimator_field_is_validated_with_its_name(cls):
    for f in ws.fields_of(cls):
        for bad in _bad_values(f):
            with pytest.raises(ProblemDefinitionError, match=rf"{cls.section}\.{f.name} "):
                cls(**{f.name: bad})
    with pytest.raises(ProblemDefinitionError, match="did you mean 'estimate'"):
        ws.SensorsSpec(source="estimat")


def test_the_contact_thresholds_keep_their_hysteresis():
    with pytest.raises(ProblemDefinitionError, match="liftoff_force must be below"):
        ws.EstimatorSpec(liftoff_force=0.2, touchdown_force=0.1)


def test_the_sections_round_trip_and_the_short_flags_set_their_fields(tmp_path):
    spec = ws.WalkSpec().with_values({"sensors.seed": 5, "estimator.touchdown_ticks": 2})
    path = tmp_path / "w.toml"
    path.write_text(spec.to_toml())
    assert ws.WalkSpec.from_toml(path) == spec
    parser = argparse.ArgumentParser()
    ws.add_arguments(parser)
    args = parser.parse_args(["--sensor-noise", "0.5", "--sensor-delay", "0.01"])
    got = ws.from_arguments(args)
    assert got.sensors.noise_scale == 0.5 and got.sensors.delay == 0.01
    args = parser.parse_args(["--sensors.source", "truth"])
    assert ws.from_arguments(args).sensors == dataclasses.replace(ws.SensorsSpec(), source="truth")
