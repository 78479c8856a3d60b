"""Frozen results: one controller step, one closed-loop run.

A :class:`ClosedLoopResult` is written as JSON (:meth:`ClosedLoopResult.to_json`) or CSV
(:meth:`ClosedLoopResult.to_csv`) and read back by :meth:`ClosedLoopResult.load`; both files
name their schema (:data:`RESULT_SCHEMA`) and version (:data:`RESULT_VERSION`).
:meth:`ClosedLoopResult.plot` draws the run with matplotlib (the ``walking`` extra).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import ProblemDefinitionError
from .qp import SolveStatus

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["StepResult", "ClosedLoopResult", "RESULT_SCHEMA", "RESULT_VERSION"]

#: the schema name written into result files (JSON key ``schema``, CSV column ``schema``)
RESULT_SCHEMA = "robust-mpc/closed-loop-result"
#: the version of that schema which :meth:`ClosedLoopResult.load` reads
RESULT_VERSION = 1


def _ro(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


_STEP_ARRAYS = (
    "u",
    "U",
    "u_sequence",
    "u_base",
    "y_pred",
    "y_base",
    "reference",
    "disturbance",
    "slack",
    "input_slack",
)


@dataclass(frozen=True)
class StepResult:
    """What one EPSAC step computed.

    Attributes
    ----------
    u : (nu,) input applied now, ``u_base(t|t) + du(t|t)`` (after clipping in clipping mode).
    U : (nu*Nu,) optimal deviations from the base sequence (input-major).
    u_sequence : (N2, nu) optimal input sequence ``u(t..t+N2-1|t)``.
    u_base : (N2, nu) base input sequence used for the final prediction.
    y_pred : (N2-N1+1, ny) predicted outputs ``Ybar + G U``.
    y_base : (N2-N1+1, ny) base response ``Ybar`` (including the predicted disturbance).
    reference : (N2-N1+1, ny) reference trajectory ``R``.
    disturbance : (ny,) current disturbance estimate ``n(t) = y(t) - x(t)``.
    cost : float, value of the EPSAC cost (7) (with the optional input weight and slack terms).
    status : :class:`~robust_mpc.qp.SolveStatus`.
    status_text : str, what the back-end said.
    iterations : int, NEPSAC iterations (1 for linear models).
    last_change : float, NEPSAC: ``max |dU|`` of the last Gauss-Newton direction [input
        units] (0 for linear models and IPOPT).
    qp_iterations : int, back-end iterations summed over the step (-1 if not reported).
    solve_time : float, wall time of the whole step [s].
    slack : (n_soft,) slack of the soft output constraints (0 when they hold).
    input_slack : (nu,) with ``input_constraints="soft"``: per input, how far the optimised
        sequence ``u_sequence`` goes past its input bounds over the horizon (the largest
        violation, 0 when they hold) [input units]; empty with hard input bounds.
    clipped : bool, clipping mode saturated the input.
    fallback : bool, the safe action was applied instead of a solution.
    measurement_replaced : bool, a non-finite measurement was replaced per the NaN policy.
    """

    u: np.ndarray
    U: np.ndarray
    u_sequence: np.ndarray
    u_base: np.ndarray
    y_pred: np.ndarray
    y_base: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray
    cost: float
    status: SolveStatus
    status_text: str = ""
    iterations: int = 1
    qp_iterations: int = -1
    solve_time: float = 0.0
    slack: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0)))
    clipped: bool = False
    fallback: bool = False
    measurement_replaced: bool = False
    last_change: float = 0.0
    input_slack: np.ndarray = field(default_factory=lambda: _ro(np.zeros(0)))

    def __post_init__(self) -> None:
        # arrays become read-only in place (the controller hands over arrays it no longer
        # writes); anything else is converted. This runs every control step: keep it lean.
        for name in _STEP_ARRAYS:
            val = getattr(self, name)
            if type(val) is np.ndarray:
                val.flags.writeable = False
            else:
                object.__setattr__(self, name, _ro(val))


@dataclass(frozen=True)
class ClosedLoopResult:
    """A closed-loop run: every signal as a read-only array indexed by sample.

    Attributes
    ----------
    t : (n,) times [s].
    y : (n, ny) measured plant outputs (with noise and NaN injections as measured).
    y_true : (n, ny) plant outputs without measurement noise.
    u : (n, nu) applied inputs.
    w : (n, ny) set-points.
    x : (n+1, nx) plant states.
    status : tuple of SolveStatus, one per step.
    solve_time : (n,) controller step time [s].
    iterations : (n,) NEPSAC iterations.
    y_pred : (n, ny) the one-step-ahead prediction ``y(t+N1|t)``.
    x_estimate : (n, nx_hat) observer estimates ``x(t|t)`` passed to the controller, or None.
    flags : dict of (n,) bool arrays: ``fallback``, ``clipped``, ``measurement_replaced``.
    Ts : float, sampling period [s].
    output_names, input_names : tuple of str, names of the signals (empty: ``y0, y1, ...``
        and ``u0, u1, ...``).
    u_min, u_max : (n, nu) input bounds in force at each step (``-inf``/``inf``: none), or
        None when the run does not record them; :meth:`plot` draws them.
    """

    t: np.ndarray
    y: np.ndarray
    y_true: np.ndarray
    u: np.ndarray
    w: np.ndarray
    x: np.ndarray
    status: tuple[SolveStatus, ...]
    solve_time: np.ndarray
    iterations: np.ndarray
    y_pred: np.ndarray
    flags: dict[str, np.ndarray]
    Ts: float
    x_estimate: np.ndarray | None = None
    output_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    u_min: np.ndarray | None = None
    u_max: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.x_estimate is not None:
            object.__setattr__(self, "x_estimate", _ro(self.x_estimate))
        for name in ("t", "y", "y_true", "u", "w", "x", "solve_time", "iterations", "y_pred"):
            object.__setattr__(self, name, _ro(getattr(self, name)))
        object.__setattr__(
            self, "flags", {k: np.array(v, dtype=bool) for k, v in self.flags.items()}
        )
        for arr in self.flags.values():
            arr.setflags(write=False)
        for name in ("u_min", "u_max"):
            val = getattr(self, name)
            if val is not None:
                arr = _ro(np.broadcast_to(np.asarray(val, dtype=float), self.u.shape))
                object.__setattr__(self, name, arr)

    @property
    def n_steps(self) -> int:
        return int(self.t.size)

    def _names(self) -> tuple[list[str], list[str]]:
        ny, nu = self.y.shape[1], self.u.shape[1]
        yn = (
            list(self.output_names)
            if len(self.output_names) == ny
            else [f"y{i}" for i in range(ny)]
        )
        un = list(self.input_names) if len(self.input_names) == nu else [f"u{i}" for i in range(nu)]
        return yn, un

    def to_dict(self) -> dict[str, Any]:
        """Plain lists, JSON-ready (every field; ``schema`` and ``version`` name the format)."""
        yn, un = self._names()
        out: dict[str, Any] = {
            "schema": RESULT_SCHEMA,
            "version": RESULT_VERSION,
            "Ts": self.Ts,
            "t": self.t.tolist(),
            "outputs": yn,
            "inputs": un,
            "y": self.y.tolist(),
            "y_true": self.y_true.tolist(),
            "u": self.u.tolist(),
            "w": self.w.tolist(),
            "x": self.x.tolist(),
            "y_pred": self.y_pred.tolist(),
            "status": [s.value for s in self.status],
            "solve_time": self.solve_time.tolist(),
            "iterations": self.iterations.tolist(),
            "flags": {k: v.tolist() for k, v in self.flags.items()},
        }
        for f in dataclasses.fields(self):  # the optional arrays (None when not recorded)
            if f.name not in _FIXED_FIELDS:
                val = getattr(self, f.name)
                out[f.name] = None if val is None else np.asarray(val).tolist()
        return out

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as strict JSON: NaN as ``null``, infinities as the strings
        ``"Infinity"`` and ``"-Infinity"``."""
        path = Path(path)
        path.write_text(json.dumps(_encode_floats(self.to_dict())))
        return path

    def to_csv(self, path: str | Path) -> Path:
        """One row per sample: t, outputs, true outputs, inputs, set-points, status, time,
        iterations, flags, then ``Ts``, the predictions ``<y>_pred``, the plant state
        ``x<j>`` at the sample and ``x<j>_next`` after it, the bounds ``<u>_min``/``<u>_max``
        when recorded, the other optional per-sample fields as ``<field>[j]``, and
        ``schema`` (the format and its version). Numbers are written with every digit:
        :meth:`load` reads the same result back."""
        path = Path(path)
        yn, un = self._names()
        nx = self.x.shape[1]
        flag_names = sorted(self.flags)
        header = [
            "t",
            *yn,
            *[f"{n}_true" for n in yn],
            *un,
            *[f"{n}_setpoint" for n in yn],
            "status",
            "solve_time_s",
            "iterations",
            *flag_names,
            "Ts",
            *[f"{n}_pred" for n in yn],
            *[f"x{j}" for j in range(nx)],
            *[f"x{j}_next" for j in range(nx)],
        ]
        bounds = [
            (arr, tag) for arr, tag in ((self.u_min, "min"), (self.u_max, "max")) if arr is not None
        ]
        for _, tag in bounds:
            header += [f"{n}_{tag}" for n in un]
        extras = self._extra_columns()
        for name, arr in extras:
            header += [name] if arr.ndim == 1 else [f"{name}[{j}]" for j in range(arr.shape[1])]
        header.append("schema")
        schema = f"{RESULT_SCHEMA}/{RESULT_VERSION}"
        with path.open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(header)
            for k in range(self.n_steps):
                row: list[Any] = [
                    repr(float(self.t[k])),
                    *map(_num, self.y[k]),
                    *map(_num, self.y_true[k]),
                    *map(_num, self.u[k]),
                    *map(_num, self.w[k]),
                    self.status[k].value,
                    repr(float(self.solve_time[k])),
                    int(self.iterations[k]),
                    *[int(self.flags[f][k]) for f in flag_names],
                    repr(float(self.Ts)),
                    *map(_num, self.y_pred[k]),
                    *map(_num, self.x[k]),
                    *map(_num, self.x[k + 1]),
                ]
                for arr, _ in bounds:
                    row += list(map(_num, arr[k]))
                for _, arr in extras:
                    row += list(map(_num, np.atleast_1d(arr[k])))
                row.append(schema)
                wr.writerow(row)
        return path

    def _extra_columns(self) -> list[tuple[str, np.ndarray]]:
        """The optional per-sample arrays other than the bounds, as CSV columns."""
        out = []
        for f in dataclasses.fields(self):
            if f.name in _FIXED_FIELDS or f.name in ("u_min", "u_max"):
                continue
            val = getattr(self, f.name)
            if val is None:
                continue
            arr = np.asarray(val, dtype=float)
            if arr.ndim not in (1, 2) or arr.shape[0] != self.n_steps:
                raise ProblemDefinitionError(
                    f"{f.name} of shape {arr.shape} has no CSV columns (one row per sample "
                    f"needs ({self.n_steps},) or ({self.n_steps}, k)); use to_json"
                )
            out.append((f.name, arr))
        return out

    @classmethod
    def load(cls, path: str | Path) -> ClosedLoopResult:
        """Read a result written by :meth:`to_json` (``.json``) or :meth:`to_csv` (``.csv``).

        Names equal to the defaults (``y0, y1, ...``, ``u0, ...``) come back as empty
        ``output_names``/``input_names``. A CSV without bounds columns gives ``u_min`` and
        ``u_max`` None.

        Raises
        ------
        FileNotFoundError
            no file at ``path``.
        ProblemDefinitionError
            another format (suffix other than ``.json``/``.csv``, or unreadable content), a
            file of another schema, or a version this robust-mpc does not read.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no closed-loop result file at {str(path)!r}")
        suffix = path.suffix.lower()
        if suffix == ".json":
            return _load_json(cls, path)
        if suffix == ".csv":
            return _load_csv(cls, path)
        raise ProblemDefinitionError(
            "path must be a result written by to_json or to_csv, ending in .json or .csv "
            f"(got {path.name!r})"
        )

    def timing(self) -> dict[str, float]:
        """Median, p99 and max of the per-step controller time [s]."""
        st = self.solve_time
        return {
            "median_s": float(np.median(st)),
            "p99_s": float(np.percentile(st, 99)),
            "max_s": float(st.max()),
        }

    def plot(
        self,
        *,
        u_min: Any = None,
        u_max: Any = None,
        step_times: bool = True,
        title: str | None = None,
        figsize: tuple[float, float] | None = None,
    ) -> Figure:
        """Draw the run: one axis per output (measured, true when it differs, set-point),
        one per input (applied input and its bounds), and the controller step times.

        Parameters
        ----------
        u_min, u_max : float, (nu,) or (n, nu), optional
            input bounds to draw, overriding those recorded in the result (``u_min``,
            ``u_max`` fields); for example a controller's ``ctrl.u_min``.
        step_times : bool
            add the axis of the per-step controller time [ms]; steps whose status is not
            optimal/unconstrained are marked with a red cross.
        title : str, optional
            figure title.
        figsize : (width, height) in inches, optional
            default 8 wide and 2 per axis.

        Returns
        -------
        matplotlib.figure.Figure
            not attached to pyplot (save it with ``fig.savefig(path)``).

        Raises
        ------
        ModuleNotFoundError
            matplotlib is not installed (it comes with the ``walking`` extra).
        """
        try:
            from matplotlib.figure import Figure
        except ImportError as err:
            raise ModuleNotFoundError(
                "ClosedLoopResult.plot needs matplotlib, which is not installed: "
                "pip install 'robust-mpc[walking]' (or pip install matplotlib)",
                name="matplotlib",
            ) from err
        yn, un = self._names()
        ny, nu = len(yn), len(un)
        lo = self.u_min if u_min is None else _bounds_arg("u_min", u_min, self.u.shape)
        hi = self.u_max if u_max is None else _bounds_arg("u_max", u_max, self.u.shape)
        n_ax = ny + nu + (1 if step_times else 0)
        fig = Figure(figsize=figsize or (8.0, 2.0 * n_ax + 0.6), layout="constrained")
        axes = fig.subplots(n_ax, 1, sharex=True, squeeze=False)[:, 0]
        t = self.t
        for i, name in enumerate(yn):
            ax = axes[i]
            ax.plot(t, self.y[:, i], label=f"{name} (measured)", color="C0")
            if not np.array_equal(self.y[:, i], self.y_true[:, i], equal_nan=True):
                ax.plot(t, self.y_true[:, i], label=f"{name} (true)", color="C2", ls=":")
            ax.step(t, self.w[:, i], where="post", label=f"{name} set-point", color="k", ls="--")
            ax.set_ylabel(name)
            ax.legend(loc="best", fontsize="small")
        for j, name in enumerate(un):
            ax = axes[ny + j]
            ax.step(t, self.u[:, j], where="post", label=name, color="C1")
            for arr, label in ((lo, "min"), (hi, "max")):
                if arr is not None and np.isfinite(arr[:, j]).any():
                    ax.step(
                        t,
                        np.where(np.isfinite(arr[:, j]), arr[:, j], np.nan),
                        where="post",
                        label=f"{name} {label}",
                        color="C3",
                        ls="--",
                    )
            ax.set_ylabel(name)
            ax.legend(loc="best", fontsize="small")
        if step_times:
            ax = axes[-1]
            ms = 1e3 * self.solve_time
            ax.plot(t, ms, ".", label="step time", color="C4", ms=3)
            bad = np.array([not s.ok for s in self.status], dtype=bool)
            if bad.any():
                ax.plot(t[bad], ms[bad], "x", color="red", label="not optimal")
            ax.set_ylabel("step [ms]")
            ax.legend(loc="best", fontsize="small")
        axes[-1].set_xlabel("t [s]")
        if title:
            fig.suptitle(title)
        return fig


#: the fields that :meth:`ClosedLoopResult.to_dict` writes under their own keys
_FIXED_FIELDS = frozenset(
    {
        "t",
        "y",
        "y_true",
        "u",
        "w",
        "x",
        "status",
        "solve_time",
        "iterations",
        "y_pred",
        "flags",
        "Ts",
        "output_names",
        "input_names",
    }
)


def _num(x: Any) -> str:
    return repr(float(x))


def _bounds_arg(name: str, val: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        return np.broadcast_to(np.asarray(val, dtype=float), shape)
    except (ValueError, TypeError) as err:
        raise ProblemDefinitionError(
            f"{name} must be a number, ({shape[1]},) or {shape} (got {np.shape(val)})"
        ) from err


def _encode_floats(obj: Any) -> Any:
    """NaN as null, infinities as the strings "Infinity" and "-Infinity" (strict JSON)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("Infinity" if obj > 0 else "-Infinity")
    if isinstance(obj, list):
        return [_encode_floats(o) for o in obj]
    if isinstance(obj, dict):
        return {k: _encode_floats(v) for k, v in obj.items()}
    return obj


