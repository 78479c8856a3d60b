"""ClosedLoopResult: load() reads back what to_json/to_csv write; plot() draws the run."""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest

from _systems import mimo, second_order
from robust_mpc import ClosedLoopResult, Epsac, LinearModel, SolveStatus, simulate
from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.results import RESULT_SCHEMA, RESULT_VERSION


def _run(**kw) -> ClosedLoopResult:
    c = Epsac(second_order(), N2=10, Nu=2, u_min=-0.5, u_max=1.5, du_max=0.4)
    return simulate(c, second_order(), steps=30, setpoint=1.0, noise_std=0.01, seed=3, **kw)


def _with_nan(r: ClosedLoopResult) -> ClosedLoopResult:
    """A result with NaN and infinite entries where files must keep them."""
    y = np.array(r.y)
    y[4, 0] = np.nan
    y_pred = np.array(r.y_pred)
    y_pred[7, 0] = np.nan
    u_min = np.array(r.u_min)
    u_min[:5] = -np.inf
    status = list(r.status)
    status[4] = SolveStatus.FAILED
    return dataclasses.replace(r, y=y, y_pred=y_pred, u_min=u_min, status=tuple(status))


def _assert_same(a: ClosedLoopResult, b: ClosedLoopResult) -> None:
    for f in dataclasses.fields(ClosedLoopResult):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray) or isinstance(vb, np.ndarray):
            assert isinstance(va, np.ndarray) and isinstance(vb, np.ndarray), f.name
            np.testing.assert_array_equal(va, vb, err_msg=f.name)  # NaN == NaN here
            assert va.shape == vb.shape, f.name
        elif isinstance(va, dict):
            assert va.keys() == vb.keys(), f.name
            for k in va:
                np.testing.assert_array_equal(va[k], vb[k], err_msg=f"{f.name}[{k}]")
                assert vb[k].dtype == bool
        else:
            assert va == vb, f.name


# ---------------------------------------------------------------------- load
@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_round_trip_keeps_every_field_and_nan(tmp_path, fmt):
    r = _with_nan(_run(output_names=["level"], input_names=["valve"]))
    assert r.u_min is not None and r.u_min.shape == r.u.shape  # simulate records the bounds
    path = getattr(r, f"to_{fmt}")(tmp_path / f"r.{fmt}")
    back = ClosedLoopResult.load(path)
    _assert_same(r, back)
    assert np.isnan(back.y[4, 0]) and np.isnan(back.y_pred[7, 0])
    assert np.isneginf(back.u_min[0, 0]) and back.status[4] is SolveStatus.FAILED


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_round_trip_mimo_default_names_and_no_bounds(tmp_path, fmt):
    m = mimo()
    c = Epsac(m, N2=8, Nu=2)
    r = simulate(c, m, steps=12, setpoint=[1.0, -0.5])
    r = dataclasses.replace(r, u_min=None, u_max=None)
    back = ClosedLoopResult.load(getattr(r, f"to_{fmt}")(tmp_path / f"m.{fmt}"))
    _assert_same(r, back)
    assert back.output_names == () and back.u_min is None
    assert back.x.shape == (13, m.nx)
    only_max = dataclasses.replace(r, u_max=[1.0, np.inf])  # one side recorded
    back = ClosedLoopResult.load(getattr(only_max, f"to_{fmt}")(tmp_path / f"b.{fmt}"))
    _assert_same(only_max, back)
    assert back.u_min is None and back.u_max.shape == (12, 2)


@dataclasses.dataclass(frozen=True)
class _WithEstimate(ClosedLoopResult):
    """A result with one more optional per-sample field (a user's own)."""

    y_filtered: np.ndarray | None = None


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_optional_fields_of_a_result_round_trip(tmp_path, fmt):
    r = _run()
    est = np.column_stack([np.arange(30.0), np.full(30, np.nan)])
    r2 = _WithEstimate(
        **{f.name: getattr(r, f.name) for f in dataclasses.fields(r)}, y_filtered=est
    )
    back = _WithEstimate.load(getattr(r2, f"to_{fmt}")(tmp_path / f"e.{fmt}"))
    np.testing.assert_array_equal(back.y_filtered, est)
    _assert_same(r, back)
    # a plain ClosedLoopResult does not take a field it does not have
    if fmt == "csv":
        with pytest.raises(ProblemDefinitionError, match="are not fields of ClosedLoopResult"):
            ClosedLoopResult.load(tmp_path / "e.csv")
    bad = _WithEstimate(
        **{f.name: getattr(r, f.name) for f in dataclasses.fields(r)}, y_filtered=np.zeros(3)
    )
    with pytest.raises(ProblemDefinitionError, match=r"y_filtered of shape \(3,\) has no CSV"):
        bad.to_csv(tmp_path / "bad.csv")


def test_files_name_their_schema(tmp_path):
    r = _run()
    data = json.loads(r.to_json(tmp_path / "r.json").read_text())
    assert (data["schema"], data["version"]) == (RESULT_SCHEMA, RESULT_VERSION)
    lines = r.to_csv(tmp_path / "r.csv").read_text().splitlines()
    assert lines[0].split(",")[-1] == "schema"
    assert lines[1].endswith(f"{RESULT_SCHEMA}/{RESULT_VERSION}")
    json.loads((tmp_path / "r.json").read_text(), parse_constant=pytest.fail)  # strict JSON


