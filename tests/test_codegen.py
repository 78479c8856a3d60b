"""Generated C of one EPSAC step: compiled with the system C compiler, it matches the Python
controller step after step in a closed loop (unconstrained law with clipping, and the
constrained QP with active bounds), SISO and 2x2 MIMO."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from _systems import mimo, second_order
from robust_mpc import (
    DisturbanceModel,
    Epsac,
    Laguerre,
    LinearModel,
    MoveBlocking,
    NonlinearModel,
    RobustEpsac,
)
from robust_mpc.codegen import (
    CODEGEN_BACKENDS,
    CompilerNotFoundError,
    StepFunction,
    compile_flags,
    controller_state,
    find_compiler,
    step_function,
)
from robust_mpc.exceptions import InfeasibleProblemError, ProblemDefinitionError

try:
    CC: str | None = find_compiler()
except CompilerNotFoundError:
    CC = None
needs_cc = pytest.mark.skipif(
    CC is None, reason="no C compiler (cc/gcc/clang): .ci/run installs gcc"
)

SISO = second_order(Ts=0.2)


def _plant_siso(x, u, k):
    """The plant: the model with a 20 % larger gain and a load step at k = 15."""
    return SISO.step(x, 1.2 * np.asarray(u)) + (0.05 if k >= 15 else 0.0)


def _plant_mimo(model, x, u, k):
    B = np.array(model.B) @ np.diag([1.1, 0.9])
    return np.array(model.A) @ x + B @ np.asarray(u) + (0.02 if k >= 10 else 0.0)


def _closed_loop(ctrl, fun, sf: StepFunction, plant, w_of, n: int = 40, realigned=False):
    """Run the Python controller on a plant; at every step feed the generated step the same
    y, w (and its own state) and record both inputs and both internal states."""
    ctrl.reset()
    s = controller_state(ctrl)
    x = np.zeros(ctrl.model.nx)
    u_py, u_c, s_py, s_c, results, viol = [], [], [], [], [], []
    for k in range(n):
        y = ctrl.model.output(x, ctrl.last_input)
        w = np.repeat(np.atleast_1d(w_of(k))[None, :], ctrl.N2, axis=0)
        res = ctrl.step(y, w, x=x) if realigned else ctrl.step(y, w)
        args = [y, w, s, x] if realigned else [y, w, s]
        out = fun(*args)
        u, s = np.asarray(out[0], float).ravel(), np.asarray(out[1], float).ravel()
        u_py.append(res.u)
        u_c.append(u)
        s_py.append(controller_state(ctrl))
        s_c.append(s)
        results.append(res)
        viol.append(float(out[2]))
        x = plant(x, res.u, k)
    # the generated step's own check: the back-end's point holds the QP's bounds and rows
    assert max(viol) <= 1e-6, max(viol)
    return np.array(u_py), np.array(u_c), np.array(s_py), np.array(s_c), results


def _compiled(sf: StepFunction, tmp_path):
    lib = sf.compile(tmp_path)
    assert lib.exists() and lib.suffix == ".so"
    return sf.load(lib)


# ---------------------------------------------------------------------- SISO
@needs_cc
def test_siso_unconstrained_clipping_matches_python(tmp_path):
    ctrl = Epsac(
        SISO,
        12,
        3,
        alpha=0.4,
        input_weight=0.01,
        u_min=-0.8,
        u_max=0.9,
        du_min=-0.25,
        du_max=0.25,
        mode="clipping",
        disturbance=DisturbanceModel(C=(1.0, -0.6), D=(1.0, -1.0)),
    )
    sf = step_function(ctrl, name="siso_ls")
    assert sf.variant == "unconstrained" and sf.backend is None
    fun = _compiled(sf, tmp_path)
    u_py, u_c, s_py, s_c, res = _closed_loop(
        ctrl, fun, sf, _plant_siso, lambda k: 1.0 if k >= 2 else 0.0
    )
    assert sum(r.clipped for r in res) >= 3  # the saturation is exercised
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_c, s_py, rtol=0, atol=1e-9)


@needs_cc
def test_siso_constrained_daqp_matches_python_with_active_bounds(tmp_path):
    ctrl = Epsac(
        SISO,
        12,
        3,
        alpha=0.3,
        u_min=-0.8,
        u_max=0.9,
        du_max=0.3,
        disturbance=DisturbanceModel(C=(1.0, -0.5), D=(1.0, -1.0)),
    )
    # Python solves with its default qpOASES, the C with DAQP: the same QP optimum
    sf = step_function(ctrl, backend="daqp", name="siso_qp")
    assert (sf.variant, sf.backend) == ("constrained", "daqp")
    fun = _compiled(sf, tmp_path)
    u_py, u_c, s_py, s_c, res = _closed_loop(
        ctrl, fun, sf, _plant_siso, lambda k: 1.2 if k >= 2 else 0.0
    )
    # bounds active: the input sits at u_max, the rate at du_max
    assert np.isclose(u_py, 0.9, atol=1e-9).sum() >= 3
    assert (np.isclose(np.diff(u_py[:, 0]), 0.3, atol=1e-9)).sum() >= 1
    assert all(r.status.ok for r in res)
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_c, s_py, rtol=0, atol=1e-9)


@needs_cc
@pytest.mark.parametrize("backend", ["qrqp", "osqp", "highs"])
def test_other_generatable_backends_compile_and_match(tmp_path, backend):
    ctrl = Epsac(SISO, 10, 2, alpha=0.5, u_min=-1.0, u_max=1.0, du_max=0.3, solver="qrqp")
    sf = step_function(ctrl, backend=backend, name=f"siso_{backend}")
    cflags, ldflags = compile_flags(backend)
    # qrqp is self-contained C; OSQP and HiGHS are linked with the libraries of the wheel
    assert (
        (cflags == ldflags == []) if backend == "qrqp" else any(f.startswith("-l") for f in ldflags)
    )
    fun = _compiled(sf, tmp_path)
    u_py, u_c, _, _, _ = _closed_loop(ctrl, fun, sf, _plant_siso, lambda k: 1.5, n=25)
    assert np.isclose(u_py, 1.0, atol=1e-9).sum() >= 3
    # qrqp is exact where it converges; OSQP (first order) and HiGHS stop at their tolerances
    tol = 1e-9 if backend == "qrqp" else 1e-6
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=tol)


# ---------------------------------------------------------------------- MIMO
@needs_cc
@pytest.mark.parametrize("mode", ["clipping", "constrained"])
def test_mimo_2x2_matches_python(tmp_path, mode):
    model = mimo(Ts=0.1)
    ctrl = Epsac(
        model,
        10,
        3,
        alpha=[0.3, 0.5],
        output_weights=[1.0, 2.0],
        input_weight=0.02,
        u_min=[-0.5, -0.3],
        u_max=[0.6, 0.35],
        du_min=[-0.2, -0.5],
        du_max=[0.2, 0.5],
        mode=mode,
    )
    sf = step_function(ctrl, backend="daqp", name=f"mimo_{mode}")
    assert sf.variant == ("unconstrained" if mode == "clipping" else "constrained")
    fun = _compiled(sf, tmp_path)
    u_py, u_c, s_py, s_c, res = _closed_loop(
        ctrl,
        fun,
        sf,
        lambda x, u, k: _plant_mimo(model, x, u, k),
        lambda k: [2.0, -1.5] if k >= 1 else [0.0, 0.0],
    )
    at_bound = np.isclose(u_py, [0.6, 0.35], atol=1e-9) | np.isclose(u_py, [-0.5, -0.3], atol=1e-9)
    assert at_bound.sum() >= 3  # input bounds active
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_c, s_py, rtol=0, atol=1e-9)


@needs_cc
def test_robust_epsac_soft_output_bounds_match_with_daqp(tmp_path):
    # qrqp stalls on the degenerate soft output rows (in Python too): DAQP, from the wheel
    ctrl = RobustEpsac(SISO, 12, 3, alpha=0.3, u_min=-0.8, u_max=0.9, y_max=1.05, solver="daqp")
    sf = step_function(ctrl, name="robust_soft")
    assert sf.backend == "daqp"
    fun = _compiled(sf, tmp_path)
    u_py, u_c, s_py, s_c, res = _closed_loop(
        ctrl, fun, sf, _plant_siso, lambda k: 1.0 if k >= 2 else 0.0
    )
    assert sum(float(r.y_pred.max()) > 1.05 - 1e-6 for r in res) >= 2  # the bound is active
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_c, s_py, rtol=0, atol=1e-9)


@needs_cc
def test_measured_disturbance_soft_and_varying_bounds_terminal_and_input_weights(tmp_path):
    """The tuning of the spec reaches the generated step: measured-disturbance feed-forward
    with a preview, soft input bounds, input bounds varying over the horizon, a terminal
    weight and per-input move weights (2x2 MIMO, DAQP)."""
    model = mimo(Ts=0.1)
    dist_model = LinearModel([[0.8]], [[0.5]], [[1.0], [0.4]], Ts=0.1)  # d -> both outputs
    N2 = 10
    u_max = np.repeat([[0.6, 0.5]], N2, axis=0)
    u_max[4:] = [0.45, 0.4]  # tighter later in the horizon
    ctrl = Epsac(
        model,
        N2,
        3,
        alpha=[0.3, 0.5],
        input_weight=[0.02, 0.05],
        terminal_weight=[5.0, 1.0],
        u_min=-0.5,
        u_max=u_max,
        du_max=[0.3, 0.3],
        input_constraints="soft",
        measured_disturbance=dist_model,
    )
    sf = step_function(ctrl, backend="daqp", name="mimo_features")
    assert sf.nd == 1 and sf.function.name_in() == ["y", "w", "s", "d"]
    assert "disturbance_model_state" in sf.state_layout
    fun = _compiled(sf, tmp_path)
    ctrl.reset()
    s = controller_state(ctrl)
    x, xd = np.zeros(model.nx), np.zeros(1)
    u_py, u_c, s_py, s_c = [], [], [], []
    for k in range(35):
        d_prev = np.array([[0.4 if j + k >= 12 else 0.0] for j in range(N2)])  # known ahead
        y = model.output(x, ctrl.last_input) + dist_model.output(xd, d_prev[0])
        w = np.repeat([[2.0, -1.5]], N2, axis=0)
        res = ctrl.step(y, w, d=d_prev)
        out = fun(y, w, s, d_prev)
        u, s = np.asarray(out[0], float).ravel(), np.asarray(out[1], float).ravel()
        u_py.append(res.u)
        u_c.append(u)
        s_py.append(controller_state(ctrl))
        s_c.append(s)
        x = _plant_mimo(model, x, res.u, k)
        xd = dist_model.step(xd, d_prev[0])
    u_py = np.array(u_py)
    # the soft input bounds and the rate bound act (the slack weight keeps them held)
    assert np.isclose(u_py[:, 0], 0.6, atol=1e-6).sum() >= 2
    assert np.isclose(u_py[:, 1], -0.5, atol=1e-6).sum() >= 3
    assert np.isclose(u_py[0, 0], 0.3, atol=1e-9)
    np.testing.assert_allclose(np.array(u_c), u_py, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(s_c), np.array(s_py), rtol=0, atol=1e-9)


def test_realigned_structure_takes_the_measured_state():
    ctrl = Epsac(SISO, 10, 2, alpha=0.2, u_min=-1, u_max=1, structure="realigned", solver="qrqp")
    sf = step_function(ctrl)
    assert sf.realigned and sf.function.name_in() == ["y", "w", "s", "x"]
    u_py, u_c, _, _, _ = _closed_loop(
        ctrl, sf.function, sf, _plant_siso, lambda k: 0.8, n=20, realigned=True
    )
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "parameterization",
    [MoveBlocking((1, 2, 3)), Laguerre(3, 0.6)],
    ids=["blocking", "laguerre"],
)
@pytest.mark.parametrize("mode", ["clipping", "constrained"])
def test_move_parameterizations_match(parameterization, mode):
    ctrl = Epsac(
        SISO,
        12,
        alpha=0.2,
        u_min=-0.8,
        u_max=0.9,
        du_min=-0.4,
        du_max=0.4,
        parameterization=parameterization,
        mode=mode,
        solver="daqp",
    )
    sf = step_function(ctrl)
    u_py, u_c, s_py, s_c, res = _closed_loop(
        ctrl, sf.function, sf, _plant_siso, lambda k: 1.2 if k >= 2 else 0.0, n=30
    )
    assert np.isclose(u_py, 0.9, atol=1e-9).any() or any(r.clipped for r in res)
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s_c, s_py, rtol=0, atol=1e-9)


def test_function_signature_and_state_layout():
    ctrl = Epsac(SISO, 8, 2, disturbance=DisturbanceModel(C=(1.0, -0.5), D=(1.0, -1.5, 0.5)))
    sf = step_function(ctrl, name="my_step")
    f = sf.function
    assert f.name() == "my_step"
    assert f.name_in() == ["y", "w", "s"] and f.name_out() == ["u", "s_next", "qp_violation"]
    assert f.size_in(1) == (8, 1) and f.size_in(2) == (sf.n_state, 1)
    lay = sf.state_layout
    assert list(lay) == ["model_state", "last_input", "n_history[0]", "e_history[0]"]
    assert [lay[k].stop - lay[k].start for k in lay] == [SISO.nx, 1, 2, 1]
    assert sf.n_state == controller_state(ctrl).size
    u, s_next, viol = sf(0.1, np.ones((8, 1)), controller_state(ctrl))
    assert u.shape == (1,) and s_next.shape == (sf.n_state,) and viol == 0.0


@needs_cc
def test_command_line_program_reads_stdin_and_prints_the_step(tmp_path):
    model = LinearModel([[0.9]], [[0.2]], [[1.0]], Ts=0.1)
    ctrl = Epsac(model, N2=5, Nu=2, u_min=-1.0, u_max=0.8, solver="daqp")
    sf = step_function(ctrl, name="cli_step")
    exe = sf.compile_program(tmp_path, output="cli")
    s0 = controller_state(ctrl) + np.array([0.1, 0.2, 0.0, 0.0])
    numbers = [0.3, *np.linspace(1.0, 2.0, 5), *s0]
    run = subprocess.run(
        [str(exe), "cli_step"],
        input=" ".join(repr(float(v)) for v in numbers),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    printed = np.array([float(v) for v in run.stdout.split()])
    u, s_next, viol = sf(0.3, np.linspace(1.0, 2.0, 5)[:, None], s0)
    np.testing.assert_allclose(printed, np.r_[u, s_next, viol], rtol=0, atol=1e-14)
    assert u[0] == pytest.approx(0.8)  # the bound is active


def test_generated_files_have_the_function_and_its_header(tmp_path):
    ctrl = Epsac(SISO, 8, 2, u_max=1.0, solver="qrqp")
    src = step_function(ctrl, name="step_c").generate(tmp_path / "out")
    assert src == tmp_path / "out" / "step_c.c"
    header = (tmp_path / "out" / "step_c.h").read_text()
    assert "int step_c(const casadi_real** arg, casadi_real** res" in header
    assert "#include <daqp" not in src.read_text()  # qrqp is self-contained


def test_qp_violation_output_flags_a_bad_point_of_the_back_end():
    """qrqp can report success on a point that violates a bound; the generated step's own
    check says so: wherever its input differs from the exact one, qp_violation is large."""
    ctrl = Epsac(
        SISO,
        12,
        3,
        alpha=0.3,
        u_min=-0.8,
        u_max=0.9,
        du_max=0.3,
        disturbance=DisturbanceModel(C=(1.0, -0.5), D=(1.0, -1.0)),
    )
    sf = step_function(ctrl, backend="qrqp")
    s = controller_state(ctrl)
    x = np.zeros(SISO.nx)
    for k in range(30):
        y = SISO.output(x)
        w = np.full((12, 1), 1.2 if k >= 2 else 0.0)
        u_exact = ctrl.step(y, w).u  # qpOASES
        u, s, viol = sf(y, w, s)
        if abs(u[0] - u_exact[0]) > 1e-6:
            assert viol > 1e-6, (k, u, u_exact, viol)
            s = controller_state(ctrl)  # go on from the exact step
        else:
            assert viol <= 1e-9
        x = _plant_siso(x, u_exact, k)


@needs_cc
def test_failed_qp_is_a_nonzero_return(tmp_path):
    # a hard output bound out of reach of the bounded input: infeasible at the first step
    kw = dict(u_min=0.0, u_max=0.1, y_min=0.5, output_constraints="hard")
    with pytest.raises(InfeasibleProblemError):
        Epsac(SISO, 8, 2, solver="daqp", **kw).step(0.0, 1.0)
    ctrl = Epsac(SISO, 8, 2, solver="qrqp", **kw)
    fun = _compiled(step_function(ctrl, name="infeasible"), tmp_path)
    with pytest.raises(RuntimeError, match="Evaluation failed"):
        fun(0.0, np.ones((8, 1)), controller_state(ctrl))


# ---------------------------------------------------------------------- refusals
def test_nonlinear_model_is_refused():
    nl = NonlinearModel(lambda x, u: 0.9 * x + u, nx=1, nu=1, Ts=1.0, discrete=True)
    with pytest.raises(ProblemDefinitionError, match="linear models only"):
        step_function(Epsac(nl, 5, 1))


def test_backend_without_code_generation_is_refused():
    ctrl = Epsac(SISO, 8, 2, u_max=1.0)  # qpoases, the default
    with pytest.raises(ProblemDefinitionError, match="solver 'qpoases' cannot be generated"):
        step_function(ctrl)
    with pytest.raises(ProblemDefinitionError, match=r"must be one of daqp, highs, osqp, qrqp"):
        step_function(ctrl, backend="proxqp")
    assert "qpoases" not in CODEGEN_BACKENDS and "proxqp" not in CODEGEN_BACKENDS
    # the unconstrained law needs no back-end: any solver is fine, a bad name is not
    assert step_function(Epsac(SISO, 8, 2)).variant == "unconstrained"
    with pytest.raises(ProblemDefinitionError, match=r"backend 'daqpp' cannot be generated"):
        step_function(Epsac(SISO, 8, 2), backend="daqpp")


def test_unsupported_options_are_refused():
    with pytest.raises(ProblemDefinitionError, match="base='hold' only"):
        step_function(Epsac(SISO, 8, 2, base="shifted"))
    soften = Epsac(
        SISO, 8, 2, y_max=1.0, output_constraints="hard", on_infeasible="soften", solver="qrqp"
    )
    with pytest.raises(ProblemDefinitionError, match="on_infeasible must be 'raise' or"):
        step_function(soften)
    with pytest.raises(ProblemDefinitionError, match="nan_policy must be 'raise'"):
        step_function(Epsac(SISO, 8, 2, nan_policy="predict"))
    with pytest.raises(ProblemDefinitionError, match="name must be a C identifier"):
        step_function(Epsac(SISO, 8, 2), name="my-step")
    with pytest.raises(ProblemDefinitionError, match="Epsac or RobustEpsac"):
        step_function("not a controller")  # type: ignore[arg-type]
    with pytest.raises(ProblemDefinitionError, match="backend must be one of"):
        compile_flags("qpoases")
    with pytest.raises(ProblemDefinitionError, match="static linking needs backend 'daqp' or"):
        compile_flags("highs", static=True)


def test_missing_compiler_is_a_named_error(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(CompilerNotFoundError, match="no C compiler found"):
        find_compiler()


# ---------------------------------------------------------------------- the docs page
DOC = Path(__file__).resolve().parent.parent / "docs" / "codegen.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(), re.S)


@needs_cc
def test_docs_python_example_runs():
    (code,) = _blocks("python")
    exec(compile(code, str(DOC), "exec"), {"__name__": "__docs__"})


@needs_cc
def test_docs_c_loop_prints_the_python_inputs(tmp_path):
    (c_code,) = _blocks("c")
    model = LinearModel([[0.9]], [[0.2]], [[1.0]], Ts=0.1)
    ctrl = Epsac(model, N2=10, Nu=2, u_min=-1.0, u_max=1.0, du_max=0.5)
    step = step_function(ctrl, backend="daqp", name="epsac_step")
    assert step.n_state == 4 and not controller_state(ctrl).any()  # NS 4, s = {0}
    (tmp_path / "loop.c").write_text(c_code)
    exe = step.compile_program(tmp_path, [tmp_path / "loop.c"], output="loop")
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True, timeout=60)
    u_c = np.array([float(v) for v in out.stdout.split()])
    # linked with the wheel's static DAQP: the same program without a solver library
    static = step.compile_program(tmp_path, [tmp_path / "loop.c"], output="loop_s", static=True)
    out_s = subprocess.run([str(static)], capture_output=True, text=True, check=True, timeout=60)
    assert out_s.stdout == out.stdout
    x, u_py = np.zeros(1), []
    w = np.full((10, 1), 1.5)
    for _ in range(30):
        u = ctrl.step(model.output(x), w).u
        u_py.append(u[0])
        x = 0.9 * x + 0.22 * u
    assert u_c.shape == (30,) and np.isclose(u_c, 1.0, atol=1e-9).sum() >= 2
    np.testing.assert_allclose(u_c, u_py, rtol=0, atol=1e-9)
