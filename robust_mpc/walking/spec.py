"""The walking spec: one frozen, validated description of a walk.

A :class:`WalkSpec` has one section per concern::

    gait        footsteps and timing           (GaitSpec)
    generator   the cart-table gait generator  (GeneratorSpec: EPSAC / Robust EPSAC / preview)
    adaptation  DCM step adaptation            (AdaptationSpec)
    feedback    measured-COM feedback          (FeedbackSpec)
    ankle       stance-ankle compliance        (AnkleSpec)
    stabiliser  DCM/ZMP stabiliser             (StabiliserSpec)
    posture     base tilt feedback             (PostureSpec)
    ik          whole-body IK and servo feed-forward (IKSpec)
    push        the disturbance                (PushSpec)
    plant       robot and physics              (PlantSpec)
    terrain     slope, floor step, friction    (TerrainSpec)
    cart_table  the cart-table level's plant   (CartTableSpec)
    sensors     sensor noise, bias and delay   (SensorsSpec)
    estimator   state estimator, contact detection (EstimatorSpec)

Every field carries its documentation, unit, range or choices (:func:`option`), and every
section validates itself at construction: a choice that is not allowed names the allowed
values with a "did you mean", a number out of range names its range. The same field has
the same name everywhere: ``spec.gait.step_length`` in Python, ``step_length`` in the
``[gait]`` table of a scenario TOML file and ``--gait.step_length`` on the ``robust-mpc
walk`` command line. The TOML schema (:func:`schema`), the command-line flags
(:func:`add_arguments`, :func:`from_arguments`) and the table of the documentation
(:func:`markdown_table`) are all derived from these classes.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import numbers
import os
import sys
import types
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from ..exceptions import ProblemDefinitionError
from ..qp import BACKENDS
from . import generator as gen
from .step_adaptation import StepLimits

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover - Python 3.10
    import tomli as _toml

__all__ = [
    "ADAPTATION_REFERENCES",
    "FEEDBACK_ACCELERATIONS",
    "FEEDBACK_COMMANDS",
    "FEEDBACK_OUTPUTS",
    "FEEDBACK_STATES",
    "FEEDBACK_VELOCITIES",
    "PUSH_PHASES",
    "PUSH_USES",
    "ROBOTS",
    "STABILISER_FRAMES",
    "SWITCHES",
    "TerrainSpec",
    "AdaptationSpec",
    "AnkleSpec",
    "CartTableSpec",
    "EstimatorSpec",
    "FeedbackSpec",
    "FieldInfo",
    "GaitSpec",
    "GeneratorSpec",
    "IKSpec",
    "PlantSpec",
    "PushSpec",
    "SensorsSpec",
    "Spec",
    "SpecField",
    "StabiliserSpec",
    "PostureSpec",
    "WalkSpec",
    "add_arguments",
    "did_you_mean",
    "enabling_values",
    "fields_of",
    "from_arguments",
    "markdown_table",
    "option",
    "resolve_defaults",
    "schema",
]

S = TypeVar("S", bound="Spec")

#: the push fields each push kind uses (the others must keep their defaults)
PUSH_USES: dict[str, tuple[str, ...]] = {
    "projectile": (
        "time",
        "phase",
        "step",
        "phase_shift",
        "height",
        "speed",
        "mass",
        "direction_deg",
    ),
    "impulse": ("time", "phase", "step", "phase_shift", "impulse", "direction_deg"),
    "none": (),
}

#: the push phases of ``push.phase`` other than ``"time"``: (the phase of the step's swing,
#: the share of it at which the push arrives): the middle of the double support before the
#: swing, 20 %, 50 % and 80 % of the single support
PUSH_PHASES: dict[str, tuple[str, float]] = {
    "double-support": ("double", 0.5),
    "early-single": ("single", 0.2),
    "mid-single": ("single", 0.5),
    "late-single": ("single", 0.8),
}

#: options that act only with another one: ``field -> (switch, values that turn it on)``;
#: while the switch is off the option must keep its default (:func:`enabling_values`)
SWITCHES: dict[str, tuple[str, tuple[Any, ...]]] = {
    "generator.blocking_growth": ("generator.parameterization", ("blocking",)),
    "generator.laguerre_pole": ("generator.parameterization", ("laguerre",)),
    "generator.bound_margin": ("generator.zmp_bounds", ("reference",)),
    "generator.bound_rows": ("generator.zmp_bounds", ("support", "reference")),
    "generator.terminal_rows": ("generator.terminal", ("dcm",)),
    "generator.terminal_tolerance": ("generator.terminal", ("dcm",)),
    "adaptation.baseline_rate": ("adaptation.baseline", (True,)),
    "feedback.output": ("feedback.closed_loop", (True,)),
    "feedback.state": ("feedback.closed_loop", (True,)),
    "feedback.error_filter": ("feedback.closed_loop", (True,)),
    "feedback.velocity": ("feedback.closed_loop", (True,)),
    "feedback.acceleration": ("feedback.closed_loop", (True,)),
    "feedback.command": ("feedback.closed_loop", (True,)),
    "push.time": ("push.phase", ("time",)),
    "push.step": ("push.phase", tuple(PUSH_PHASES)),
    "push.phase_shift": ("push.phase", tuple(PUSH_PHASES)),
    **{
        f"stabiliser.{name}": ("stabiliser.enabled", (True,))
        for name in (
            "frame",
            "dcm_gain",
            "dcm_integral_gain",
            "dcm_average_time",
            "dcm_deadband",
            "dcm_error_limit",
            "cop_margin",
            "cop_gain",
            "cop_double_support",
            "cop_leak",
            "cop_max_angle",
            "force_gain",
            "force_leak",
            "force_max_offset",
            "com_gain",
            "com_leak",
            "com_max_offset",
            "contact_force",
            "solver",
        )
    },
    **{
        f"posture.{name}": ("posture.enabled", (True,))
        for name in (
            "tilt_gain",
            "rate_gain",
            "sole_gain",
            "sole_leak",
            "rate_filter",
            "deadband",
            "max_angle",
        )
    },
}


#: the robots with a physics model (``plant.robot``); each has a table of walk defaults
#: (``robust_mpc.robots.profiles``) applied by :func:`resolve_defaults`
ROBOTS = ("coman", "talos", "g1")

#: closed loop (:class:`FeedbackSpec`): the measured output EPSAC is given
FEEDBACK_OUTPUTS = ("model-zmp", "cop")
#: closed loop: the state the generator predicts from
FEEDBACK_STATES = ("measured", "model")
#: closed loop: the COM velocity of the measured state
FEEDBACK_VELOCITIES = ("lag-matched", "measured")
#: closed loop: the COM acceleration of the measured state
FEEDBACK_ACCELERATIONS = ("model", "cop")
#: closed loop: the COM commanded to the IK
FEEDBACK_COMMANDS = ("model", "measured")
#: where the stabiliser compares the measurement with the model (:attr:`StabiliserSpec.frame`)
STABILISER_FRAMES = ("world", "stance")

#: the DCMs the measured DCM is compared with (:attr:`AdaptationSpec.reference`)
ADAPTATION_REFERENCES = ("relative", "model", "nominal")


def did_you_mean(value: str, allowed: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest allowed value, or ``""``."""
    close = difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def enabling_values(path: str) -> dict[str, Any]:
    """The values of other fields under which the field ``path`` (``"section.key"``) acts:
    its switch (:data:`SWITCHES`), the push kind that uses it (:data:`PUSH_USES`), plain
    EPSAC for moves other than the paper's (Robust EPSAC's eq. 12 map needs those), a
    floor step for ``terrain.floor_step_at``, the push detection for
    ``adaptation.push_release`` and ``estimator.push_rearm``."""
    out: dict[str, Any] = {}
    if path in SWITCHES:
        switch, on = SWITCHES[path]
        out[switch] = on[0]
    section, _, name = path.partition(".")
    if section == "push" and name != "kind":
        kind = next((k for k, used in PUSH_USES.items() if name in used), "none")
        if kind != PushSpec().kind:
            out["push.kind"] = kind
    if (
        path == "generator.parameterization"
        or out.get("generator.parameterization", "epsac") != "epsac"
    ):
        out["generator.kind"] = "epsac"
    if path == "terrain.floor_step_at":  # acts with a floor step of any height
        out["terrain.floor_step"] = 0.02
    if path in ("adaptation.push_release", "estimator.push_rearm"):  # needs the detection
        out["estimator.push_force"] = 300.0
    return out