def test_load_errors_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no closed-loop result file at"):
        ClosedLoopResult.load(tmp_path / "missing.json")
    (tmp_path / "r.txt").write_text("t,y0\n0,1\n")
    with pytest.raises(ProblemDefinitionError, match=r"ending in \.json or \.csv \(got 'r.txt'\)"):
        ClosedLoopResult.load(tmp_path / "r.txt")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ProblemDefinitionError, match="bad.json is not valid JSON"):
        ClosedLoopResult.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"schema": "walk-metrics", "version": 1}))
    with pytest.raises(ProblemDefinitionError, match="schema must be 'robust-mpc/closed-loop"):
        ClosedLoopResult.load(tmp_path / "other.json")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ProblemDefinitionError, match="got a JSON list"):
        ClosedLoopResult.load(tmp_path / "list.json")
    r = _run()
    data = json.loads(r.to_json(tmp_path / "r.json").read_text())
    data["version"] = RESULT_VERSION + 1
    (tmp_path / "new.json").write_text(json.dumps(data))
    with pytest.raises(ProblemDefinitionError, match=f"has version {RESULT_VERSION + 1}"):
        ClosedLoopResult.load(tmp_path / "new.json")
    del data["y_true"]
    data["version"] = RESULT_VERSION
    (tmp_path / "short.json").write_text(json.dumps(data))
    with pytest.raises(ProblemDefinitionError, match="lacks the result field 'y_true'"):
        ClosedLoopResult.load(tmp_path / "short.json")
    (tmp_path / "plain.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ProblemDefinitionError, match="'schema' column"):
        ClosedLoopResult.load(tmp_path / "plain.csv")
    text = r.to_csv(tmp_path / "r.csv").read_text()
    (tmp_path / "v9.csv").write_text(text.replace(f"/{RESULT_VERSION}\n", "/9\n"))
    with pytest.raises(ProblemDefinitionError, match="has version 9"):
        ClosedLoopResult.load(tmp_path / "v9.csv")


# ---------------------------------------------------------------------- plot
def test_plot_draws_outputs_setpoints_inputs_bounds_and_times(tmp_path):
    pytest.importorskip("matplotlib")
    r = _run(output_names=["level"], input_names=["valve"])
    fig = r.plot(title="tank")
    axes = fig.get_axes()
    assert len(axes) == 3  # one output, one input, the step times
    labels = [[ln.get_label() for ln in ax.get_lines()] for ax in axes]
    assert labels[0] == ["level (measured)", "level (true)", "level set-point"]
    assert labels[1] == ["valve", "valve min", "valve max"]
    assert labels[2] == ["step time"]
    # the data drawn is the run's
    np.testing.assert_array_equal(axes[0].get_lines()[2].get_ydata(), r.w[:, 0])
    np.testing.assert_array_equal(axes[1].get_lines()[2].get_ydata(), r.u_max[:, 0])
    np.testing.assert_allclose(axes[2].get_lines()[0].get_ydata(), 1e3 * r.solve_time)
    assert axes[-1].get_xlabel() == "t [s]" and axes[1].get_ylabel() == "valve"
    out = tmp_path / "run.png"
    fig.savefig(out, dpi=80)
    assert out.stat().st_size > 5000


def test_plot_mimo_bounds_override_and_failed_steps(tmp_path):
    pytest.importorskip("matplotlib")
    m = mimo()
    r = simulate(Epsac(m, N2=8, Nu=2), m, steps=15, setpoint=[1.0, -0.5])
    status = list(r.status)
    status[3] = SolveStatus.INFEASIBLE
    r = dataclasses.replace(r, u_min=None, u_max=None, status=tuple(status))
    fig = r.plot(u_max=[0.5, np.inf], step_times=True)
    axes = fig.get_axes()
    assert len(axes) == 2 + 2 + 1
    assert [ln.get_label() for ln in axes[2].get_lines()] == ["u0", "u0 max"]
    assert [ln.get_label() for ln in axes[3].get_lines()] == ["u1"]  # no finite bound
    assert [ln.get_label() for ln in axes[4].get_lines()] == ["step time", "not optimal"]
    assert len(r.plot(step_times=False).get_axes()) == 4
    with pytest.raises(ProblemDefinitionError, match=r"u_max must be a number, \(2,\)"):
        r.plot(u_max=[1.0, 2.0, 3.0])
    fig.savefig(tmp_path / "mimo.png", dpi=60)


def test_plot_without_matplotlib_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ModuleNotFoundError, match=r"needs matplotlib.*robust-mpc\[walking\]"):
        _run().plot()


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_observer_estimates_round_trip(tmp_path, fmt):
    from robust_mpc import KalmanFilter

    m = LinearModel.from_transfer_function([1.0], [4.0, 1.0], Ts=1.0)
    c = Epsac(m, N2=8, Nu=2, structure="realigned")
    kf = KalmanFilter(m, Q=1e-4, R=1e-2)
    r = simulate(c, m, steps=15, setpoint=1.0, observer=kf, noise_std=0.05)
    back = ClosedLoopResult.load(getattr(r, f"to_{fmt}")(tmp_path / f"o.{fmt}"))
    np.testing.assert_array_equal(back.x_estimate, r.x_estimate)