_SPECIAL = {"Infinity": math.inf, "-Infinity": -math.inf}


def _decode(obj: Any) -> Any:
    if isinstance(obj, str) and obj in _SPECIAL:
        return _SPECIAL[obj]
    if obj is None:  # NaN
        return math.nan
    if isinstance(obj, list):
        return [_decode(o) for o in obj]
    return obj


def _array(name: str, val: Any, ndim: int) -> np.ndarray:
    arr = np.array(_decode(val), dtype=float)
    if arr.ndim != ndim:
        raise ProblemDefinitionError(
            f"result field {name!r} must be {ndim}-D (got shape {arr.shape})"
        )
    return arr


def _check_schema(path: Path, schema: Any, version: Any) -> None:
    if schema != RESULT_SCHEMA:
        raise ProblemDefinitionError(
            f"{path.name} is not a robust-mpc closed-loop result: schema must be "
            f"{RESULT_SCHEMA!r} (got {schema!r})"
        )
    if version != RESULT_VERSION:
        raise ProblemDefinitionError(
            f"{path.name} has version {version!r} of {RESULT_SCHEMA!r}; this robust-mpc reads "
            f"version {RESULT_VERSION}"
        )


def _names_back(names: list[str], prefix: str) -> tuple[str, ...]:
    default = [f"{prefix}{i}" for i in range(len(names))]
    return () if names == default else tuple(names)