@dataclass(frozen=True)
class FieldInfo:
    """What a spec field accepts.

    Attributes
    ----------
    doc : one line
    unit : SI unit, e.g. ``"m"`` (empty: none)
    choices : allowed strings, or None
    low, high : bounds of a number (None: unbounded); ``low_open`` / ``high_open`` make
        them strict
    """

    doc: str
    unit: str = ""
    choices: tuple[str, ...] | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def range_text(self, name: str = "x") -> str:
        """``"0 <= name <= 1"``-style text of the bounds (empty without bounds)."""
        lo = "" if self.low is None else f"{self.low:g} {'<' if self.low_open else '<='} "
        hi = "" if self.high is None else f" {'<' if self.high_open else '<='} {self.high:g}"
        return f"{lo}{name}{hi}" if lo or hi else ""


def option(default: Any, doc: str, **info: Any) -> Any:
    """A spec field: ``default`` and its :class:`FieldInfo` (``doc``, ``unit``, ``choices``,
    ``low``, ``high``, ``low_open``, ``high_open``)."""
    meta = {"spec": FieldInfo(doc=doc, **info)}
    if isinstance(default, list):
        raise TypeError("spec defaults must be immutable (use a tuple)")
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class SpecField:
    """One field of a section as the derivations see it.

    Attributes
    ----------
    name : field name
    kind : ``"bool"``, ``"int"``, ``"float"``, ``"str"``, ``"vec2"`` or ``"rows4"`` (a
        list of rows of 4 numbers, e.g. a command schedule)
    optional : None is allowed
    default : default value
    info : FieldInfo
    """

    name: str
    kind: str
    optional: bool
    default: Any
    info: FieldInfo


_KINDS = {bool: "bool", int: "int", float: "float", str: "str"}


def _kind_of(tp: Any) -> tuple[str, bool]:
    """``(kind, optional)`` of a resolved annotation."""
    args = typing.get_args(tp)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        kind, _ = _kind_of(rest[0])
        return kind, len(rest) < len(args)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return f"rows{len(typing.get_args(args[0]))}", False
    if origin is tuple:
        return f"vec{len(args)}", False
    if tp in _KINDS:
        return _KINDS[tp], False
    raise TypeError(f"unsupported spec field type {tp!r}")


_FIELD_CACHE: dict[type, tuple[SpecField, ...]] = {}


def fields_of(cls: type[Spec]) -> tuple[SpecField, ...]:
    """The :class:`SpecField` of each field of a section class, in order."""
    cached = _FIELD_CACHE.get(cls)
    if cached is not None:
        return cached
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        info = f.metadata.get("spec")
        if info is None:
            continue
        kind, optional = _kind_of(hints[f.name])
        if optional and info.choices is not None and "none" in info.choices:
            raise TypeError(f"{cls.__name__}.{f.name}: 'none' is a choice and None a value")
        out.append(SpecField(f.name, kind, optional, f.default, info))
    _FIELD_CACHE[cls] = tuple(out)
    return _FIELD_CACHE[cls]


def _fail(path: str, expected: str, value: Any, hint: str = "") -> ProblemDefinitionError:
    return ProblemDefinitionError(f"{path} must be {expected} (got {value!r}{hint})")


def _check_number(path: str, f: SpecField, value: Any) -> float | int:
    is_num = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    finite = is_num and math.isfinite(float(value))
    if f.kind == "int":
        if not finite or float(value) != int(value):
            raise _fail(path, "an integer", value)
        num: float | int = int(value)
    else:
        if not finite:
            raise _fail(
                path, "a finite number" + (f" [{f.info.unit}]" if f.info.unit else ""), value
            )
        num = float(value)
    i = f.info
    bad_lo = i.low is not None and (num <= i.low if i.low_open else num < i.low)
    bad_hi = i.high is not None and (num >= i.high if i.high_open else num > i.high)
    if bad_lo or bad_hi:
        unit = f" [{i.unit}]" if i.unit else ""
        raise ProblemDefinitionError(
            f"{path} must satisfy {i.range_text(f.name)}{unit} (got {value!r})"
        )
    return num


def _check_value(path: str, f: SpecField, value: Any) -> Any:
    """The normalised value of one field, or a named error."""
    if value is None:
        if f.optional:
            return None
        raise _fail(path, f"a {f.kind} value (None is not allowed)", value)
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise _fail(path, "true or false", value)
        return value
    if f.kind == "str":
        choices = f.info.choices
        if not isinstance(value, str):
            raise _fail(path, "a string", value)
        if choices is not None and value not in choices:
            allowed = "one of " + ", ".join(repr(c) for c in choices)
            raise _fail(path, allowed, value, did_you_mean(value, choices))
        return value
    if f.kind.startswith("rows"):
        n = int(f.kind[4:])
        rows_ok = not isinstance(value, (str, bytes)) and isinstance(value, Sequence)
        if rows_ok:
            rows_ok = all(
                not isinstance(r, (str, bytes)) and isinstance(r, Sequence) and len(r) == n
                for r in value
            )
        if not rows_ok:
            raise _fail(path, f"a list of rows of {n} finite numbers", value)
        out = []
        for i, r in enumerate(value):
            if not all(isinstance(v, numbers.Real) and math.isfinite(float(v)) for v in r) or any(
                isinstance(v, (bool, np.bool_)) for v in r
            ):
                raise _fail(path, "rows of finite numbers", value, f": row {i} is {list(r)!r}")
            out.append(tuple(float(v) for v in r))
        return tuple(out)
    if f.kind.startswith("vec"):
        n = int(f.kind[3:])
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
            raise _fail(path, f"a sequence of {n} finite numbers", value)
        sub = SpecField(f.name, "float", False, None, FieldInfo(doc=f.info.doc, unit=f.info.unit))
        return tuple(float(_check_number(path, sub, v)) for v in value)
    return _check_number(path, f, value)


