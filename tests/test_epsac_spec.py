"""EpsacSpec (validation, frozen), Epsac.from_spec / .spec, refused attribute writes, retune."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _systems import mimo, second_order
from robust_mpc import (
    Epsac,
    EpsacSpec,
    LinearModel,
    NonlinearModel,
    ProblemDefinitionError,
    RobustEpsac,
    SolverNotAvailableError,
)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"N2": 0}, ProblemDefinitionError, "N2 must be >= 1"),
        ({"N2": 5, "N1": 0}, ProblemDefinitionError, "N1 must be >= 1"),
        ({"N2": 5, "Nu": 6}, ProblemDefinitionError, r"1 <= Nu <= N2 - N1 \+ 1 \(got Nu=6"),
        ({"N2": 5, "alpha": 1.0}, ProblemDefinitionError, r"alpha must lie in \[0, 1\)"),
        ({"N2": 5, "output_weights": [1, 0]}, ProblemDefinitionError, "output_weights must be > 0"),
        ({"N2": 5, "input_weight": -1}, ProblemDefinitionError, "input_weight must be a finite"),
        (
            {"N2": 5, "Nu": 2, "input_weight": np.ones((3, 1))},
            ProblemDefinitionError,
            r"input_weight as a profile must have shape \(Nu, nu\) = \(2, nu\) "
            r"\(got shape \(3, 1\)\)",
        ),
        ({"N2": 5, "terminal_weight": -2}, ProblemDefinitionError, "terminal_weight must be"),
        (
            {"N2": 5, "u_max": np.ones((4, 1))},
            ProblemDefinitionError,
            r"u_max over the horizon must have shape \(N2, nu\) = \(5, nu\) \(got shape \(4, 1\)\)",
        ),
        ({"N2": 5, "du_max": np.ones((5, 1))}, ProblemDefinitionError, "du_max must be a scalar"),
        ({"N2": 5, "u_min": [np.nan]}, ProblemDefinitionError, "u_min must not contain NaN"),
        (
            {"N2": 5, "input_constraints": "elastic"},
            ProblemDefinitionError,
            "input_constraints must be one of 'hard', 'soft' \\(got 'elastic'\\)",
        ),
        (
            {"N2": 5, "input_slack_weight": (0.0, 1.0)},
            ProblemDefinitionError,
            r"input_slack_weight\[0\] must be a positive",
        ),
        ({"N2": 5, "solver": "gurobi"}, SolverNotAvailableError, "solver must be one of"),
        ({"N2": 5, "solver": 3}, ProblemDefinitionError, "solver must be a name"),
        ({"N2": 5, "screening": "yes"}, ProblemDefinitionError, "screening must be a bool"),
        ({"N2": 5, "solver_options": []}, ProblemDefinitionError, "solver_options must be a dict"),
        (
            {"N2": 5, "measured_disturbance": "d"},
            ProblemDefinitionError,
            "measured_disturbance must be a LinearModel",
        ),
        ({"N2": 5, "disturbance": [1]}, ProblemDefinitionError, "disturbance must be a Dist"),
    ],
)
def test_spec_validates_each_field_with_a_named_message(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        EpsacSpec(**kwargs)


def test_spec_is_frozen_and_its_arrays_read_only():
    spec = EpsacSpec(N2=10, Nu=2, u_max=[1.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.N2 = 5  # type: ignore[misc]
    assert spec.u_max is not None
    with pytest.raises(ValueError, match="read-only"):
        spec.u_max[0] = 3.0
    with pytest.raises(ProblemDefinitionError, match="unknown EpsacSpec field.*'u_mx'"):
        spec.replace(u_mx=1.0)
    assert spec.replace(Nu=3).Nu == 3 and spec.Nu == 2


def test_from_spec_builds_the_same_controller_as_the_constructor():
    m = second_order()
    kw = dict(alpha=0.3, input_weight=0.1, u_min=-1.0, u_max=1.0, y_max=1.2)
    a = Epsac(m, 20, 3, **kw)
    b = Epsac.from_spec(m, EpsacSpec(N2=20, Nu=3, **kw))
    assert b.spec.N2 == 20 and b.spec.Nu == 3
    for k in range(6):
        ra, rb = a.step(0.1 * k, 1.0), b.step(0.1 * k, 1.0)
        np.testing.assert_array_equal(ra.u, rb.u)
    with pytest.raises(ProblemDefinitionError, match="spec must be an EpsacSpec"):
        Epsac.from_spec(m, {"N2": 20})
    r = RobustEpsac.from_spec(m, EpsacSpec(N2=20, Nu=3), sigma_map="identity")
    assert isinstance(r, RobustEpsac) and r.sigma_map == "identity"


def test_model_dependent_sizes_are_checked_against_the_model():
    with pytest.raises(ProblemDefinitionError, match="output_weights must have 2 entries"):
        Epsac.from_spec(mimo(), EpsacSpec(N2=10, output_weights=[1.0, 2.0, 3.0]))
    with pytest.raises(ProblemDefinitionError, match="input_weight must have 2 entries"):
        Epsac(mimo(), 10, 2, input_weight=[1.0, 2.0, 3.0])
    with pytest.raises(ProblemDefinitionError, match=r"shape \(Nu, nu\) = \(2, 2\)"):
        Epsac(mimo(), 10, 2, input_weight=np.ones((2, 3)))
    with pytest.raises(
        ProblemDefinitionError,
        match=r"u_max over the horizon must have shape \(N2, nu\) = \(10, 2\)",
    ):
        Epsac(mimo(), 10, 2, u_max=np.ones((10, 3)))
    with pytest.raises(ProblemDefinitionError, match="u_min must be <= u_max .* at sample 3"):
        lo = np.zeros((10, 1))
        lo[3] = 2.0
        Epsac(second_order(), 10, 2, u_min=lo, u_max=1.0)


def test_attribute_writes_on_a_built_controller_raise_and_name_retune():
    c = Epsac(second_order(), 10, 2, u_max=1.0)
    with pytest.raises(
        ProblemDefinitionError, match=r"input_weight cannot be set .*retune\(input_weight="
    ):
        c.input_weight = 1.0
    with pytest.raises(ProblemDefinitionError, match=r"u_max cannot be set .*retune\(u_max="):
        c.u_max = 2.0
    with pytest.raises(ProblemDefinitionError, match=r"Epsac.u_mx cannot be set"):
        c.u_mx = 2.0
    r = RobustEpsac(second_order(), 10, 2)
    with pytest.raises(ProblemDefinitionError, match="RobustEpsac.clamp cannot be set"):
        r.clamp = True


def test_retune_changes_the_step_like_a_new_controller_and_keeps_the_state():
    m = second_order()
    c = Epsac(m, 20, 3, u_min=-5.0, u_max=5.0)
    for k in range(5):
        c.step(0.05 * k, 1.0)
    state, last = c.model_state, c.last_input
    c.retune(input_weight=0.5, u_max=0.4, output_weights=[2.0])
    np.testing.assert_array_equal(c.model_state, state)
    np.testing.assert_array_equal(c.last_input, last)
    assert c.spec.u_max is not None and float(c.spec.u_max) == 0.4
    # the same measurement and the same disturbance history: the same move
    a = c.step(0.3, 1.0)
    assert a.u[0] <= 0.4 + 1e-12
    b = Epsac(m, 20, 3, u_min=-5.0, u_max=0.4, input_weight=0.5, output_weights=[2.0])
    b.reset(x0=state, u0=last)
    rb = b.step(0.3, 1.0)
    # default disturbance model: n(t+k|t) = n(t), no history, so both see the same problem
    np.testing.assert_allclose(a.u, rb.u, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"N2": 30}, "N2 cannot change after construction"),
        ({"Nu": 1}, "Nu cannot change after construction"),
        ({"structure": "realigned"}, "structure cannot change after construction"),
        ({"x0": [1.0, 0.0]}, r"x0 cannot change .*reset\(x0=...\)"),
        ({"u_mx": 1.0}, "unknown EpsacSpec field"),
        ({"alpha": 2.0}, r"alpha must lie in \[0, 1\)"),
    ],
)
def test_retune_refuses_what_cannot_change_naming_it(change, match):
    c = Epsac(second_order(), 20, 3)
    with pytest.raises(ProblemDefinitionError, match=match):
        c.retune(**change)
    assert c.spec.N2 == 20  # unchanged after a refused retune


def test_retune_of_robust_epsac_redoes_the_conditioning():
    m = second_order()
    unc = [LinearModel.from_transfer_function([1.2], [1.0, 1.2, 1.0], Ts=0.1)]
    r = RobustEpsac(m, 20, 3, uncertainty=unc)
    before = r.robust_singular_values.copy()
    r.retune(output_weights=[4.0])
    fresh = RobustEpsac(m, 20, 3, uncertainty=unc, output_weights=[4.0])
    np.testing.assert_allclose(r.robust_singular_values, fresh.robust_singular_values)
    assert not np.allclose(before, r.robust_singular_values)


def test_point3_options_that_nepsac_does_not_take_are_refused_for_nonlinear_models():
    nl = NonlinearModel(lambda x, u: -x + u, lambda x, u: x, nx=1, nu=1, Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="input_weight per input or move need"):
        Epsac(nl, 10, 2, input_weight=np.array([[1.0], [2.0]]))
    d_model = LinearModel.from_transfer_function([1.0], [1.0, 1.0], Ts=0.1)
    with pytest.raises(ProblemDefinitionError, match="measured_disturbance need.*LinearModel"):
        Epsac(nl, 10, 2, measured_disturbance=d_model)