def _load_json(cls: type[ClosedLoopResult], path: Path) -> ClosedLoopResult:
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ProblemDefinitionError(f"{path.name} is not valid JSON ({err})") from err
    if not isinstance(data, dict):
        raise ProblemDefinitionError(
            f"{path.name} is not a robust-mpc closed-loop result: schema must be "
            f"{RESULT_SCHEMA!r} (got a JSON {type(data).__name__})"
        )
    _check_schema(path, data.get("schema"), data.get("version"))
    try:
        kwargs: dict[str, Any] = {
            "t": _array("t", data["t"], 1),
            "y": _array("y", data["y"], 2),
            "y_true": _array("y_true", data["y_true"], 2),
            "u": _array("u", data["u"], 2),
            "w": _array("w", data["w"], 2),
            "x": _array("x", data["x"], 2),
            "status": tuple(SolveStatus(s) for s in data["status"]),
            "solve_time": _array("solve_time", data["solve_time"], 1),
            "iterations": _array("iterations", data["iterations"], 1),
            "y_pred": _array("y_pred", data["y_pred"], 2),
            "flags": {k: np.array(v, dtype=bool) for k, v in data["flags"].items()},
            "Ts": float(data["Ts"]),
            "output_names": _names_back(list(data["outputs"]), "y"),
            "input_names": _names_back(list(data["inputs"]), "u"),
        }
        for f in dataclasses.fields(cls):
            if f.name not in _FIXED_FIELDS and data.get(f.name) is not None:
                kwargs[f.name] = np.array(_decode(data[f.name]), dtype=float)
    except KeyError as err:
        raise ProblemDefinitionError(f"{path.name} lacks the result field {err}") from err
    except ValueError as err:
        if isinstance(err, ProblemDefinitionError):
            raise
        raise ProblemDefinitionError(f"{path.name} has an unreadable field ({err})") from err
    return cls(**kwargs)


