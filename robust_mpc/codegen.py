"""C code for one step of a linear EPSAC controller, generated through CasADi.

:func:`step_function` turns a built linear :class:`~robust_mpc.controllers.Epsac` (or
:class:`~robust_mpc.robust_epsac.RobustEpsac`) into one CasADi ``Function``::

    (y, w, s[, x]) -> (u, s_next)

* ``y`` (ny,): the measured outputs ``y(t)``;
* ``w`` (N2, ny): the set-point preview ``w(t+1..t+N2)`` (a constant set-point repeated);
* ``s`` (n_state,): the controller's internal state: the model state, the last applied
  input and the memory of the disturbance filters (:attr:`StepFunction.state_layout`);
* ``x`` (nx,): the measured plant state, only for the realigned structure;
* ``u`` (nu,): the input to apply now; ``s_next``: the internal state of the next step.

Feeding ``s_next`` back as ``s`` reproduces the Python loop ``u = ctrl.step(y, w).u`` step
after step. Two variants are generated:

* ``"unconstrained"`` (``mode="clipping"``, or no bound at all): ``U = K (R - Ybar)``, then
  the input is saturated to the input and rate bounds as in clipping mode;
* ``"constrained"``: the condensed QP of the step (input, rate and output rows, soft
  output slacks) solved by a CasADi conic back-end whose C code CasADi generates:
  ``"qrqp"`` (self-contained C, needs only ``libm``), ``"daqp"``, ``"osqp"`` and ``"highs"``
  (the C calls the solver's library, which the casadi wheel ships with its headers:
  :func:`compile_flags`). ``"qpoases"`` and ``"proxqp"`` cannot be generated; ``"hpipm"``
  is refused (its dense form fails on the generated step's QP).

:meth:`StepFunction.generate` writes the ``.c`` and ``.h`` files, :meth:`StepFunction.compile`
builds a shared library with the system C compiler and :meth:`StepFunction.load` loads it
back as a CasADi ``external`` function.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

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
    Obs: np.ndarray  # Ybar = Obs xm + S u_prev + n_pred (rows N1..N2, output-major)
    S: np.ndarray
    K: np.ndarray  # U = K (R - Ybar), the unconstrained law
    M: np.ndarray  # (N2, Nu) move basis
    G: np.ndarray  # prediction matrix (output rows)
    Gc: np.ndarray  # matrix of the cost (G for EPSAC, G_C for Robust EPSAC)
    hessian: np.ndarray  # G_c' Q G_c + input_weight I (U'HU + 2fU form)
    row_weights: np.ndarray
    alpha: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    du_min: np.ndarray
    du_max: np.ndarray
    y_rows: bool  # output rows in the QP
    y_lo: np.ndarray  # (ny*n_rows,) declared output bounds, output-major
    y_hi: np.ndarray
    soft: bool
    slack_weight: tuple[float, float]
    constrained: bool  # the step solves a QP (False: the least-squares law + clipping)
    realigned: bool
    predictors: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, bool], ...]  # (c, d, P, const)


def _controller_data(ctrl: Epsac) -> _StepData:
    """Read what the generated step needs from a built linear controller (the one place that
    touches the controller's internals: ``_K``, ``_O``, ``_S_hold``, the predictors)."""
    model = ctrl.model
    assert isinstance(model, LinearModel)
    preds = []
    for dist in ctrl.disturbance:
        p = dist.predictor(ctrl.N2)
        preds.append(
            (np.asarray(p._c, float), np.asarray(p._d, float), np.array(p._P), p._constant)
        )
    has_rows = bool(ctrl._has_out_rows)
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
        feedthrough=bool(model._has_feedthrough),
        Obs=np.array(ctrl._O),
        S=np.array(ctrl._S_hold),
        K=np.array(ctrl._K),
        M=np.array(ctrl.M),
        G=np.array(ctrl.G),
        Gc=np.array(ctrl.cost_G),
        hessian=np.array(ctrl.hessian),
        row_weights=ctrl.row_weights,
        alpha=np.array(ctrl.alpha),
        u_min=np.array(ctrl.u_min),
        u_max=np.array(ctrl.u_max),
        du_min=np.array(ctrl.du_min),
        du_max=np.array(ctrl.du_max),
        y_rows=has_rows,
        y_lo=np.array(ctrl._ylo_default),
        y_hi=np.array(ctrl._yhi_default),
        soft=ctrl.output_constraints == "soft",
        slack_weight=tuple(ctrl.slack_weight),  # type: ignore[arg-type]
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
    """One EPSAC step as a CasADi function ``(y, w, s[, x]) -> (u, s_next)``.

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
        the ``C/D`` disturbance filter, newest first).
    n_state, nx, nu, ny, N2 : int
        sizes: ``s`` has ``n_state`` entries, ``w`` is (N2, ny).
    realigned : bool
        the function takes the measured plant state ``x`` as fourth input.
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
    _libraries: tuple[str, ...] = field(default=(), repr=False)

    def __call__(self, y: Any, w: Any, s: Any, x: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the step in Python (CasADi's virtual machine): ``(u, s_next)``."""
        args = [np.reshape(np.asarray(y, float), (self.ny, 1)), np.asarray(w, float), s]
        if self.realigned:
            args.append(x)
        out = self.function(*args)
        return np.asarray(out[0], float).ravel(), np.asarray(out[1], float).ravel()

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
        sources: list[str | Path],
        *,
        output: str = "program",
        compiler: str | None = None,
    ) -> Path:
        """Generate the C code and build an executable from it and the user's C ``sources``
        (one of them holds ``main``, which includes ``<name>.h``); returns its path.

        Raises
        ------
        CompilerNotFoundError, RobustMPCError
            as :meth:`compile`.
        """
        cc = compiler or find_compiler()
        src = self.generate(directory)
        exe = src.with_name(output)
        cflags, ldflags = compile_flags(self.backend)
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


