"""C code for one step of a linear EPSAC controller, generated through CasADi.

:func:`step_function` turns a built linear :class:`~robust_mpc.controllers.Epsac` (or
:class:`~robust_mpc.robust_epsac.RobustEpsac`) into one CasADi ``Function``::

    (y, w, s[, x][, d]) -> (u, s_next, qp_violation)

* ``y`` (ny,): the measured outputs ``y(t)``;
* ``w`` (N2, ny): the set-point preview ``w(t+1..t+N2)`` (a constant set-point repeated);
* ``s`` (n_state,): the controller's internal state: the model state, the last applied
  input and the memory of the disturbance filters (:attr:`StepFunction.state_layout`);
* ``x`` (nx,): the measured plant state, only for the realigned structure;
* ``d`` (N2, nd): the measured disturbances ``d(t..t+N2-1)``, only with a
  ``measured_disturbance``;
* ``u`` (nu,): the input to apply now; ``s_next``: the internal state of the next step;
* ``qp_violation``: the largest violation of a bound or row of the QP by the back-end's
  point, checked by the generated code itself (0 for the unconstrained variant); the
  caller compares it with its tolerance (a back-end may report success on a bad point).

Feeding ``s_next`` back as ``s`` reproduces the Python loop ``u = ctrl.step(y, w).u`` step
after step. Two variants are generated:

* ``"unconstrained"`` (``mode="clipping"``, or no bound at all): ``U = K (R - Ybar)``, then
  the input is saturated to the input and rate bounds as in clipping mode;
* ``"constrained"``: the condensed QP of the step
  (:func:`~robust_mpc.condensed_qp.parametric_qp`: input, rate and output rows, soft input
  and output slacks) solved by a CasADi conic back-end whose C code CasADi generates:
  ``"qrqp"`` (self-contained C, needs only ``libm``), ``"daqp"``, ``"osqp"`` and ``"highs"``
  (the C calls the solver's library, which the casadi wheel ships with its headers:
  :func:`compile_flags`). DAQP is exact and recommended; qrqp can stop on a point that
  violates a bound while reporting success (``qp_violation`` says so). ``"qpoases"`` and
  ``"proxqp"`` cannot be generated; ``"hpipm"`` is refused (its dense form fails on the
  generated step's QP).

:meth:`StepFunction.generate` writes the ``.c`` and ``.h`` files, :meth:`StepFunction.compile`
builds a shared library with the system C compiler, :meth:`StepFunction.load` loads it back
as a CasADi ``external`` function and :meth:`StepFunction.compile_program` builds an
executable (the user's ``main``, or CasADi's command-line one).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .condensed_qp import ParametricQp, parametric_qp
from .controllers import Epsac
from .exceptions import ProblemDefinitionError, RobustMPCError
from .models import LinearModel

__all__ = [
    "CODEGEN_BACKENDS",
    "CompilerNotFoundError",
    "StepFunction",
    "compile_flags",
    "controller_state",
    "find_compiler",
    "step_function",
]

#: back-ends whose conic CasADi generates C for, with the libraries that C calls
#: (``()``: self-contained). ``qpoases`` and ``proxqp`` have no code generation in CasADi;
#: ``hpipm`` is left out (its dense form fails on the step's QP).
CODEGEN_BACKENDS: dict[str, tuple[str, ...]] = {
    "qrqp": (),
    "daqp": ("daqp",),
    "osqp": ("osqp",),
    "highs": ("highs",),
}

#: quiet, generatable options per back-end (the controller's ``solver_options`` are merged
#: over them when the back-end is the controller's own)
_CODEGEN_OPTIONS: dict[str, dict[str, Any]] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "max_iter": 1000},
    "daqp": {},
    "osqp": {
        "osqp": {
            "verbose": False,
            "eps_abs": 1e-9,
            "eps_rel": 1e-9,
            "polish": True,
            "max_iter": 50000,
        }
    },
    "highs": {"highs": {"output_flag": False}},
}


class CompilerNotFoundError(RobustMPCError):
    """No C compiler (``cc``, ``gcc`` or ``clang``, or ``$CC``) on this machine."""


# ---------------------------------------------------------------------- adapter
@dataclass(frozen=True)
class _StepData:
    """Everything the generated step needs from a controller, as plain numbers.

    Built by :func:`_controller_data`, the only place that reads the controller."""

    nx: int
    nu: int
    ny: int
    N1: int
    N2: int
    nU: int
    A: np.ndarray  # model
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    feedthrough: bool
    md: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool] | None  # (A, B, C, D, ft)
    nd: int
    qp: ParametricQp  # the condensed QP, affine in the step's numbers
    M0: np.ndarray  # first row of the move basis: du(t|t) = M0 . U_i
    alpha: np.ndarray
    u_min: np.ndarray  # bounds of u(t|t) (clipping)
    u_max: np.ndarray
    du_min: np.ndarray
    du_max: np.ndarray
    constrained: bool  # the step solves a QP (False: the least-squares law + clipping)
    realigned: bool
    predictors: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, bool], ...]  # (c, d, P, const)


def _controller_data(ctrl: Epsac) -> _StepData:
    """Read what the generated step needs from a built linear controller: the parametric
    condensed QP (:func:`~robust_mpc.condensed_qp.parametric_qp`) and the disturbance
    filters (their prediction matrices are the predictors' own)."""
    model = ctrl.model
    assert isinstance(model, LinearModel)
    preds = []
    for dist in ctrl.disturbance:
        p = dist.predictor(ctrl.N2)
        preds.append(
            (np.asarray(p._c, float), np.asarray(p._d, float), np.array(p._P), p._constant)
        )
    mdm = ctrl.measured_disturbance
    md = None
    if mdm is not None:
        md = (
            np.array(mdm.A),
            np.array(mdm.B),
            np.array(mdm.C),
            np.array(mdm.D),
            bool(np.any(mdm.D)),
        )
    return _StepData(
        nx=model.nx,
        nu=ctrl.nu,
        ny=ctrl.ny,
        N1=ctrl.N1,
        N2=ctrl.N2,
        nU=ctrl.nU,
        A=np.array(model.A),
        B=np.array(model.B),
        C=np.array(model.C),
        D=np.array(model.D),
        feedthrough=bool(np.any(model.D)),
        md=md,
        nd=int(ctrl.nd) if mdm is not None else 0,
        qp=parametric_qp(ctrl),
        M0=np.array(ctrl.M[0]),
        alpha=np.array(ctrl.alpha),
        u_min=np.array(ctrl.u_min),
        u_max=np.array(ctrl.u_max),
        du_min=np.array(ctrl.du_min),
        du_max=np.array(ctrl.du_max),
        constrained=bool(ctrl.mode == "constrained" and ctrl._constrained),
        realigned=ctrl.structure == "realigned",
        predictors=tuple(preds),
    )


def _state_parts(ctrl: Epsac) -> list[tuple[str, np.ndarray]]:
    """The controller's internal state, in the order of the packed state vector."""
    parts = [("model_state", ctrl.model_state), ("last_input", ctrl.last_input)]
    for i, pred in enumerate(ctrl._predictors):
        parts.append((f"n_history[{i}]", np.array(pred._n_hist)))
        parts.append((f"e_history[{i}]", np.array(pred._e_hist)))
    if ctrl.measured_disturbance is not None:
        parts.append(("disturbance_model_state", np.array(ctrl._xd)))
    return parts


def controller_state(ctrl: Epsac) -> np.ndarray:
    """The packed internal state ``s`` of a Python controller (after :meth:`Epsac.reset`:
    the initial state of the generated step), laid out as :attr:`StepFunction.state_layout`.

    Parameters
    ----------
    ctrl : Epsac
        a linear controller accepted by :func:`step_function`.
    """
    _check_supported(ctrl)
    return np.concatenate([part for _, part in _state_parts(ctrl)])


# ---------------------------------------------------------------------- checks
def _check_supported(ctrl: Any) -> None:
    if not isinstance(ctrl, Epsac):
        raise ProblemDefinitionError(
            f"code generation needs an Epsac or RobustEpsac controller (got {type(ctrl).__name__})"
        )
    if not isinstance(ctrl.model, LinearModel):
        raise ProblemDefinitionError(
            "code generation supports linear models only: the NEPSAC iteration of a "
            f"{type(ctrl.model).__name__} has no fixed QP (got model={ctrl.model!r})"
        )
    if ctrl.base != "hold":
        raise ProblemDefinitionError(
            "code generation supports base='hold' only: the generated step keeps no previous "
            f"input sequence (got base={ctrl.base!r})"
        )
    if ctrl.nan_policy != "raise":
        raise ProblemDefinitionError(
            "code generation does not replace non-finite measurements: nan_policy must be "
            f"'raise' (got nan_policy={ctrl.nan_policy!r}); the C caller checks its sensors"
        )
    if (
        ctrl.mode == "constrained"
        and ctrl._has_out_rows
        and ctrl.output_constraints == "hard"
        and ctrl.on_infeasible == "soften"
    ):
        raise ProblemDefinitionError(
            "code generation cannot re-solve an infeasible step with soft output bounds: "
            "on_infeasible must be 'raise' or 'fallback' with hard output constraints "
            "(got on_infeasible='soften'); or use output_constraints='soft'"
        )


def _resolve_backend(ctrl: Epsac, backend: str | None) -> str:
    name = ctrl.solver if backend is None else backend
    allowed = ", ".join(sorted(CODEGEN_BACKENDS))
    if name not in CODEGEN_BACKENDS:
        what = "the controller's solver" if backend is None else "backend"
        raise ProblemDefinitionError(
            f"{what} {name!r} cannot be generated as C by CasADi; backend must be one of "
            f"{allowed} (got {name!r}); pass backend='daqp' (exact; C linked with the DAQP "
            "library of the casadi wheel) or backend='qrqp' (self-contained C)"
        )
    return name


def _backend_options(ctrl: Epsac, name: str) -> dict[str, Any]:
    opts: dict[str, Any] = {
        k: (dict(x) if isinstance(x, dict) else x) for k, x in _CODEGEN_OPTIONS[name].items()
    }
    if name == ctrl.solver:
        for key, val in ctrl.solver_options.items():
            if isinstance(val, dict) and isinstance(opts.get(key), dict):
                opts[key] = {**opts[key], **val}
            else:
                opts[key] = val
    opts["error_on_fail"] = True  # the generated function returns non-zero on failure
    return opts


# ---------------------------------------------------------------------- the step
@dataclass(frozen=True)
class StepFunction:
    """One EPSAC step as a CasADi function ``(y, w, s[, x][, d]) -> (u, s_next,
    qp_violation)``.

    Attributes
    ----------
    function : casadi.Function
        the step; callable from Python (``function(y, w, s)``) and the source of the C code.
    name : str
        name of the C function (and of the generated files).
    variant : {"unconstrained", "constrained"}
        least-squares law with clipping, or the QP solved by ``backend``.
    backend : str or None
        the conic back-end of the constrained variant (None for the unconstrained one).
    state_layout : dict of str to slice
        where each part of the internal state lies in ``s``: ``model_state`` (nx),
        ``last_input`` (nu), ``n_history[i]`` and ``e_history[i]`` per output (the memory of
        the ``C/D`` disturbance filter, newest first), ``disturbance_model_state`` (with a
        measured disturbance).
    n_state, nx, nu, ny, N2 : int
        sizes: ``s`` has ``n_state`` entries, ``w`` is (N2, ny).
    realigned : bool
        the function takes the measured plant state ``x`` as fourth input.
    nd : int
        number of measured disturbances (0: none); with them, the function takes their
        preview ``d`` (N2, nd) of ``d(t..t+N2-1)`` as last input.
    """

    function: ca.Function
    name: str
    variant: str
    backend: str | None
    state_layout: dict[str, slice]
    n_state: int
    nx: int
    nu: int
    ny: int
    N2: int
    realigned: bool = False
    nd: int = 0

    def __call__(
        self, y: Any, w: Any, s: Any, x: Any = None, d: Any = None
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Evaluate the step in Python (CasADi's virtual machine): ``(u, s_next,
        qp_violation)``."""
        args = [np.reshape(np.asarray(y, float), (self.ny, 1)), np.asarray(w, float), s]
        if self.realigned:
            args.append(x)
        if self.nd:
            args.append(np.asarray(d, float))
        out = self.function(*args)
        return (
            np.asarray(out[0], float).ravel(),
            np.asarray(out[1], float).ravel(),
            float(out[2]),
        )

    def generate(self, directory: str | Path, *, main: bool = False) -> Path:
        """Write ``<name>.c`` and ``<name>.h`` into ``directory``; returns the ``.c`` path.

        Parameters
        ----------
        directory : path
            created when missing.
        main : bool
            also generate CasADi's command-line ``main`` (reads the inputs from stdin,
            prints the outputs), for a stand-alone program.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        gen = ca.CodeGenerator(f"{self.name}.c", {"with_header": True, "main": bool(main)})
        gen.add(self.function)
        cwd = os.getcwd()
        try:  # CasADi writes next to the current directory
            os.chdir(directory)
            gen.generate()
        finally:
            os.chdir(cwd)
        return directory / f"{self.name}.c"

    def compile(self, directory: str | Path, *, compiler: str | None = None) -> Path:
        """Generate the C code and build a shared library ``lib<name>.so`` in ``directory``
        with the system C compiler; returns the library's path.

        Raises
        ------
        CompilerNotFoundError
            no C compiler on this machine.
        RobustMPCError
            the compiler failed (its output is in the message).
        """
        cc = compiler or find_compiler()
        src = self.generate(directory)
        lib = src.with_name(f"lib{self.name}.so")
        cflags, ldflags = compile_flags(self.backend)
        cmd = [cc, "-O2", "-fPIC", "-shared", *cflags, str(src), "-o", str(lib), *ldflags, "-lm"]
        _run_compiler(cmd)
        return lib

    def compile_program(
        self,
        directory: str | Path,
        sources: Sequence[str | Path] = (),
        *,
        output: str = "program",
        compiler: str | None = None,
        static: bool = False,
    ) -> Path:
        """Generate the C code and build an executable from it and the user's C ``sources``
        (one of them holds ``main``, which includes ``<name>.h``); returns its path.

        Without ``sources``, the program is CasADi's command-line ``main``: run as
        ``program <name>``, it reads the inputs' numbers (``y``, ``w`` column-major, ``s``,
        ...) from standard input and prints the outputs' (``u``, ``s_next``,
        ``qp_violation``). ``static``: link the solver's static library
        (:func:`compile_flags`).

        Raises
        ------
        CompilerNotFoundError, RobustMPCError
            as :meth:`compile`.
        """
        cc = compiler or find_compiler()
        src = self.generate(directory, main=not sources)
        exe = src.with_name(output)
        cflags, ldflags = compile_flags(self.backend, static=static)
        cmd = [
            cc,
            "-O2",
            f"-I{src.parent}",
            *cflags,
            *[str(s) for s in sources],
            str(src),
            "-o",
            str(exe),
            *ldflags,
            "-lm",
        ]
        _run_compiler(cmd)
        return exe

    def load(self, library: str | Path) -> ca.Function:
        """The compiled step as a CasADi ``external`` function (same inputs and outputs)."""
        return ca.external(self.name, str(library))


def _run_compiler(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RobustMPCError(
            f"compiling the generated step failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}"
        )


def find_compiler() -> str:
    """The system C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return str(shutil.which(cand))
    raise CompilerNotFoundError(
        "no C compiler found: set CC or install one (Debian: apt-get install gcc)"
    )


def compile_flags(backend: str | None, *, static: bool = False) -> tuple[list[str], list[str]]:
    """Compiler and linker flags for the C of a back-end: ``(cflags, ldflags)``.

    ``qrqp`` (and the unconstrained variant, ``backend=None``) need none; the other
    generatable back-ends are compiled against the headers and libraries that the casadi
    wheel ships (``casadi/include`` and the ``casadi`` package folder).

    Parameters
    ----------
    backend : str or None
        one of :data:`CODEGEN_BACKENDS`, or None for the unconstrained variant.
    static : bool
        link the static library the wheel ships (``libdaqpstat.a``, ``libosqpstatic.a``)
        instead of the shared one: a program that needs no solver library at run time
        (DAQP and OSQP only).

    Raises
    ------
    ProblemDefinitionError
        an unknown back-end, or ``static`` for one without a static library.
    RobustMPCError
        the installed casadi lacks the back-end's header or library."""
    if backend is None or not CODEGEN_BACKENDS.get(backend, ()):
        if backend is not None and backend not in CODEGEN_BACKENDS:
            raise ProblemDefinitionError(
                f"backend must be one of {', '.join(sorted(CODEGEN_BACKENDS))} (got {backend!r})"
            )
        return [], []
    root = Path(ca.__file__).resolve().parent
    inc = root / "include"
    cflags = [f"-I{inc}"]
    if backend == "highs":
        cflags.append(f"-I{inc / 'highs'}")
    for lib in CODEGEN_BACKENDS[backend]:
        if not any(root.glob(f"lib{lib}.*")):
            raise RobustMPCError(
                f"the C of backend {backend!r} links against lib{lib}, which the installed "
                f"casadi ({root}) does not ship; use backend='qrqp' or build {lib} yourself"
            )
    header = inc / _HEADERS[backend]
    if not header.is_file():
        raise RobustMPCError(
            f"the C of backend {backend!r} includes {_HEADERS[backend]}, which the installed "
            f"casadi ({inc}) does not ship; use backend='qrqp' or install its headers"
        )
    if static:
        if backend not in _STATIC:
            raise ProblemDefinitionError(
                f"static linking needs backend {' or '.join(map(repr, _STATIC))} "
                f"(got {backend!r}: the casadi wheel ships no static library of it)"
            )
        archive = root / _STATIC[backend]
        if not archive.is_file():
            raise RobustMPCError(f"the installed casadi does not ship {archive}")
        return cflags, [str(archive)]
    ldflags = [f"-L{root}", f"-Wl,-rpath,{root}"]
    ldflags += [f"-l{lib}" for lib in CODEGEN_BACKENDS[backend]]
    return cflags, ldflags


#: the header each generated back-end includes (relative to casadi/include)
_HEADERS = {"daqp": "daqp/api.h", "osqp": "osqp/osqp.h", "highs": "highs/interfaces/highs_c_api.h"}
#: the static libraries of the casadi wheel
_STATIC = {"daqp": "libdaqpstat.a", "osqp": "libosqpstatic.a"}


def step_function(
    ctrl: Epsac, *, backend: str | None = None, name: str = "epsac_step"
) -> StepFunction:
    """One step of a built linear controller as a CasADi function, ready for C generation.

    Parameters
    ----------
    ctrl : Epsac or RobustEpsac
        a linear controller with ``base="hold"``. Its tuning, bounds and disturbance models
        are compiled in; the declared output bounds (``y_min``/``y_max`` at construction)
        are constants of the generated step (per-step bounds and ``u_base`` of
        :meth:`Epsac.step` are not inputs). The solving strategy options (``screening``,
        ``unconstrained_first``, warm starts) only change how Python reaches the same QP
        optimum: the generated step solves the full QP.
    backend : str, optional
        conic back-end of the constrained variant, default the controller's ``solver``;
        one of :data:`CODEGEN_BACKENDS`. Ignored by the unconstrained variant.
    name : str
        name of the C function, a C identifier.

    Raises
    ------
    ProblemDefinitionError
        a nonlinear model, ``base="shifted"``, a back-end without code generation, hard
        output bounds softened on infeasibility, or a bad name.
    """
    _check_supported(ctrl)
    if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
        raise ProblemDefinitionError(f"name must be a C identifier (got {name!r})")
    data = _controller_data(ctrl)
    if backend is not None:
        _resolve_backend(ctrl, backend)  # a misspelled name is an error in either variant
    bk = _resolve_backend(ctrl, backend) if data.constrained else None
    layout: dict[str, slice] = {}
    start = 0
    for part_name, part in _state_parts(ctrl):
        layout[part_name] = slice(start, start + part.size)
        start += part.size
    fun = _build(data, layout, start, name, bk, _backend_options(ctrl, bk) if bk else {})
    return StepFunction(
        function=fun,
        name=name,
        variant="constrained" if bk else "unconstrained",
        backend=bk,
        state_layout=layout,
        n_state=start,
        nx=data.nx,
        nu=data.nu,
        ny=data.ny,
        N2=data.N2,
        realigned=data.realigned,
        nd=data.nd,
    )


# ---------------------------------------------------------------------- building
def _dm(a: np.ndarray) -> ca.DM:
    return ca.DM(np.asarray(a, dtype=float))


def _build(
    d: _StepData,
    layout: dict[str, slice],
    n_state: int,
    name: str,
    backend: str | None,
    options: dict[str, Any],
) -> ca.Function:
    nu = d.nu
    y = ca.MX.sym("y", d.ny)
    w = ca.MX.sym("w", d.N2, d.ny)
    s = ca.MX.sym("s", n_state)
    x_meas = ca.MX.sym("x", d.nx) if d.realigned else None
    dist = ca.MX.sym("d", d.N2, d.nd) if d.md is not None else None
    xm = x_meas if x_meas is not None else s[layout["model_state"]]
    u_prev = s[layout["last_input"]]

    # disturbance n(t) = y(t) - x(t) and its prediction over rows N1..N2
    x_out = _dm(d.C) @ xm
    if d.feedthrough:
        x_out = x_out + _dm(d.D) @ u_prev
    theta: dict[str, Any] = {"x": xm, "u_prev": u_prev}
    xd_next = None
    if d.md is not None and dist is not None:
        Ad, Bd, Cd, Dd, ft = d.md
        xd = s[layout["disturbance_model_state"]]
        d0 = dist[0, :].T
        x_out = x_out + _dm(Cd) @ xd + (_dm(Dd) @ d0 if ft else 0)
        xd_next = _dm(Ad) @ xd + _dm(Bd) @ d0
        theta["x_d"] = xd
        theta["d"] = ca.vec(dist)  # d(t..t+N2-1), input-major
    n_t = y - x_out
    theta["n"], hist_next = _filters(d, layout, s, n_t)
    theta["r"] = _reference(d, y, w)

    # the optimal moves: the least-squares law, or the condensed QP
    qp = d.qp
    if backend is None:
        ybase = _affine(None, qp.ybase_params, theta, qp.K.shape[1])
        U = _dm(qp.K) @ (theta["r"] - ybase)
        viol: Any = ca.MX(0.0)
    else:
        U, viol = _qp_moves(qp, theta, backend, options)
    Nu = d.nU // nu
    du_now = ca.vertcat(*[ca.dot(_dm(d.M0), U[i * Nu : (i + 1) * Nu]) for i in range(nu)])
    u_now = u_prev + du_now
    if backend is None:
        u_now = _clip(u_now, d.u_min, d.u_max, None)
        u_now = _clip(u_now, d.du_min, d.du_max, u_prev)

    x_next = xm if d.realigned else _dm(d.A) @ xm + _dm(d.B) @ u_now
    s_next = ca.vertcat(x_next, u_now, *hist_next, *([xd_next] if xd_next is not None else []))
    inputs, names = [y, w, s], ["y", "w", "s"]
    if x_meas is not None:
        inputs.append(x_meas)
        names.append("x")
    if dist is not None:
        inputs.append(dist)
        names.append("d")
    return ca.Function(name, inputs, [u_now, s_next, viol], names, ["u", "s_next", "qp_violation"])


def _filters(
    d: _StepData, layout: dict[str, slice], s: ca.MX, n_t: ca.MX
) -> tuple[ca.MX, list[ca.MX]]:
    """The ``C/D`` filters: record ``n(t)``, recover ``e(t) = D/C n(t)``, predict
    ``n(t+k|t)`` over rows N1..N2 (output-major); returns it and the filters' next memory."""
    n_pred_parts, hist_next = [], []
    for i, (c, dd, P, const) in enumerate(d.predictors):
        n_hist = s[layout[f"n_history[{i}]"]]
        e_hist = s[layout[f"e_history[{i}]"]]
        e_t = n_t[i]
        if dd.size:
            e_t = e_t + ca.dot(_dm(dd), n_hist[: dd.size])
        if c.size:
            e_t = e_t - ca.dot(_dm(c), e_hist[: c.size])
        n_new = ca.vertcat(n_t[i], n_hist[:-1]) if n_hist.numel() > 1 else n_t[i]
        e_new = ca.vertcat(e_t, e_hist[:-1]) if e_hist.numel() > 1 else e_t
        hist_next += [n_new, e_new]
        if const:
            pred = ca.repmat(n_new[0], d.N2, 1)
        else:
            pred = _dm(P) @ ca.vertcat(n_new, e_new)
        n_pred_parts.append(pred[d.N1 - 1 :])
    return ca.vertcat(*n_pred_parts), hist_next


def _reference(d: _StepData, y: ca.MX, w: ca.MX) -> ca.MX:
    """``r(t+k|t) = alpha r(t+k-1|t) + (1 - alpha) w(t+k)``, ``r(t|t) = y(t)``, rows
    N1..N2 stacked output-major."""
    R_parts = []
    for i in range(d.ny):
        a = float(d.alpha[i])
        if a == 0.0:
            r = w[:, i]
        else:
            rows = []
            prev = y[i]
            for k in range(d.N2):
                prev = (1.0 - a) * w[k, i] + a * prev
                rows.append(prev)
            r = ca.vertcat(*rows)
        R_parts.append(r[d.N1 - 1 :])
    return ca.vertcat(*R_parts)


def _clip(u: ca.MX, lo: np.ndarray, hi: np.ndarray, offset: ca.MX | None) -> ca.MX:
    """``np.clip(u, offset + lo, offset + hi)`` per entry (infinite bounds left out)."""
    parts = []
    for i in range(u.numel()):
        ui = u[i]
        if np.isfinite(lo[i]):
            ui = ca.fmax(ui, float(lo[i]) if offset is None else offset[i] + float(lo[i]))
        if np.isfinite(hi[i]):
            ui = ca.fmin(ui, float(hi[i]) if offset is None else offset[i] + float(hi[i]))
        parts.append(ui)
    return ca.vertcat(*parts)


def _affine(const: np.ndarray | None, mats: Any, theta: dict[str, Any], n: int) -> ca.MX:
    """``const + sum_p mats[p] @ theta[p]`` over the parameters of ``theta``."""
    out: Any = _dm(np.zeros(n) if const is None else const)
    for p, mat in mats.items():
        if p in theta and np.any(mat):
            out = out + _dm(mat) @ theta[p]
    return out


def _qp_moves(
    qp: ParametricQp, theta: dict[str, Any], backend: str, options: dict[str, Any]
) -> tuple[ca.MX, ca.MX]:
    """``U`` from the condensed QP ``min 0.5 z'Hz + g'z``, ``z = [U, slacks]``.

    Identical rows of ``A`` are merged (the tightest bounds kept) and unit rows become
    variable bounds: the same feasible set, the same optimum, and no duplicated active
    rows for the back-end. The declared output bounds are constants. Returns ``U`` and
    the largest violation of a bound or row by the back-end's point (0 when feasible)."""
    nz = qp.H.shape[0]
    g = _affine(qp.g_const, qp.g_params, theta, nz)
    zero = {p: np.zeros(sz) for p, sz in qp.parameters if p not in qp.defaults}
    const = qp.evaluate(**zero)  # the constant parts, declared output bounds included
    groups: dict[bytes, tuple[np.ndarray, list[Any], list[Any]]] = {}
    for k in range(qp.A.shape[0]):
        row = qp.A[k]
        if not np.any(row):
            continue
        lo = _bound(const.lba[k], qp.lba_params, theta, k)
        hi = _bound(const.uba[k], qp.uba_params, theta, k)
        if lo is None and hi is None:
            continue
        _, lows, highs = groups.setdefault(row.tobytes(), (row, [], []))
        if lo is not None:
            lows.append(lo)
        if hi is not None:
            highs.append(hi)
    lbx: list[Any] = [float(v) for v in qp.lbx]
    ubx: list[Any] = [float(v) for v in qp.ubx]
    A_rows, lba, uba = [], [], []
    for row, lows, highs in groups.values():
        nzi = np.flatnonzero(row)
        if nzi.size == 1 and row[nzi[0]] == 1.0:
            j = int(nzi[0])
            lbx[j] = _combine([lbx[j], *lows] if np.isfinite(lbx[j]) else lows, ca.fmax, -np.inf)
            ubx[j] = _combine([ubx[j], *highs] if np.isfinite(ubx[j]) else highs, ca.fmin, np.inf)
            continue
        A_rows.append(row)
        lba.append(_combine(lows, ca.fmax, -np.inf))
        uba.append(_combine(highs, ca.fmin, np.inf))
    A = np.array(A_rows).reshape(len(A_rows), nz)
    m = A.shape[0]
    a_sp = ca.DM(A).sparsity() if m else ca.Sparsity(0, nz)
    solver = ca.conic(
        f"qp_{backend}",
        _plugin(backend),
        {"h": ca.Sparsity.dense(nz, nz), "a": a_sp},
        dict(options),
    )
    lba_v, uba_v, lbx_v, ubx_v = _vec(lba, m), _vec(uba, m), _vec(lbx, nz), _vec(ubx, nz)
    sol = solver(
        h=_dm(0.5 * (qp.H + qp.H.T)),
        g=g,
        a=ca.DM(A) if m else ca.DM(0, nz),
        lba=lba_v,
        uba=uba_v,
        lbx=lbx_v,
        ubx=ubx_v,
    )
    z = sol["x"]
    # our own check of the returned point: the largest violation of a bound or row
    viol = ca.mmax(ca.vertcat(0, lbx_v - z, z - ubx_v))
    if m:
        Az = ca.DM(A) @ z
        viol = ca.fmax(viol, ca.mmax(ca.vertcat(lba_v - Az, Az - uba_v)))
    return z[: qp.n_moves], viol


def _bound(const: float, mats: Any, theta: dict[str, Any], k: int) -> Any:
    """Row ``k`` of an affine bound, or None where it is infinite (a free side)."""
    if not np.isfinite(const):
        return None
    out: Any = float(const)
    for p, mat in mats.items():
        if p in theta and np.any(mat[k]):
            out = out + ca.dot(_dm(mat[k]), theta[p])
    return out


def _combine(vals: list[Any], fn: Any, default: float) -> Any:
    if not vals:
        return default
    out = vals[0]
    for val in vals[1:]:
        out = fn(out, val)
    return out


def _vec(vals: list[Any], n: int) -> Any:
    if n == 0:
        return ca.DM(0, 1)
    return ca.vertcat(
        *[ca.MX(float(np.clip(x, -1e20, 1e20))) if isinstance(x, float) else x for x in vals]
    )


def _plugin(backend: str) -> str:
    from .qp import BACKENDS

    return BACKENDS[backend].plugin