def _load_csv(cls: type[ClosedLoopResult], path: Path) -> ClosedLoopResult:
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as err:
        raise ProblemDefinitionError(f"{path.name} is not a CSV text file ({err})") from err
    if not rows or "schema" not in rows[0] or len(rows) < 2:
        raise ProblemDefinitionError(
            f"{path.name} is not a robust-mpc closed-loop result: it must have a header with a "
            f"'schema' column and one row per sample (got {len(rows)} line(s))"
        )
    header, body = rows[0], rows[1:]
    col = {name: k for k, name in enumerate(header)}
    tag = body[0][col["schema"]] if len(body[0]) == len(header) else ""
    schema, _, version = tag.rpartition("/")
    _check_schema(path, schema, int(version) if version.isdigit() else version)
    if any(len(r) != len(header) for r in body):
        raise ProblemDefinitionError(f"{path.name}: every row must have {len(header)} cells")
    try:
        layout = _csv_layout(header)
    except ValueError as err:
        raise ProblemDefinitionError(f"{path.name}: unexpected columns ({err})") from err
    yn, un, flag_names, nx, bounds, extras = layout
    table = np.array(body, dtype=object)

    def cols(names: list[str]) -> np.ndarray:
        idx = [col[n] for n in names]
        return table[:, idx].astype(float).reshape(len(body), len(names))

    x = cols([f"x{j}" for j in range(nx)])
    x_next = cols([f"x{j}_next" for j in range(nx)])
    kwargs: dict[str, Any] = {
        "t": cols(["t"])[:, 0],
        "y": cols(yn),
        "y_true": cols([f"{n}_true" for n in yn]),
        "u": cols(un),
        "w": cols([f"{n}_setpoint" for n in yn]),
        "x": np.vstack([x, x_next[-1:]]),
        "status": tuple(SolveStatus(s) for s in table[:, col["status"]]),
        "solve_time": cols(["solve_time_s"])[:, 0],
        "iterations": cols(["iterations"])[:, 0],
        "y_pred": cols([f"{n}_pred" for n in yn]),
        "flags": {f: cols([f])[:, 0].astype(bool) for f in flag_names},
        "Ts": float(table[0, col["Ts"]]),
        "output_names": _names_back(yn, "y"),
        "input_names": _names_back(un, "u"),
    }
    for tag in bounds:
        kwargs[f"u_{tag}"] = cols([f"{n}_{tag}" for n in un])
    known = {f.name for f in dataclasses.fields(cls)}
    for name, columns in extras.items():
        if name not in known or name in _FIXED_FIELDS:
            raise ProblemDefinitionError(
                f"{path.name}: column(s) {columns} are not fields of {cls.__name__}"
            )
        arr = cols(columns)
        kwargs[name] = arr[:, 0] if columns == [name] else arr
    return cls(**kwargs)