def compile_flags(backend: str | None) -> tuple[list[str], list[str]]:
    """Compiler and linker flags for the C of a back-end: ``(cflags, ldflags)``.

    ``qrqp`` (and the unconstrained variant, ``backend=None``) need none; the other
    generatable back-ends are compiled against the headers and libraries that the casadi
    wheel ships (``casadi/include`` and the ``casadi`` package folder)."""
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
    ldflags = [f"-L{root}", f"-Wl,-rpath,{root}"]
    ldflags += [f"-l{lib}" for lib in CODEGEN_BACKENDS[backend]]
    return cflags, ldflags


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
        _libraries=CODEGEN_BACKENDS.get(bk, ()) if bk else (),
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
    ny, nu = d.ny, d.nu
    y = ca.MX.sym("y", ny)
    w = ca.MX.sym("w", d.N2, ny)
    s = ca.MX.sym("s", n_state)
    x_meas = ca.MX.sym("x", d.nx) if d.realigned else None
    xm = x_meas if x_meas is not None else s[layout["model_state"]]
    u_prev = s[layout["last_input"]]

    # disturbance n(t) = y(t) - x(t) and its prediction over rows N1..N2
    x_out = _dm(d.C) @ xm
    if d.feedthrough:
        x_out = x_out + _dm(d.D) @ u_prev
    n_t = y - x_out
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
    n_pred = ca.vertcat(*n_pred_parts)

    # reference r(t+k|t) = alpha r(t+k-1|t) + (1 - alpha) w(t+k), r(t|t) = y(t)
    R_parts = []
    for i in range(ny):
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
    R = ca.vertcat(*R_parts)

    # base response (held base input) and the optimal deviations
    ybase = _dm(d.Obs) @ xm + _dm(d.S) @ u_prev + n_pred
    e = R - ybase
    if backend is None:
        U = _dm(d.K) @ e
    else:
        U = _qp_moves(d, e, ybase, u_prev, backend, options)
    first = d.M[0]  # du(t|t) = M[0] . U_i per input
    du_now = ca.vertcat(
        *[ca.dot(_dm(first), U[i * (d.nU // nu) : (i + 1) * (d.nU // nu)]) for i in range(nu)]
    )
    u_now = u_prev + du_now
    if backend is None:
        u_now = _clip(u_now, d.u_min, d.u_max, None)
        u_now = _clip(u_now, d.du_min, d.du_max, u_prev)

    x_next = xm if d.realigned else _dm(d.A) @ xm + _dm(d.B) @ u_now
    s_next = ca.vertcat(x_next, u_now, *hist_next)
    inputs = [y, w, s] + ([x_meas] if x_meas is not None else [])
    names = ["y", "w", "s"] + (["x"] if x_meas is not None else [])
    return ca.Function(name, inputs, [u_now, s_next], names, ["u", "s_next"])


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


def _input_rows(
    d: _StepData, u_prev: ca.MX
) -> tuple[list[tuple[int, list[ca.MX], list[ca.MX]]], list[tuple[np.ndarray, list, list]]]:
    """The input and rate constraints of the moves: unit rows as variable bounds
    ``(index, lows, highs)``, the others as linear rows ``(row, lows, highs)`` (identical rows
    merged; with the held base the offsets are ``u_prev`` for input rows, 0 for rate rows)."""
    Nu = d.nU // d.nu
    Drate = np.vstack([d.M[:1], np.diff(d.M, axis=0)])
    bounds: dict[int, tuple[list, list]] = {}
    rows: dict[bytes, tuple[np.ndarray, list, list]] = {}
    for i in range(d.nu):
        for R, lo, hi, off in (
            (d.M, d.u_min[i], d.u_max[i], u_prev[i]),
            (Drate, d.du_min[i], d.du_max[i], None),
        ):
            if not (np.isfinite(lo) or np.isfinite(hi)):
                continue
            lo_e = None if not np.isfinite(lo) else (float(lo) if off is None else float(lo) - off)
            hi_e = None if not np.isfinite(hi) else (float(hi) if off is None else float(hi) - off)
            seen: set[bytes] = set()
            for j in range(d.N2):
                r = R[j]
                if not np.any(r):
                    continue
                key = np.round(r, 14).tobytes()
                if key in seen:
                    continue
                seen.add(key)
                nz = np.flatnonzero(r)
                if nz.size == 1 and r[nz[0]] == 1.0:
                    lows, highs = bounds.setdefault(i * Nu + int(nz[0]), ([], []))
                else:
                    full = np.zeros(d.nU)
                    full[i * Nu : (i + 1) * Nu] = r
                    fkey = key + bytes([i])
                    _, lows, highs = rows.setdefault(fkey, (full, [], []))
                if lo_e is not None:
                    lows.append(lo_e)
                if hi_e is not None:
                    highs.append(hi_e)
    return [(k, lo, hi) for k, (lo, hi) in bounds.items()], list(rows.values())


def _combine(vals: list, fn: Any, default: float) -> Any:
    if not vals:
        return default
    out = vals[0]
    for val in vals[1:]:
        out = fn(out, val)
    return out


def _qp_moves(
    d: _StepData, e: ca.MX, ybase: ca.MX, u_prev: ca.MX, backend: str, options: dict[str, Any]
) -> ca.MX:
    """``U`` from the condensed QP ``min 0.5 z'Hz + g'z`` with ``z = [U, slacks]``."""
    nU = d.nU
    n_slack = d.ny if (d.y_rows and d.soft) else 0
    nz = nU + n_slack
    H = np.zeros((nz, nz))
    H[:nU, :nU] = 2.0 * d.hessian
    if n_slack:
        H[nU:, nU:] = 2.0 * d.slack_weight[0] * np.eye(n_slack)
    H = 0.5 * (H + H.T)
    GcTw = -2.0 * d.Gc.T * d.row_weights[None, :]
    g = _dm(GcTw) @ e
    if n_slack:
        g = ca.vertcat(g, ca.DM.ones(n_slack) * d.slack_weight[1])

    var_bounds, lin = _input_rows(d, u_prev)
    lbx = [(-np.inf if k < nU else 0.0) for k in range(nz)]
    ubx: list[Any] = [np.inf] * nz
    for k, lows, highs in var_bounds:
        lbx[k] = _combine(lows, ca.fmax, -np.inf)
        ubx[k] = _combine(highs, ca.fmin, np.inf)
    A_rows: list[np.ndarray] = []
    lba: list[Any] = []
    uba: list[Any] = []
    for row, lows, highs in lin:
        A_rows.append(np.concatenate([row, np.zeros(n_slack)]))
        lba.append(_combine(lows, ca.fmax, -np.inf))
        uba.append(_combine(highs, ca.fmin, np.inf))
    if d.y_rows:
        n_rows = d.G.shape[0] // d.ny
        for k in range(d.G.shape[0]):
            sl = np.zeros(n_slack)
            if n_slack:
                sl[k // n_rows] = 1.0
            lo, hi = d.y_lo[k], d.y_hi[k]
            if not d.soft:
                if np.isfinite(lo) or np.isfinite(hi):
                    A_rows.append(np.concatenate([d.G[k], sl]))
                    lba.append(lo - ybase[k] if np.isfinite(lo) else -np.inf)
                    uba.append(hi - ybase[k] if np.isfinite(hi) else np.inf)
                continue
            if np.isfinite(lo):
                A_rows.append(np.concatenate([d.G[k], sl]))
                lba.append(lo - ybase[k])
                uba.append(np.inf)
            if np.isfinite(hi):
                A_rows.append(np.concatenate([d.G[k], -sl]))
                lba.append(-np.inf)
                uba.append(hi - ybase[k])
    A = np.array(A_rows).reshape(len(A_rows), nz)
    m = A.shape[0]
    a_sp = ca.DM(A).sparsity() if m else ca.Sparsity(0, nz)
    opts = dict(options)
    solver = ca.conic(
        f"qp_{backend}", _plugin(backend), {"h": ca.Sparsity.dense(nz, nz), "a": a_sp}, opts
    )
    sol = solver(
        h=_dm(H),
        g=g,
        a=ca.DM(A) if m else ca.DM(0, nz),
        lba=_vec(lba, m),
        uba=_vec(uba, m),
        lbx=_vec(lbx, nz),
        ubx=_vec(ubx, nz),
    )
    return sol["x"][:nU]


def _vec(vals: list[Any], n: int) -> Any:
    if n == 0:
        return ca.DM(0, 1)
    return ca.vertcat(
        *[ca.MX(float(np.clip(x, -1e20, 1e20))) if isinstance(x, float) else x for x in vals]
    )


def _plugin(backend: str) -> str:
    from .qp import BACKENDS

    return BACKENDS[backend].plugin
