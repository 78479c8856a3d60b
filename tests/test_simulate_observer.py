"""simulate(..., observer=): the estimate drives the realigned controller; offset-free
tracking with disturbance states, unstable plants, NaN outputs, validation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from _systems import mimo, second_order
from robust_mpc import (
    DisturbanceModel,
    Epsac,
    ExtendedKalmanFilter,
    KalmanFilter,
    LinearModel,
    NonlinearModel,
    ProblemDefinitionError,
    simulate,
)

WHITE = DisturbanceModel.white_noise()


def _step_at(t0: float, value: float):
    return lambda t: value if t >= t0 else 0.0


def _ctrl(model, **kw):
    args = {"N2": 20, "Nu": 2, "structure": "realigned", "u_min": -5.0, "u_max": 5.0, **kw}
    return Epsac(model, **args)


def test_disturbance_states_give_offset_free_tracking_of_an_unmeasured_input_step():
    plant = second_order()
    kf = KalmanFilter(plant, Q=1e-6, R=1e-6, disturbance="input", disturbance_noise=1e-3)
    run = simulate(
        _ctrl(kf.model, disturbance=WHITE),
        plant,
        steps=300,
        setpoint=1.0,
        input_disturbance=_step_at(1.0, 0.3),
        observer=kf,
    )
    assert abs(run.y_true[-50:, 0].mean() - 1.0) < 1e-6
    assert abs(kf.disturbance_estimate[0] - 0.3) < 1e-6
    # the same loop without disturbance states settles with an offset
    plain = KalmanFilter(plant, Q=1e-6, R=1e-6)
    run = simulate(
        _ctrl(plant, disturbance=WHITE),
        plant,
        steps=300,
        setpoint=1.0,
        input_disturbance=_step_at(1.0, 0.3),
        observer=plain,
    )
    assert abs(run.y_true[-50:, 0].mean() - 1.0) > 0.05


def test_output_states_with_the_plant_model_use_epsacs_own_disturbance():
    """The plant-state part of the estimate with EPSAC's default 1/(1 - q^-1): n(t) carries
    the disturbance, offset-free, also on a plant with a state the model does not have."""
    model = second_order()
    fast = LinearModel.from_transfer_function(
        [1.0], np.polymul([1.0, 1.2, 1.0], [0.05, 1.0]), Ts=0.1
    )
    kf = KalmanFilter(model, Q=1e-4, R=1e-4, disturbance="output", disturbance_noise=1e-3)
    run = simulate(
        _ctrl(model),
        fast,
        steps=400,
        setpoint=1.0,
        output_disturbance=_step_at(5.0, -0.2),
        observer=kf,
    )
    assert run.x.shape[1] == 3 and run.x_estimate.shape == (400, 3)
    assert abs(run.y_true[-50:, 0].mean() - 1.0) < 1e-4


def test_realigned_on_a_kalman_estimate_holds_an_unstable_plant_the_independent_model_loses():
    plant = LinearModel.from_transfer_function([1.0], [1.0, 1.5, -1.0], Ts=0.1)  # pole at +0.5
    assert not plant.is_stable
    common = {
        "steps": 300,
        "setpoint": 1.0,
        "noise_std": 0.01,
        "seed": 3,
        "input_disturbance": _step_at(5.0, 0.3),
    }
    kf = KalmanFilter(plant, Q=1e-6, R=1e-4, disturbance="input", disturbance_noise=1e-4)
    run = simulate(_ctrl(kf.model, disturbance=WHITE), plant, observer=kf, **common)
    err = run.y_true[:, 0] - 1.0
    assert np.abs(err[100:]).max() < 0.05
    assert abs(err[-100:].mean()) < 0.005
    with np.errstate(all="ignore"):
        ind = simulate(
            _ctrl(plant, structure="independent", on_failure="fallback"), plant, **common
        )
    assert np.abs(ind.y_true[-1, 0] - 1.0) > 100.0


def test_the_recorded_estimates_are_the_observers_on_the_measured_data():
    """An oracle: the same filter run by hand on the run's measured outputs and inputs."""
    plant = mimo()
    kf = KalmanFilter(plant, Q=1e-3, R=[1e-2, 1e-2], disturbance="output", disturbance_noise=1e-4)
    run = simulate(
        _ctrl(plant, N2=10, Nu=1),
        plant,
        steps=60,
        setpoint=[0.5, -0.2],
        x0=[0.3, -0.1, 0.2],
        noise_std=0.05,
        seed=9,
        observer=kf,
    )
    again = KalmanFilter(
        plant, Q=1e-3, R=[1e-2, 1e-2], disturbance="output", disturbance_noise=1e-4
    )
    u_prev = np.zeros(2)
    for k in range(60):
        np.testing.assert_allclose(again.update(run.y[k], u_prev), run.x_estimate[k], atol=1e-12)
        u_prev = run.u[k]
    assert not run.x_estimate.flags.writeable
    assert not run.flags["estimate_skipped"].any()
    # the estimate follows the true state
    assert np.abs(run.x_estimate[-20:, :3] - run.x[-21:-1]).max() < 0.1