def _csv_layout(
    header: list[str],
) -> tuple[list[str], list[str], list[str], int, list[str], dict[str, list[str]]]:
    """Output and input names, flag names, state size, the bounds present ("min", "max")
    and the extra columns per field, from a header written by :meth:`ClosedLoopResult.to_csv`."""
    if header[0] != "t" or "status" not in header or "Ts" not in header:
        raise ValueError("the header must start with 't' and hold 'status' and 'Ts'")
    p = header.index("status")
    ny = nu = 0
    for n_out in range(1, (p - 1) // 3 + 1):
        n_in = p - 1 - 3 * n_out
        outs = header[1 : 1 + n_out]
        if (
            n_in >= 1
            and header[1 + n_out : 1 + 2 * n_out] == [f"{n}_true" for n in outs]
            and header[1 + 2 * n_out + n_in : p] == [f"{n}_setpoint" for n in outs]
        ):
            ny, nu = n_out, n_in
            break
    if ny == 0:
        raise ValueError("no outputs/inputs layout fits the columns before 'status'")
    yn, un = header[1 : 1 + ny], header[1 + 2 * ny : 1 + 2 * ny + nu]
    if header[p + 1 : p + 3] != ["solve_time_s", "iterations"]:
        raise ValueError("'status' must be followed by 'solve_time_s' and 'iterations'")
    q = header.index("Ts")
    flag_names = header[p + 3 : q]
    if header[q + 1 : q + 1 + ny] != [f"{n}_pred" for n in yn]:
        raise ValueError("'Ts' must be followed by the predictions <output>_pred")
    rest = header[q + 1 + ny : -1]
    nx = 0
    while nx < len(rest) and rest[nx] == f"x{nx}":
        nx += 1
    if rest[nx : 2 * nx] != [f"x{j}_next" for j in range(nx)]:
        raise ValueError("the state columns must be x0.. then x0_next..")
    rest = rest[2 * nx :]
    bounds = []
    for tag in ("min", "max"):
        if rest[:nu] == [f"{n}_{tag}" for n in un]:
            bounds.append(tag)
            rest = rest[nu:]
    extras: dict[str, list[str]] = {}
    for col in rest:
        extras.setdefault(col.split("[", 1)[0], []).append(col)
    return yn, un, flag_names, nx, bounds, extras