@dataclass(frozen=True)
class Spec:
    """Base of the sections: validates every field at construction (see the module)."""

    section: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields_of(type(self)):
            value = _check_value(f"{self.section}.{f.name}", f, getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self._check()
        self._check_switches()

    def _check_switches(self) -> None:
        """An option of :data:`SWITCHES` keeps its default while its switch is off."""
        defaults = {f.name: f.default for f in fields_of(type(self))}
        for path, (switch, on) in SWITCHES.items():
            section, _, name = path.partition(".")
            if section != self.section:
                continue
            key = switch.partition(".")[2]
            value, state = getattr(self, name), getattr(self, key)
            if value != defaults[name] and state not in on:
                raise ProblemDefinitionError(
                    f"{path} acts only with {switch} in {list(on)} "
                    f"(got {name}={value!r} with {key}={state!r})"
                )

    def _check(self) -> None:
        """Checks across fields (overridden by the sections that need them)."""

    @classmethod
    def from_dict(cls: type[S], data: Mapping[str, Any]) -> S:
        """A section from a mapping of field values; unknown keys are named errors."""
        if not isinstance(data, Mapping):
            raise _fail(cls.section, "a table of values", data)
        names = [f.name for f in fields_of(cls)]
        for key in data:
            if key not in names:
                raise ProblemDefinitionError(
                    f"{cls.section} has no key {key!r}{did_you_mean(key, names)} "
                    f"(keys: {', '.join(names)})"
                )
        return cls(**dict(data))

    def to_dict(self) -> dict[str, Any]:
        """The field values (vectors as lists, for TOML and JSON)."""
        out: dict[str, Any] = {}
        for f in fields_of(type(self)):
            v = getattr(self, f.name)
            if f.kind.startswith("rows"):
                out[f.name] = [list(r) for r in v]
            else:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ProblemDefinitionError(message)


@dataclass(frozen=True)
class GaitSpec(Spec):
    """Footsteps and timing: a straight walk (the paper: 0.25 m steps, 0.6 s cycle), a
    walking command schedule or a path of waypoints (:mod:`robust_mpc.walking.planner`)."""

    section: ClassVar[str] = "gait"
    n_steps: int = option(16, "advancing steps of the plan", low=1, high=200)
    step_length: float = option(
        0.25, "forward distance between footsteps", unit="m", low=-0.5, high=0.6
    )
    step_width: float | None = option(
        None,
        "lateral distance between the feet (None: the robot's hip width)",
        unit="m",
        low=0.0,
        low_open=True,
        high=0.6,
    )
    step_cycle: float = option(
        0.6, "duration of one step, single plus double support", unit="s", low=0.1, high=5.0
    )
    double_support_fraction: float = option(
        0.25, "share of the step cycle in double support", low=0.0, low_open=True, high=0.9
    )
    swing_height: float = option(0.04, "apex height of the swing foot", unit="m", low=0.0, high=0.3)
    touchdown_wait: float = option(
        0.0,
        "longest time the lift-off of a swing waits beyond the nominal double support for "
        "the touch-down of the last swing foot, sensed by its force sensor, while that foot "
        "descends (0: the clock alone, no late descent)",
        unit="s",
        low=0.0,
        high=2.0,
    )
    command: tuple[tuple[float, float, float, float], ...] = option(
        (),
        "walking command schedule: rows [t, vx, vy, wz] from t = 0, times increasing "
        "(empty: the straight walk of step_length)",
        unit="s, m/s, m/s, rad/s",
    )
    path: tuple[tuple[float, float, float], ...] = option(
        (),
        "waypoints [x, y, heading] to walk through in turn (empty: none)",
        unit="m, m, deg",
    )

    def _check(self) -> None:
        _require(
            not (self.command and self.path),
            "gait.command and gait.path exclude each other (got both)",
        )
        steered = "gait.command" if self.command else "gait.path" if self.path else ""
        _require(
            not steered or self.step_length == 0.25,
            f"gait.step_length acts only without {steered} (got step_length="
            f"{self.step_length!r} with {steered})",
        )
        _require(
            not self.path or self.n_steps == 16,
            f"gait.n_steps acts only without gait.path: the path sets the steps (got "
            f"n_steps={self.n_steps!r} with gait.path)",
        )
        if self.command:
            _require(
                self.command[0][0] == 0.0,
                f"gait.command must start at t = 0 s (got t={self.command[0][0]!r} in row 0)",
            )
            for i in range(1, len(self.command)):
                _require(
                    self.command[i][0] > self.command[i - 1][0],
                    f"gait.command times must increase (got t={self.command[i][0]!r} after "
                    f"t={self.command[i - 1][0]!r} in row {i})",
                )


@dataclass(frozen=True)
class GeneratorSpec(Spec):
    """The cart-table gait generator (:class:`~robust_mpc.walking.generator.CartTableGenerator`;
    the paper: Robust EPSAC, N2 = 400, Nu = 10 at 5 ms)."""

    section: ClassVar[str] = "generator"
    kind: str = option("robust-epsac", "gait generator", choices=gen.KINDS)
    Ts: float = option(
        0.005, "control period (one tick of the walk)", unit="s", low=0.0, low_open=True, high=0.05
    )
    model_zc: float = option(
        0.50,
        "COM height of the cart-table model above the floor",
        unit="m",
        low=0.0,
        low_open=True,
        high=2.0,
    )
    N2: int = option(400, "prediction horizon", unit="samples", low=1, high=5000)
    Nu: int = option(10, "control horizon (number of moves)", low=1, high=400)
    base: str = option(
        "preview",
        "EPSAC base input u_base: the preview controller's roll-out, the shifted previous "
        "optimum or the last input held",
        choices=gen.BASES,
    )
    parameterization: str = option(
        "epsac",
        "the moves U: the paper's pulses and held step, move blocking or Laguerre functions",
        choices=gen.PARAMETERIZATIONS,
    )
    blocking_growth: float = option(
        1.7, "growth of the blocks of the 'blocking' moves", low=1.0, high=5.0
    )
    laguerre_pole: float = option(
        0.98, "pole of the 'laguerre' moves", low=0.0, low_open=True, high=1.0, high_open=True
    )
    zmp_bounds: str = option(
        "support",
        "ZMP rows in the QP: the support polygon's bounds, the reference +/- bound_margin, or none",
        choices=gen.ZMP_BOUNDS,
    )
    bound_constraints: str = option(
        "soft",
        "ZMP rows as soft (slack-penalised) or hard constraints",
        choices=gen.BOUND_CONSTRAINTS,
    )
    bound_margin: float = option(
        0.03, "half-width of the 'reference' ZMP bounds", unit="m", low=0.0, low_open=True, high=0.5
    )
    bound_rows: int | None = option(
        None, "bound only the first predicted samples (None: all N2)", low=1, high=5000
    )
    saturation: str = option(
        "auto",
        "per-sample saturation of the applied jerk: the paper's eq. 16, none, or auto (eq16 for "
        "the EPSAC kinds, none for preview)",
        choices=("auto", *gen.SATURATIONS),
    )
    terminal: str = option(
        "none", "terminal DCM rows (a [ZMP, DCM] model) or none", choices=gen.TERMINALS
    )
    terminal_rows: int = option(1, "last predicted samples in the terminal rows", low=1, high=5000)
    terminal_tolerance: float = option(
        0.0, "half-width of the terminal DCM interval", unit="m", low=0.0, high=0.5
    )
    structure: str = option(
        "realigned",
        "EPSAC model structure: realigned on the state every tick, or independent",
        choices=gen.STRUCTURES,
    )
    alpha: float = option(0.0, "reference filter of EPSAC", low=0.0, high=1.0, high_open=True)
    disturbance_pole: float = option(
        1.0,
        "pole a of the EPSAC disturbance model C/D = 1/(1 - a q^-1) of the ZMP: n(t+k|t) = "
        "a^k n(t) (1: integrated white noise, 0: white noise)",
        low=0.0,
        high=1.0,
    )
    disturbance_period: int = option(
        1,
        "period P of the disturbance model C/D = 1/(1 - a q^-P): n(t+k|t) = a n(t+k-P|t) "
        "(1: an offset; the samples of a stride: a disturbance that repeats every stride)",
        unit="samples",
        low=1,
        high=5000,
    )
    output: str = option(
        "measured",
        "the output y EPSAC and the preview integral close on: the measured ZMP handed to the "
        "generator (the cart-table plant's; the walk's feedback.output) or the model ZMP of "
        "the state",
        choices=gen.OUTPUTS,
    )
    solver: str = option("qpoases", "QP back-end of EPSAC", choices=tuple(sorted(BACKENDS)))
    unconstrained_first: bool = option(
        True, "try the unconstrained optimum before the QP (exact: it is kept only if feasible)"
    )
    preview_time: float = option(
        1.6, "preview window of the preview controller", unit="s", low=0.0, low_open=True, high=5.0
    )

    def _check(self) -> None:
        _require(
            self.Nu <= self.N2,
            f"generator.Nu must satisfy 1 <= Nu <= N2 (got Nu={self.Nu}, N2={self.N2})",
        )
        _require(
            self.kind != "robust-epsac" or self.parameterization == "epsac",
            "generator.parameterization must be 'epsac' for generator.kind='robust-epsac' "
            f"(the eq. 12 map needs the paper's moves; got {self.parameterization!r})",
        )
        for name in ("bound_rows", "terminal_rows"):
            rows = getattr(self, name)
            _require(
                rows is None or rows <= self.N2,
                f"generator.{name} must be <= N2 (got {name}={rows}, N2={self.N2})",
            )

    @property
    def applied_saturation(self) -> str:
        """The saturation in force (``saturation``, or the kind's default)."""
        if self.saturation != "auto":
            return self.saturation
        return "none" if self.kind == "preview" else "eq16"

    def build(self) -> Any:
        """The :class:`~robust_mpc.walking.generator.CartTableGenerator` of this spec."""
        return gen.CartTableGenerator(
            self.model_zc,
            self.Ts,
            kind=self.kind,
            base=self.base,
            zmp_bounds=self.zmp_bounds,
            bound_constraints=self.bound_constraints,
            bound_margin=self.bound_margin,
            bound_rows=self.bound_rows,
            saturation=self.applied_saturation,
            terminal=self.terminal,
            terminal_rows=self.terminal_rows,
            terminal_tolerance=self.terminal_tolerance,
            N2=self.N2,
            Nu=self.Nu,
            parameterization=self.parameterization,
            blocking_growth=self.blocking_growth,
            laguerre_pole=self.laguerre_pole,
            alpha=self.alpha,
            structure=self.structure,
            disturbance_pole=self.disturbance_pole,
            disturbance_period=self.disturbance_period,
            output=self.output,
            solver=self.solver,
            unconstrained_first=self.unconstrained_first,
            preview_time=self.preview_time,
        )


@dataclass(frozen=True)
class AdaptationSpec(Spec):
    """DCM step adaptation: the next footstep moves by exp(omega T) times the DCM error."""

    section: ClassVar[str] = "adaptation"
    enabled: bool = option(True, "adapt the next footstep during single support")
    reference: str = option(
        "relative",
        "the DCM the measured one is compared with: the "
        "model DCM relative to the planned stance foot, the model DCM in "
        "the world, or the nominal gait's",
        choices=ADAPTATION_REFERENCES,
    )
    lateral: bool = option(True, "also adapt the step width")
    deadband: float = option(
        0.01, "soft dead band on the footstep change per axis", unit="m", low=0.0, high=0.2
    )
    error_deadband: float = option(
        0.01,
        "soft dead band on the DCM error per axis, before the exp(omega T) amplification",
        unit="m",
        low=0.0,
        high=0.2,
    )
    freeze_time: float = option(
        0.12, "no change in the last part of the swing", unit="s", low=0.0, high=1.0
    )
    push_release: bool = option(
        False,
        "a push the estimator detects (estimator.push_force) in a swing's last freeze_time "
        "lifts the freeze: the footstep follows the sideways DCM error until the touch-down",
    )
    max_rate: float = option(
        0.01, "largest change of the target per tick", unit="m", low=0.0, low_open=True, high=1.0
    )
    shift_following: bool = option(True, "translate the later footsteps with the adapted one")
    baseline: bool = option(False, "subtract the learned periodic DCM-error baseline")
    baseline_rate: float = option(
        0.3, "update rate per step of the learned baseline", low=0.0, low_open=True, high=1.0
    )
    max_step_length: float = option(
        0.40, "largest forward step, stance frame", unit="m", low=-2.0, high=2.0
    )
    min_step_length: float = option(
        -0.15, "most backward step, stance frame", unit="m", low=-2.0, high=2.0
    )
    min_step_width: float = option(
        0.12, "smallest lateral distance of the feet", unit="m", low=0.0, high=2.0
    )
    max_step_width: float = option(
        0.30, "largest lateral distance of the feet", unit="m", low=0.0, high=2.0
    )
    timing: bool = option(
        True,
        "adapt the remaining swing time together with the footstep (eq. A3 of step_adaptation)",
    )
    min_swing_duration: float = option(
        0.3,
        "shortest swing of the timing adaptation (the nominal one if shorter)",
        unit="s",
        low=0.05,
        high=2.0,
    )
    max_swing_duration: float | None = option(
        None,
        "longest swing of the timing adaptation (None or shorter: the nominal one)",
        unit="s",
        low=0.05,
        high=2.0,
    )
    double_support_timing: bool = option(
        False,
        "lengthen the double support while the step after it could not capture the DCM",
    )
    max_double_support: float = option(
        0.6,
        "longest double support of the double-support timing (the nominal one if shorter)",
        unit="s",
        low=0.0,
        high=5.0,
    )
    timing_weight: float = option(
        0.5,
        "cost of changing the swing by its whole duration, against the step change squared",
        unit="m^2",
        low=0.0,
        low_open=True,
        high=100.0,
    )
    offset_weight: float = option(
        10.0,
        "weight of the DCM offset at touch-down against the step change",
        low=0.0,
        low_open=True,
        high=1e4,
    )
    capture_margin: float = option(
        0.01,
        "the capture bound: the DCM offset error must fit the next sole shrunk by this",
        unit="m",
        low=0.0,
        high=0.05,
    )
    clearance: float = option(
        0.01,
        "smallest gap between the soles of an adapted step (crossing-free)",
        unit="m",
        low=0.0,
        high=0.1,
    )
    path_feedback: bool = option(
        True, "move the rest of the plan so the measured feet land on the nominal footsteps"
    )
    path_gain: float = option(
        0.7, "share of the measured drift corrected at each step", low=0.0, low_open=True, high=1.0
    )
    path_max_shift: float = option(
        0.03, "largest path correction per step", unit="m", low=0.0, high=0.2
    )
    path_max_turn: float = option(
        0.035, "largest heading correction per step", unit="rad", low=0.0, high=0.3
    )

    def _check(self) -> None:
        _require(
            self.min_step_length <= self.max_step_length,
            "adaptation.min_step_length must be <= adaptation.max_step_length "
            f"(got {self.min_step_length} and {self.max_step_length})",
        )
        _require(
            self.min_step_width <= self.max_step_width,
            "adaptation.min_step_width must be <= adaptation.max_step_width "
            f"(got {self.min_step_width} and {self.max_step_width})",
        )

    @property
    def limits(self) -> StepLimits:
        """The step limits in the stance frame."""
        return StepLimits(
            max_step_length=self.max_step_length,
            min_step_length=self.min_step_length,
            min_step_width=self.min_step_width,
            max_step_width=self.max_step_width,
        )


@dataclass(frozen=True)
class FeedbackSpec(Spec):
    """The generator's view of the robot: open loop on its own cart-table state (pulled
    towards the measured COM by the two gains) or closed on the measured COM state."""

    section: ClassVar[str] = "feedback"
    closed_loop: bool = option(
        False,
        "the generator predicts from the measured COM state and the measured output every tick "
        "(false: from its own model state)",
    )
    state: str = option(
        "measured",
        "closed loop: the state EPSAC predicts from, the (filtered) measured state or the model's "
        "(the measurement then enters through the output y and the disturbance model only)",
        choices=FEEDBACK_STATES,
    )
    error_filter: float = option(
        0.2,
        "closed loop: time constant of the C/D = (1 - c q^-1)/(1 - q^-1) filter of the state "
        "error (measured - model), c = tau/(tau + Ts) (0: the raw measured state)",
        unit="s",
        low=0.0,
        high=5.0,
    )
    output: str = option(
        "model-zmp",
        "closed loop: the measured output y of EPSAC, the model ZMP of the measured state or "
        "the measured CoP",
        choices=FEEDBACK_OUTPUTS,
    )
    velocity: str = option(
        "lag-matched",
        "closed loop: the COM velocity of the measured state, the filtered measured velocity or "
        "the model's plus (filtered measured - filtered model) (the filter's lag cancels)",
        choices=FEEDBACK_VELOCITIES,
    )
    acceleration: str = option(
        "model",
        "closed loop: the COM acceleration of the measured state, the model's or g/zc (x - CoP)",
        choices=FEEDBACK_ACCELERATIONS,
    )
    command: str = option(
        "model",
        "closed loop: the COM commanded to the IK, the model state advanced by the jerk or the "
        "measured state advanced by it",
        choices=FEEDBACK_COMMANDS,
    )
    position_gain: float = option(
        0.0, "X[0] += gain (x_measured - X[0]) per tick", low=0.0, high=1.0
    )
    velocity_gain: float = option(
        0.0, "X[1] += gain (v_measured - X[1]) per tick", low=0.0, high=1.0
    )
    velocity_filter: float = option(
        0.03, "time constant of the measured-velocity low-pass", unit="s", low=0.0, high=1.0
    )


@dataclass(frozen=True)
class AnkleSpec(Spec):
    """Foot damping control of the stance ankle (a CoP stabiliser for position servos),
    the crude version of the ``[stabiliser]``'s ankle admittance: it acts only with
    ``stabiliser.enabled = false``."""

    section: ClassVar[str] = "ankle"
    enabled: bool = option(
        True, "rotate the stance sole's target by the CoP error (without the stabiliser)"
    )
    gain: float = option(
        2.0,
        "rotation rate per metre of CoP error",
        unit="rad/(s m)",
        low=0.0,
        low_open=True,
        high=100.0,
    )
    leak: float = option(
        0.3, "time constant of the return to zero", unit="s", low=0.0, low_open=True, high=10.0
    )
    max_angle: float = option(0.1, "largest rotation", unit="rad", low=0.0, low_open=True, high=0.5)
    margin: float = option(
        0.02, "the model ZMP is clipped to the sole shrunk by this", unit="m", low=0.0, high=0.1
    )


@dataclass(frozen=True)
class StabiliserSpec(Spec):
    """DCM/ZMP stabiliser (docs/stabiliser.md): DCM feedback gives the desired ZMP, split
    between the feet in double support; COM, foot force difference and ankle (CoP)
    admittances correct the IK targets of the position-controlled robot. While it is on,
    it replaces the foot damping of ``[ankle]``."""

    section: ClassVar[str] = "stabiliser"
    enabled: bool = option(True, "run the stabiliser (false: the [ankle] foot damping)")
    dcm_gain: float = option(
        2.0,
        "DCM feedback: desired ZMP = model ZMP + (1 + dcm_gain / omega) DCM error",
        unit="1/s",
        low=0.0,
        high=50.0,
    )
    dcm_integral_gain: float = option(
        0.0,
        "DCM feedback on the moving average of the DCM error (times 1 / omega)",
        unit="1/s",
        low=0.0,
        high=50.0,
    )
    dcm_average_time: float = option(
        5.0,
        "time constant of the moving average of the DCM error",
        unit="s",
        low=0.0,
        low_open=True,
        high=100.0,
    )
    frame: str = option(
        "stance",
        "where the measured DCM and CoPs are compared with the model: in the world (a drift "
        "of the real feet from the plan is corrected) or relative to the measured stance "
        "sole (it is not)",
        choices=STABILISER_FRAMES,
    )
    dcm_deadband: float = option(
        0.01,
        "soft dead band on each component of the DCM error (the undisturbed gait's "
        "multibody DCM error gets no feedback)",
        unit="m",
        low=0.0,
        high=0.2,
    )
    dcm_error_limit: float = option(
        0.05,
        "each component of the DCM error is clipped to +-this before the feedback",
        unit="m",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    cop_margin: float = option(
        0.015,
        "desired ZMP and foot CoPs are kept this far inside the soles",
        unit="m",
        low=0.0,
        high=0.05,
    )
    cop_gain: float = option(
        2.0,
        "ankle admittance: sole rotation rate per metre of CoP error at full load",
        unit="rad/(s m)",
        low=0.0,
        high=100.0,
    )
    cop_double_support: bool = option(
        True,
        "the ankle admittance also acts in double support (else only on the stance foot of "
        "a single support; the double-support split then acts through the sole heights)",
    )
    cop_leak: float = option(
        0.3,
        "time constant of the return of the sole rotations to zero",
        unit="s",
        low=0.0,
        low_open=True,
        high=10.0,
    )
    cop_max_angle: float = option(
        0.1, "largest sole rotation per axis", unit="rad", low=0.0, low_open=True, high=0.5
    )
    force_gain: float = option(
        0.02,
        "foot force difference control: rate of the sole height difference per unit of "
        "force-difference error (as a fraction of the total normal force)",
        unit="m/s",
        low=0.0,
        high=1.0,
    )
    force_leak: float = option(
        0.5,
        "time constant of the return of the sole height difference to zero",
        unit="s",
        low=0.0,
        low_open=True,
        high=10.0,
    )
    force_max_offset: float = option(
        0.015,
        "largest sole height difference",
        unit="m",
        low=0.0,
        low_open=True,
        high=0.1,
    )
    com_gain: float = option(
        0.0,
        "COM admittance: COM offset rate per metre of ZMP error (measured minus desired)",
        unit="1/s",
        low=0.0,
        high=50.0,
    )
    com_leak: float = option(
        1.0,
        "time constant of the return of the COM offset to zero",
        unit="s",
        low=0.0,
        low_open=True,
        high=10.0,
    )
    com_max_offset: float = option(
        0.03, "largest COM offset per axis", unit="m", low=0.0, low_open=True, high=0.2
    )
    contact_force: float = option(
        20.0,
        "a foot whose normal force exceeds this is in contact (when no detector says so)",
        unit="N",
        low=0.0,
        high=1e4,
    )
    solver: str = option(
        "qpoases",
        "QP back-end of the double-support wrench distribution",
        choices=tuple(BACKENDS),
    )


@dataclass(frozen=True)
class IKSpec(Spec):
    """Whole-body IK per tick and the servo feed-forward."""

    section: ClassVar[str] = "ik"
    iterations: int = option(2, "IK iterations per tick", low=1, high=50)
    posture_weight: float = option(
        1e-3, "weight of the posture task", low=0.0, low_open=True, high=1e3
    )
    torso_weight: float = option(1e-1, "weight of the torso orientation task", low=0.0, high=1e3)
    feet_weight: float = option(
        1.0,
        "weight of the two sole pose tasks (the COM task's is 1)",
        low=0.0,
        low_open=True,
        high=1e4,
    )
    pelvis_weight: float = option(
        1e-1, "weight of the pelvis orientation task (0: none)", low=0.0, high=1e3
    )
    sole_correction: float = option(
        1.0,
        "gain per tick of the compensation of the IK's horizontal sole residual (0: off)",
        low=0.0,
        high=1.0,
    )
    sole_correction_limit: float = option(
        0.02,
        "bound of each component of the accumulated sole correction",
        unit="m",
        low=0.0,
        low_open=True,
        high=0.2,
    )
    swing_pitch_gain: float = option(
        1.0,
        "share of the measured base pitch (against the IK's base) that the swing sole target "
        "is turned back by, about the stance sole, so that the swing foot lands where the "
        "plan puts it in the world (0: off)",
        low=0.0,
        high=1.0,
    )
    swing_roll_gain: float = option(
        0.0,
        "the same for the measured base roll, where it raises the swing sole only (0: off; "
        "the inner swing leg of a robot rolled over the outer edge of its stance sole lacks "
        "the reach, see docs/stabiliser.md)",
        low=0.0,
        high=1.0,
    )
    swing_tilt_deadband: float = option(
        0.035,
        "soft dead band on the measured base tilt, per axis, before the swing tilt "
        "compensation acts (the tilt of an undisturbed walk is left to the stabiliser)",
        unit="rad",
        low=0.0,
        high=0.5,
    )
    swing_tilt_ramp: float = option(
        0.3,
        "share of the swing over which the swing tilt compensation comes in",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    swing_tilt_leak: float = option(
        0.2,
        "time constant with which a foot's swing tilt compensation leaks to none after its "
        "touch-down",
        unit="s",
        low=0.0,
        high=5.0,
    )
    torque_feedforward: bool = option(
        True, "servo torque feed-forward from the inverse dynamics of the commanded motion"
    )
    feedforward_accel_filter: float = option(
        0.02,
        "low-pass time constant of the feed-forward's accelerations",
        unit="s",
        low=0.0,
        high=1.0,
    )


@dataclass(frozen=True)
class PushSpec(Spec):
    """The disturbance: a projectile thrown at the torso or an applied impulse."""

    section: ClassVar[str] = "push"
    kind: str = option(
        "projectile", "what pushes the robot", choices=("projectile", "impulse", "none")
    )
    time: float = option(
        5.5, "time the push arrives (with phase = 'time')", unit="s", low=0.0, high=1e4
    )
    phase: str = option(
        "time",
        "when the push arrives: at push.time, or in the walk's gait phase of footstep "
        "push.step: the middle of the double support before its swing, 20 %, 50 % or 80 % "
        "of its single support (in the plan as the walk has adapted it by the launch)",
        choices=("time", *PUSH_PHASES),
    )
    step: int | None = option(
        None,
        "footstep whose swing (or the double support before it) push.phase means; 2 is the "
        "first step (None: the middle swing of the plan)",
        low=2,
        high=1000,
    )
    phase_shift: float = option(
        0.0,
        "moves the push within its gait phase by this share of the phase's duration (-0.1: "
        "10 % of the phase earlier); the shifted share must stay in [0, 1]",
        low=-1.0,
        high=1.0,
    )
    height: float | None = option(
        None,
        "height of the hit above the floor (None: the middle of the torso)",
        unit="m",
        low=0.0,
        low_open=True,
        high=3.0,
    )
    speed: float = option(11.0, "projectile speed", unit="m/s", low=0.0, low_open=True, high=100.0)
    mass: float = option(0.5, "projectile mass", unit="kg", low=0.0, low_open=True, high=50.0)
    impulse: float = option(5.5, "impulse of the 'impulse' push", unit="N s", low=0.0, high=500.0)
    direction_deg: float = option(
        0.0,
        "horizontal direction the push acts in, from +x (0: from behind, pushing forward; 90: "
        "towards +y, i.e. from the robot's right)",
        unit="deg",
        low=-360.0,
        high=360.0,
    )

    def _check(self) -> None:
        if self.phase in PUSH_PHASES:
            share = PUSH_PHASES[self.phase][1] + self.phase_shift
            _require(
                0.0 <= share <= 1.0,
                f"push.phase_shift must keep the push inside its phase: the share "
                f"{PUSH_PHASES[self.phase][1]} of push.phase={self.phase!r} plus the shift must "
                f"be in [0, 1] (got phase_shift={self.phase_shift!r}, share {share:.3g})",
            )
        used = PUSH_USES[self.kind]
        for f in fields_of(type(self)):
            if f.name != "kind" and f.name not in used and getattr(self, f.name) != f.default:
                raise ProblemDefinitionError(
                    f"push.{f.name} does not apply to push.kind={self.kind!r} (it uses "
                    f"{', '.join(used) or 'no other field'}; "
                    f"got {f.name}={getattr(self, f.name)!r})"
                )

    def arrival_time(self, plan: Any) -> float:
        """The time the push arrives [s] in the walk of ``plan`` (a
        :class:`~robust_mpc.walking.gait.GaitPlan`): :attr:`time`, or the instant of
        :attr:`phase` (:data:`PUSH_PHASES`) in the swing of footstep :attr:`step` (default:
        the middle swing, footstep ``2 + (len(footsteps) - 3) // 2``).

        Raises
        ------
        ProblemDefinitionError
            ``push.step`` is not a footstep of the plan that is stepped to
        """
        point = self.phase_point(plan)
        if point is None:
            return float(self.time)
        return float(plan.phase_instant(*point))

    def phase_point(self, plan: Any) -> tuple[int, str, float] | None:
        """``(footstep, "single" | "double", share)`` of :attr:`phase` in ``plan`` (None for
        ``phase = "time"``): the walk's push follows that phase of its plan as adapted by
        the launch (a touch-down wait before the push moves it,
        :class:`~robust_mpc.locomotion.options.ProjectilePush`).

        Raises
        ------
        ProblemDefinitionError
            ``push.step`` is not a footstep of the plan that is stepped to
        """
        if self.phase == "time":
            return None
        last = len(plan.footsteps) - 1
        step = 2 + (last - 2) // 2 if self.step is None else int(self.step)
        _require(
            2 <= step <= last,
            f"push.step must be a footstep of the plan, 2 <= step <= {last} "
            f"(got step={step} for a plan of {last + 1} footsteps)",
        )
        which, share = PUSH_PHASES[self.phase]
        return step, which, float(share + self.phase_shift)

    @property
    def direction(self) -> tuple[float, float]:
        """The unit vector of :attr:`direction_deg` (rounded to 12 digits: 90 deg is (0, 1))."""
        rad = math.radians(self.direction_deg)
        return (round(math.cos(rad), 12) + 0.0, round(math.sin(rad), 12) + 0.0)


@dataclass(frozen=True)
class PlantSpec(Spec):
    """The robot and its physics simulation."""

    section: ClassVar[str] = "plant"
    robot: str = option(
        "coman",
        "robot (a registry robot with a physics model; its gait table sets the fields left "
        "at their defaults)",
        choices=ROBOTS,
    )
    com_height: float = option(
        0.50,
        "COM height above the sole of the standing posture (sets the knee bend)",
        unit="m",
        low=0.1,
        high=2.0,
    )
    physics_dt: float = option(0.001, "physics step", unit="s", low=0.0, low_open=True, high=0.001)
    duration: float | None = option(
        None,
        "simulated time (None: the plan's duration)",
        unit="s",
        low=0.0,
        low_open=True,
        high=1e4,
    )
    fall_height: float = option(
        0.30,
        "the robot has fallen when the pelvis is below this above the ground under it",
        unit="m",
        low=0.0,
        high=2.0,
    )
    mass_scale: float = option(
        1.0,
        "factor of every link mass and inertia of the simulated robot (the controller's "
        "models keep the nominal masses)",
        low=0.2,
        high=5.0,
    )


@dataclass(frozen=True)
class TerrainSpec(Spec):
    """The ground of the physics walk: a slope, a floor step, the friction (the walker does
    not know it: it finds the ground by touch-down)."""

    section: ClassVar[str] = "terrain"
    slope_deg: float = option(
        0.0,
        "tilt of the floor about the lateral axis through the start (positive: uphill)",
        unit="deg",
        low=-10.0,
        high=10.0,
    )
    floor_step: float = option(
        0.0,
        "height of an edge in the floor (positive: up, negative: down; 0: none)",
        unit="m",
        low=-0.08,
        high=0.08,
    )
    floor_step_at: int | None = option(
        None,
        "the planned footstep that lands first on the new level; the edge lies between it "
        "and the previous one (None: the middle footstep of the plan)",
        low=2,
        high=400,
    )
    friction: float | None = option(
        None,
        "sliding friction coefficient of the floor and the soles (None: the robot's, 1.0 "
        "for COMAN)",
        low=0.0,
        low_open=True,
        high=5.0,
    )

    def _check(self) -> None:
        _require(
            not (self.slope_deg != 0.0 and self.floor_step != 0.0),
            "terrain.slope_deg and terrain.floor_step exclude each other (got slope_deg="
            f"{self.slope_deg!r} with floor_step={self.floor_step!r})",
        )
        _require(
            self.floor_step_at is None or self.floor_step != 0.0,
            "terrain.floor_step_at acts only with a floor step (got floor_step_at="
            f"{self.floor_step_at!r} with floor_step=0.0)",
        )


@dataclass(frozen=True)
class CartTableSpec(Spec):
    """The cart-table level of a walk: two cart-table plants (x, y) instead of the robot."""

    section: ClassVar[str] = "cart_table"
    plant_zc: float | None = option(
        None,
        "COM height of the cart-table plant (None: generator.model_zc, no mismatch)",
        unit="m",
        low=0.0,
        low_open=True,
        high=2.0,
    )
    robot_mass: float | None = option(
        None,
        "mass the pushes act on (None: the robot's)",
        unit="kg",
        low=0.0,
        low_open=True,
        high=1000.0,
    )
    mass_scale: float = option(1.0, "plant mass / robot_mass", low=0.0, low_open=True, high=10.0)
    measurement_noise: float = option(
        0.0, "std of the white noise on the measured COM position", unit="m", low=0.0, high=0.1
    )
    divergence: float = option(
        1.0,
        "the run stops as diverged when the ZMP error exceeds this",
        unit="m",
        low=0.0,
        low_open=True,
        high=100.0,
    )


@dataclass(frozen=True)
class SensorsSpec(Spec):
    """The robot's sensors (pelvis IMU, joint encoders, ankle force/torque sensors) and
    what the controller reads: the state estimate from them or the simulator's truth.

    The defaults are those of the hardware classes COMAN carries (``docs/estimation.md``):
    a MEMS IMU sampled at 200 Hz (gyro 0.005 rad/s, accelerometer 0.05 m/s^2 per sample,
    orientation 0.5 deg: a MicroStrain 3DM-GX3-class unit), 14-bit absolute joint encoders
    (quantisation step 2 pi / 2^14 = 3.8e-4 rad, 1.1e-4 rad std) and ATI Mini45-class
    six-axis force/torque sensors (0.2 N, 0.005 N m). A bias field is the standard
    deviation of a constant offset drawn once per run from ``seed``."""

    section: ClassVar[str] = "sensors"
    source: str = option(
        "estimate",
        "what the controller reads: the state estimate from the sensors, or the simulator's "
        "ground truth (the ablation)",
        choices=("estimate", "truth"),
    )
    noise_scale: float = option(
        1.0, "scale of every noise and bias std (0: ideal sensors)", low=0.0, high=100.0
    )
    delay: float = option(
        0.005,
        "latency of every sensor (rounded to control ticks), added to its own delay",
        unit="s",
        low=0.0,
        high=0.2,
    )
    seed: int = option(0, "seed of the noise and the biases", low=0, high=1e9)
    gyro_noise: float = option(0.005, "gyro white noise std", unit="rad/s", low=0.0, high=1.0)
    gyro_bias: float = option(0.002, "gyro bias std", unit="rad/s", low=0.0, high=1.0)
    accel_noise: float = option(
        0.05, "accelerometer white noise std", unit="m/s^2", low=0.0, high=10.0
    )
    accel_bias: float = option(0.02, "accelerometer bias std", unit="m/s^2", low=0.0, high=10.0)
    orientation_noise: float = option(
        0.0087, "IMU orientation white noise std per axis", unit="rad", low=0.0, high=0.5
    )
    orientation_bias: float = option(
        0.0035, "IMU orientation bias std per axis", unit="rad", low=0.0, high=0.5
    )
    encoder_noise: float = option(
        1.1e-4, "joint encoder white noise std", unit="rad", low=0.0, high=0.1
    )
    encoder_bias: float = option(
        2e-4, "joint encoder offset std (calibration)", unit="rad", low=0.0, high=0.1
    )
    force_noise: float = option(0.2, "F/T force white noise std", unit="N", low=0.0, high=100.0)
    force_bias: float = option(
        0.5, "F/T force bias std (after taring)", unit="N", low=0.0, high=100.0
    )
    torque_noise: float = option(
        0.005, "F/T moment white noise std", unit="N m", low=0.0, high=10.0
    )
    torque_bias: float = option(
        0.02, "F/T moment bias std (after taring)", unit="N m", low=0.0, high=10.0
    )
    imu_delay: float = option(0.0, "own latency of the IMU", unit="s", low=0.0, high=0.2)
    encoder_delay: float = option(0.0, "own latency of the encoders", unit="s", low=0.0, high=0.2)
    ft_delay: float = option(
        0.0, "own latency of the force/torque sensors", unit="s", low=0.0, high=0.2
    )


@dataclass(frozen=True)
class PostureSpec(Spec):
    """Base tilt feedback (:mod:`robust_mpc.locomotion.posture`): the torso and pelvis
    targets of the IK turned against the estimated base tilt and its rate (a hip
    strategy), and the soles in contact turned so that they stay flat under a tilted base
    (an ankle strategy)."""

    section: ClassVar[str] = "posture"
    enabled: bool = option(
        True,
        "turn the IK's torso, pelvis and sole targets by the estimated base tilt (acts with "
        "sensors.source = 'estimate' only)",
    )
    tilt_gain: float = option(
        0.0,
        "torso and pelvis target rotation per radian of base tilt, against the tilt "
        "(negative: with it)",
        unit="rad/rad",
        low=-2.0,
        high=2.0,
    )
    rate_gain: float = option(
        0.05,
        "torso and pelvis target rotation per rad/s of base tilt rate, against it",
        unit="s",
        low=-0.5,
        high=0.5,
    )
    sole_gain: float = option(
        0.0,
        "rotation rate of the target of a sole in contact per radian of its measured tilt "
        "from the ground, against the tilt (0: off)",
        unit="1/s",
        low=0.0,
        high=200.0,
    )
    sole_leak: float = option(
        0.2,
        "time constant of the sole rotation's return to zero",
        unit="s",
        low=0.0,
        low_open=True,
        high=10.0,
    )
    rate_filter: float = option(
        0.02, "time constant of the tilt rate's low-pass", unit="s", low=0.0, high=1.0
    )
    deadband: float = option(
        0.02, "base tilt below which nothing acts (per axis)", unit="rad", low=0.0, high=0.2
    )
    max_angle: float = option(
        0.15, "largest target rotation (per axis)", unit="rad", low=0.0, low_open=True, high=0.5
    )


@dataclass(frozen=True)
class EstimatorSpec(Spec):
    """The state estimator (base, COM, contacts) and the contact detector."""

    section: ClassVar[str] = "estimator"
    com_position_noise: float = option(
        0.001,
        "std of the kinematic COM measurement of the COM Kalman filter",
        unit="m",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    com_acceleration_noise: float = option(
        20.0,
        "std of the COM acceleration the LIPM does not explain (process noise)",
        unit="m/s^2",
        low=0.0,
        low_open=True,
        high=100.0,
    )
    orientation_gain: float = option(
        0.05,
        "gain per tick pulling the gyro-integrated base orientation to the IMU orientation",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    vertical_filter: float = option(
        0.02, "time constant of the vertical COM filter", unit="s", low=0.0, high=1.0
    )
    predict_delay: bool = option(True, "predict the COM state over the sensor delay with the LIPM")
    pivot_on_cop: bool = option(
        True,
        "a foot in contact turns about its CoP (the leg odometry keeps the CoP in place)",
    )
    touchdown_force: float = option(
        0.15,
        "touch-down when the normal force exceeds this share of the robot's weight",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    liftoff_force: float = option(
        0.05,
        "lift-off when the normal force falls below this share of the robot's weight",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    touchdown_ticks: int = option(
        1, "ticks over the touch-down threshold before a touch-down (debounce)", low=1, high=20
    )
    liftoff_ticks: int = option(
        2, "ticks under the lift-off threshold before a lift-off (debounce)", low=1, high=20
    )
    push_force: float = option(
        0.0,
        "a push is detected when the estimated horizontal external force (mass times the IMU "
        "acceleration minus the F/T forces) exceeds this (0: no push detection)",
        unit="N",
        low=0.0,
        high=1e4,
    )
    push_rearm: float = option(
        1.0,
        "after a detected push, the next is detected only once the estimated external force "
        "stayed under push_force this long",
        unit="s",
        low=0.0,
        high=100.0,
    )

    def _check(self) -> None:
        _require(
            self.push_force > 0.0 or self.push_rearm == 1.0,
            "estimator.push_rearm acts only with estimator.push_force > 0 (got "
            f"push_rearm={self.push_rearm!r} with push_force={self.push_force!r})",
        )
        _require(
            self.liftoff_force < self.touchdown_force,
            "estimator.liftoff_force must be below estimator.touchdown_force (hysteresis; got "
            f"liftoff_force={self.liftoff_force!r}, touchdown_force={self.touchdown_force!r})",
        )


_SECTIONS: dict[str, type[Spec]] = {
    "gait": GaitSpec,
    "generator": GeneratorSpec,
    "adaptation": AdaptationSpec,
    "feedback": FeedbackSpec,
    "ankle": AnkleSpec,
    "stabiliser": StabiliserSpec,
    "posture": PostureSpec,
    "ik": IKSpec,
    "push": PushSpec,
    "plant": PlantSpec,
    "terrain": TerrainSpec,
    "cart_table": CartTableSpec,
    "sensors": SensorsSpec,
    "estimator": EstimatorSpec,
}


@dataclass(frozen=True)
class WalkSpec:
    """A whole walk: one instance of each section (defaults: the paper's walk with its push).

    ``WalkSpec.from_dict({"gait": {"step_length": 0.3}})`` builds one from TOML-like tables;
    :meth:`with_values` changes fields by their dotted names. ``explicit`` holds the dotted
    names of the fields given to :meth:`from_dict` or :meth:`with_values` (not compared):
    they keep their values under a robot's defaults (:func:`resolve_defaults`).
    """

    gait: GaitSpec = field(default_factory=GaitSpec)
    generator: GeneratorSpec = field(default_factory=GeneratorSpec)
    adaptation: AdaptationSpec = field(default_factory=AdaptationSpec)
    feedback: FeedbackSpec = field(default_factory=FeedbackSpec)
    ankle: AnkleSpec = field(default_factory=AnkleSpec)
    stabiliser: StabiliserSpec = field(default_factory=StabiliserSpec)
    posture: PostureSpec = field(default_factory=PostureSpec)
    ik: IKSpec = field(default_factory=IKSpec)
    push: PushSpec = field(default_factory=PushSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    terrain: TerrainSpec = field(default_factory=TerrainSpec)
    cart_table: CartTableSpec = field(default_factory=CartTableSpec)
    sensors: SensorsSpec = field(default_factory=SensorsSpec)
    estimator: EstimatorSpec = field(default_factory=EstimatorSpec)
    explicit: frozenset[str] = field(default=frozenset(), compare=False, repr=False)

    sections: ClassVar[dict[str, type[Spec]]] = _SECTIONS

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise _fail(name, f"a {cls.__name__}", getattr(self, name))
        object.__setattr__(self, "explicit", frozenset(str(p) for p in self.explicit))
        if self.adaptation.push_release:
            _require(
                self.estimator.push_force > 0.0 and self.sensors.source == "estimate",
                "adaptation.push_release needs the estimator's push detection: "
                "estimator.push_force > 0 and sensors.source = 'estimate' (got "
                f"push_force={self.estimator.push_force!r}, "
                f"source={self.sensors.source!r})",
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> WalkSpec:
        """From ``{section: {key: value}}``; unknown sections and keys are named errors."""
        if not isinstance(data, Mapping):
            raise _fail("walk spec", "a table of sections", data)
        for key in data:
            if key not in _SECTIONS:
                raise ProblemDefinitionError(
                    f"the walk spec has no section {key!r}{did_you_mean(key, list(_SECTIONS))} "
                    f"(sections: {', '.join(_SECTIONS)})"
                )
        sections: dict[str, Any] = {k: _SECTIONS[k].from_dict(v) for k, v in data.items()}
        given = frozenset(f"{k}.{key}" for k, table in data.items() for key in table)
        return cls(**sections, explicit=given)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """``{section: {key: value}}`` of every field."""
        return {name: getattr(self, name).to_dict() for name in _SECTIONS}

    def with_values(self, values: Mapping[str, Any]) -> WalkSpec:
        """A copy with fields changed by dotted name, e.g. ``{"gait.step_length": 0.3}``."""
        tables: dict[str, dict[str, Any]] = {}
        for path, value in values.items():
            section, _, key = str(path).partition(".")
            if section not in _SECTIONS or not key:
                raise ProblemDefinitionError(
                    f"a walk spec field is named 'section.key' with a section of "
                    f"{', '.join(_SECTIONS)} (got {path!r}{did_you_mean(section, list(_SECTIONS))})"
                )
            tables.setdefault(section, {})[key] = value
        changed: dict[str, Any] = {}
        for section, table in tables.items():
            current = getattr(self, section).to_dict()
            names = list(current)
            for key in table:
                if key not in names:
                    raise ProblemDefinitionError(
                        f"{section} has no key {key!r}{did_you_mean(key, names)} "
                        f"(keys: {', '.join(names)})"
                    )
            current.update(table)
            changed[section] = _SECTIONS[section](**current)
        given = self.explicit | frozenset(str(p) for p in values)
        return dataclasses.replace(self, **changed, explicit=given)

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> WalkSpec:
        """From a TOML file of ``[section]`` tables (see :meth:`to_toml`)."""
        p = Path(path)
        if not p.is_file():
            raise ProblemDefinitionError(f"walk spec file {str(p)!r} does not exist")
        try:
            data = _toml.loads(p.read_text())
        except (_toml.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ProblemDefinitionError(
                f"walk spec file {str(p)!r} is not valid TOML: {e}"
            ) from None
        return cls.from_dict(data)

    def to_toml(self) -> str:
        """The spec as TOML, one ``[section]`` table each (None values as comments)."""
        out: list[str] = []
        for section, table in self.to_dict().items():
            out.append(f"[{section}]")
            for key, value in table.items():
                if value is None:
                    out.append(f"# {key} = (None)")
                elif isinstance(value, bool):
                    out.append(f"{key} = {'true' if value else 'false'}")
                elif isinstance(value, str):
                    out.append(f'{key} = "{value}"')
                elif isinstance(value, list) and value and isinstance(value[0], list):
                    rows = ", ".join(f"[{', '.join(repr(float(v)) for v in r)}]" for r in value)
                    out.append(f"{key} = [{rows}]")
                elif isinstance(value, list):
                    out.append(f"{key} = [{', '.join(repr(float(v)) for v in value)}]")
                else:
                    out.append(f"{key} = {value!r}")
            out.append("")
        return "\n".join(out)

    def items(self) -> Iterator[tuple[str, Any]]:
        """``("section.key", value)`` of every field."""
        for section, table in self.to_dict().items():
            for key, value in table.items():
                yield f"{section}.{key}", value


# gait fields that a walking command or path replaces (see GaitSpec._check)
_STEERED_OUT = {"gait.step_length": ("command", "path"), "gait.n_steps": ("path",)}


def resolve_defaults(spec: WalkSpec, defaults: Mapping[str, Any]) -> WalkSpec:
    """The spec with a robot's defaults in the fields left at their defaults.

    ``defaults`` maps dotted field names to values (a robot's table, e.g. TALOS's step
    length). A field the user set keeps its value: a field of ``spec.explicit`` (given to
    :meth:`WalkSpec.from_dict`, :meth:`WalkSpec.with_values`, a TOML file or a flag) or
    whose value differs from the field's default. Another field takes the table's value,
    unless it does not act in the spec (a push field the push kind does not use, an option
    whose switch is off: :data:`PUSH_USES`, :data:`SWITCHES`; the step length and count that
    a walking command or path replaces). The defaults of the walk spec are COMAN's,
    so COMAN's table is empty.

    Raises
    ------
    ProblemDefinitionError
        a name of ``defaults`` is not a field, or a value is out of its range.
    """
    plain = WalkSpec().to_dict()
    current = spec.to_dict()
    values: dict[str, Any] = {}
    for path, value in defaults.items():
        section, _, key = str(path).partition(".")
        if section not in plain or key not in plain[section]:
            raise ProblemDefinitionError(f"robot default {path!r} is not a walk spec field")
        if section == "push" and key != "kind" and key not in PUSH_USES[spec.push.kind]:
            continue
        switch = SWITCHES.get(str(path))
        if switch is not None and dict(spec.items())[switch[0]] not in switch[1]:
            continue
        if any(getattr(spec.gait, k) for k in _STEERED_OUT.get(str(path), ())):
            continue  # the command or path sets it
        if path not in spec.explicit and current[section][key] == plain[section][key]:
            values[path] = value
    if not values:
        return spec
    return dataclasses.replace(spec.with_values(values), explicit=spec.explicit)


# ------------------------------------------------------------------------------- derived
def schema() -> dict[str, tuple[SpecField, ...]]:
    """``{section: fields}``: the scenario TOML schema of a walk."""
    return {name: fields_of(cls) for name, cls in _SECTIONS.items()}


def _format_default(f: SpecField) -> str:
    v = f.default
    if v is None:
        return "None"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    return f"{v:g}"


def _accepts(f: SpecField) -> str:
    if f.info.choices is not None:
        text = ", ".join(f'"{c}"' for c in f.info.choices)
    elif f.kind == "bool":
        text = "true, false"
    elif f.kind.startswith("rows"):
        text = f"rows of {f.kind[4:]} numbers"
    elif f.kind.startswith("vec"):
        text = f"{f.kind[3:]} numbers"
    else:
        text = f.info.range_text(f.kind) or f.kind
    return text + (" or None" if f.optional else "")


def markdown_table() -> str:
    """The documentation table of every field (key, default, accepted values, unit, doc)."""
    lines = [
        "| key | default | accepted | unit | meaning |",
        "| --- | --- | --- | --- | --- |",
    ]
    for section, fields in schema().items():
        for f in fields:
            lines.append(
                f"| `{section}.{f.name}` | `{_format_default(f)}` | {_accepts(f)} | "
                f"{f.info.unit} | {f.info.doc} |"
            )
    return "\n".join(lines) + "\n"


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low == "true":
        return True
    if low == "false":
        return False
    raise argparse.ArgumentTypeError(f"expected true or false (got {text!r})")


def _parse_int(text: str) -> int:
    """An integer, also written as an integral float (``"2.0"``) as TOML and Python allow."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer (got {text!r})") from None
    if not (math.isfinite(value) and value == int(value)):
        raise argparse.ArgumentTypeError(f"expected an integer (got {text!r})")
    return int(value)


def _parser_of(f: SpecField) -> Any:
    base: Any = {"bool": _parse_bool, "int": _parse_int, "float": float, "str": str}.get(
        f.kind, float
    )
    if not f.optional:
        return base

    def parse(text: str) -> Any:
        return None if text.strip().lower() == "none" else base(text)

    return parse


#: short command-line aliases of some fields
_ALIASES: dict[str, tuple[str, ...]] = {
    "plant.robot": ("--robot",),
    "sensors.noise_scale": ("--sensor-noise",),
    "sensors.delay": ("--sensor-delay",),
    "terrain.slope_deg": ("--slope",),
    "terrain.floor_step": ("--floor-step",),
    "terrain.friction": ("--friction",),
    "plant.mass_scale": ("--mass-scale",),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One ``--section.key`` flag per spec field (absent flags keep the spec's default)."""
    for section, fields in schema().items():
        group = parser.add_argument_group(f"[{section}]", _SECTIONS[section].__doc__)
        for f in fields:
            kw: dict[str, Any] = {"type": _parser_of(f), "default": argparse.SUPPRESS}
            if f.kind.startswith("rows"):
                n = int(f.kind[4:])
                kw.update(type=float, nargs=n, action="append", metavar="X")
            elif f.kind.startswith("vec"):
                kw["nargs"] = int(f.kind[3:])
            metavar = {"bool": "{true,false}", "int": "N", "float": "X", "str": "NAME"}
            if f.info.choices is not None:
                kw["metavar"] = "{" + ",".join(f.info.choices) + "}"
            elif not f.kind.startswith(("vec", "rows")):
                kw["metavar"] = metavar[f.kind]
            unit = f" [{f.info.unit}]" if f.info.unit else ""
            repeat = "; repeat the flag for each row" if f.kind.startswith("rows") else ""
            kw["help"] = f"{f.info.doc}{unit} (default {_format_default(f)}{repeat})".replace(
                "%", "%%"
            )
            flags = [f"--{section}.{f.name}", *_ALIASES.get(f"{section}.{f.name}", ())]
            group.add_argument(*flags, dest=f"spec:{section}.{f.name}", **kw)
        if section == "gait":
            group.add_argument(
                "--command",
                nargs=3,
                type=float,
                metavar=("VX", "VY", "WZ"),
                default=argparse.SUPPRESS,
                dest="steer:command",
                help="one constant walking command for the whole walk [m/s, m/s, rad/s] "
                "(gait.command = [[0, VX, VY, WZ]])",
            )
            group.add_argument(
                "--path",
                metavar="FILE",
                default=argparse.SUPPRESS,
                dest="steer:path",
                help="walk through the waypoints of a TOML (waypoints = [[x, y, heading_deg], "
                "...]) or CSV (x, y, heading_deg a line) file (gait.path)",
            )


def from_arguments(args: argparse.Namespace, base: WalkSpec | None = None) -> WalkSpec:
    """The spec of parsed ``--section.key`` flags over ``base`` (default :class:`WalkSpec`)."""
    values = {k.removeprefix("spec:"): v for k, v in vars(args).items() if k.startswith("spec:")}
    given = vars(args)
    if "steer:command" in given:
        if "gait.command" in values:
            raise ProblemDefinitionError("--command and --gait.command exclude each other")
        vx, vy, wz = given["steer:command"]
        values["gait.command"] = [[0.0, vx, vy, wz]]
    if "steer:path" in given:
        from .planner import load_path

        if "gait.path" in values:
            raise ProblemDefinitionError("--path and --gait.path exclude each other")
        values["gait.path"] = load_path(given["steer:path"]).tolist()
    return (base or WalkSpec()).with_values(values)