def test_a_hand_written_loop_gives_the_same_inputs_as_simulate():
    plant = second_order()

    def make():
        kf = KalmanFilter(plant, Q=1e-4, R=1e-3, disturbance="input", disturbance_noise=1e-3)
        return kf, _ctrl(kf.model, disturbance=WHITE)

    kf, ctrl = make()
    run = simulate(ctrl, plant, steps=50, setpoint=1.0, noise_std=0.03, seed=2, observer=kf)
    kf, ctrl = make()
    x, u = np.zeros(2), ctrl.last_input
    rng = np.random.default_rng(2)
    for k in range(50):
        y = plant.output(x, u) + 0.03 * rng.standard_normal(1)
        res = ctrl.step(y, 1.0, x=kf.update(y, u))
        u = res.u
        np.testing.assert_allclose(u, run.u[k], atol=1e-12)
        x = plant.step(x, u)


def test_nan_outputs_are_skipped_by_the_observer_and_flagged():
    plant = second_order()
    kf = KalmanFilter(plant, Q=1e-4, R=1e-4, nan_policy="skip")
    run = simulate(
        _ctrl(plant, nan_policy="predict"),
        plant,
        steps=80,
        setpoint=1.0,
        nan_at=[20, 21, 22],
        observer=kf,
    )
    np.testing.assert_array_equal(np.flatnonzero(run.flags["estimate_skipped"]), [20, 21, 22])
    assert np.isfinite(run.x_estimate).all() and np.isfinite(run.u).all()
    assert abs(run.y_true[-1, 0] - 1.0) < 1e-3


def test_ekf_in_closed_loop_with_nepsac_on_a_tank():
    tank = NonlinearModel(
        lambda x, u: (u[0] - 0.5 * ca.sqrt(ca.fmax(x[0], 1e-9))) / 1.5,
        lambda x, u: x[0],
        nx=1,
        nu=1,
        Ts=0.5,
    )
    ekf = ExtendedKalmanFilter(
        tank, Q=1e-6, R=1e-4, x0=[0.6], disturbance="input", disturbance_noise=1e-4
    )
    ctrl = Epsac(
        ekf.model,
        N2=20,
        Nu=2,
        structure="realigned",
        disturbance=WHITE,
        u0=0.22,
        u_min=0.0,
        u_max=1.0,
    )
    run = simulate(
        ctrl,
        tank,
        steps=150,
        setpoint=1.0,
        x0=[0.2],
        input_disturbance=_step_at(30.0, -0.05),
        observer=ekf,
    )
    assert abs(run.y_true[-20:, 0].mean() - 1.0) < 1e-3
    assert abs(ekf.disturbance_estimate[0] + 0.05) < 5e-3


