"""The Wood-Berry column: its model's dead times and the set-point change under input bounds."""

from __future__ import annotations

import numpy as np
import pytest

from robust_mpc import ProblemDefinitionError
from robust_mpc.problems import wood_berry as wb


def test_the_model_has_the_four_dead_times():
    m = wb.model()
    np.testing.assert_array_equal(m.delay, [[1, 3], [7, 3]])
    np.testing.assert_array_equal(m.dead_time, [[1.0, 3.0], [7.0, 3.0]])  # minutes
    h = m.impulse_response(12)
    for (i, j), d in np.ndenumerate(np.array(wb.DELAY, dtype=int)):
        assert np.all(h[:d, i, j] == 0.0) and h[d, i, j] != 0.0, (i, j)
    # static gains of the transfer matrix
    np.testing.assert_allclose(m.step_response(600)[-1], wb.NUM, rtol=1e-6)
    assert m.min_dead_time().tolist() == [1, 3]
    assert wb.model(delay=False).nx == 4 and not wb.model(delay=False).has_delay


@pytest.fixture(scope="module")
def run():
    return wb.run()


def test_top_composition_step_settles_without_offset_with_the_bounds_held(run):
    m = wb.metrics(run)
    assert max(m["offset"]) < 1e-4  # both outputs, mol %
    assert max(m["settling_time_min"]) <= 25.0
    assert m["bound_excess"] <= 1e-9  # |u| <= U_MAX at every step
    assert m["steps_at_bound"][0] >= 5  # the reflux bound is active in the transient
    # the inputs end at the steady state of w = (1, 0): G(0)^-1 (1, 0)
    u_ss = np.linalg.solve(np.array(wb.NUM), [1.0, 0.0])
    np.testing.assert_allclose(m["final_u"], u_ss, atol=1e-4)
    assert np.isfinite(m["median_ms"]) and m["p99_ms"] >= m["median_ms"] > 0.0
    assert all(s.ok for s in run.status)


def test_without_its_dead_times_the_same_controller_does_not_settle():
    m = wb.metrics(wb.run(delay_in_model=False, steps=120))
    assert max(m["offset"]) > 0.1


def test_setpoint_and_options():
    w = wb.setpoint(20, t_step=5.0, top=2.0, bottom=-1.0)
    assert w.shape == (20, 2) and w[4].tolist() == [0.0, 0.0] and w[5].tolist() == [2.0, -1.0]
    with pytest.raises(ProblemDefinitionError, match="steps must be >= 1"):
        wb.setpoint(0)
    ctrl = wb.controller(N2=20)
    assert ctrl.N2 == 20 and ctrl.Nu == wb.NU
