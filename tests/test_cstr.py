"""The exothermic CSTR: steady states, validation and NEPSAC's convergence on it."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import NonlinearModel, ProblemDefinitionError, SolveStatus
from robust_mpc.problems import cstr


def test_the_steady_states():
    f = cstr.ode()
    rhs = np.asarray(f(np.array(cstr.STEADY_STATE), cstr.U_STEADY)).ravel()
    np.testing.assert_allclose(rhs, 0.0, atol=1e-2)  # (0.5, 350 K) at T_c = 300 K, rounded
    T = cstr.steady_temperature(0.2)
    assert 365.0 < T < 375.0
    # the concentration balance holds at (0.2, T) whatever the coolant
    assert float(np.asarray(f(np.array([0.2, T]), 300.0))[0, 0]) == pytest.approx(0.0, abs=1e-9)
    m = cstr.nonlinear_model()
    assert isinstance(m, NonlinearModel) and (m.nx, m.nu, m.ny) == (2, 1, 2)
    # open-loop unstable at (0.5, 350 K): held at T_c = 300 K the reactor drifts away
    X, _ = m.simulate(np.full((400, 1), cstr.U_STEADY), list(cstr.STEADY_STATE))
    assert abs(X[-1, 1] - 350.0) > 10.0


def test_validation():
    with pytest.raises(ProblemDefinitionError, match=r"CstrParams.V must be a finite number > 0"):
        cstr.CstrParams(V=-1.0)
    with pytest.raises(
        ProblemDefinitionError, match=r"ca must lie in \(0, 1.0\) mol/L \(got 1.5\)"
    ):
        cstr.steady_temperature(1.5)
    with pytest.raises(ProblemDefinitionError, match=r"steps must be an int >= 1 \(got 0\)"):
        cstr.scenario_setpoint(0)


@pytest.mark.parametrize("base", ["hold", "shifted"])
def test_nepsac_converges_at_every_step_and_the_reactor_does_not_run_away(base):
    m = cstr.nonlinear_model()
    c = cstr.controller(base=base)
    steps = 80
    W = cstr.scenario_setpoint(steps)
    x = np.array(cstr.STEADY_STATE)
    T = []
    for t in range(steps):
        r = c.step(x, W[t], x=x)
        assert r.status is SolveStatus.OPTIMAL, (t, r.status_text)
        assert "NEPSAC converged" in r.status_text and r.last_change <= 1e-5
        x = m.step(x, r.u)
        T.append(x[1])
    assert max(T) - W[-1, 1] < 5.0  # K of overshoot
    assert abs(x[0] - 0.2) < 1e-3