def test_the_csv_carries_the_estimate_flag(tmp_path):
    plant = second_order()
    kf = KalmanFilter(plant, Q=1e-4, R=1e-4)
    run = simulate(_ctrl(plant), plant, steps=5, setpoint=1.0, observer=kf)
    header = run.to_csv(tmp_path / "run.csv").read_text().splitlines()[0]
    assert "estimate_skipped" in header.split(",")


# ----------------------------------------------------------------------------- validation


def test_simulate_checks_the_observer():
    plant = second_order()
    kf = KalmanFilter(plant, Q=1e-4, R=1e-4)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"observer must be a KalmanFilter or an ExtendedKalmanFilter \(got str\)",
    ):
        simulate(_ctrl(plant), plant, steps=3, setpoint=1.0, observer="kf")  # type: ignore[arg-type]
    with pytest.raises(
        ProblemDefinitionError,
        match=r"observer needs a controller with structure='realigned'.*"
        r"\(got structure='independent'\)",
    ):
        simulate(_ctrl(plant, structure="independent"), plant, steps=3, setpoint=1.0, observer=kf)
    other = KalmanFilter(mimo(), Q=1e-4, R=1e-4)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"observer must have the controller model's nu=1, ny=1 \(got nu=2, ny=2\)",
    ):
        simulate(_ctrl(plant), plant, steps=3, setpoint=1.0, observer=other)
    slow = KalmanFilter(second_order(Ts=0.2), Q=1e-4, R=1e-4)
    with pytest.raises(
        ProblemDefinitionError,
        match=r"observer model Ts must equal the controller model's Ts=0.1 \(got 0.2\)",
    ):
        simulate(_ctrl(plant), plant, steps=3, setpoint=1.0, observer=slow)
    aug = KalmanFilter(plant, Q=1e-4, R=1e-4, disturbance="input", disturbance_noise=1e-3)
    three = LinearModel(np.eye(3) * 0.5, np.ones((3, 1)), np.ones((1, 3)), Ts=0.1)
    four = LinearModel(np.eye(4) * 0.5, np.ones((4, 1)), np.ones((1, 4)), Ts=0.1)
    simulate(_ctrl(three), plant, steps=2, setpoint=1.0, observer=aug)  # the whole estimate
    with pytest.raises(
        ProblemDefinitionError,
        match=r"observer estimate must fit the controller model's nx=4: "
        r"the observer has 3 states \(2 plant, 1 disturbance\)",
    ):
        simulate(_ctrl(four), plant, steps=3, setpoint=1.0, observer=aug)


# ----------------------------------------------------------------------------- the study


@pytest.mark.slow
def test_the_observer_study_supports_what_the_docs_say():
    """scripts/observer_study.py: the claims of docs/observers.md (not its timing)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "observer_study.py"
    spec = importlib.util.spec_from_file_location("observer_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    unstable = mod.unstable_case()
    assert unstable[mod.IND]["first_sample_error_above_1"] > 0
    assert unstable[mod.KF_INT]["mean_error_last_100"] > 0.05  # offset without states
    for key in (mod.KF_IN_AUG, mod.KF_OUT_AUG):
        assert abs(unstable[key]["mean_error_last_100"]) < 0.005
        assert unstable[key]["first_sample_error_above_1"] == -1
    noise = mod.noise_case()
    base = noise[mod.IND]["std_u"]
    assert noise[f"{mod.KF_OUT_PLANT}, disturbance_noise=1e-05"]["std_u"] > 0.9 * base
    for key in (mod.IND_09, f"{mod.KF_IN_AUG}, disturbance_noise=1e-05"):
        assert noise[key]["std_u"] < base / 9
        assert noise[key]["iae_disturbance_no_noise"] > noise[mod.IND]["iae_disturbance_no_noise"]
    offset = mod.offset_case()
    assert offset[mod.KF_INT]["mean_error_last_50"] > 0.05
    assert offset[mod.KF_WHITE]["mean_error_last_50"] > 0.05
    for key in (mod.KF_OUT_PLANT, mod.KF_IN_AUG, mod.KF_OUT_AUG):
        assert abs(offset[key]["mean_error_last_50"]) < 1e-6
