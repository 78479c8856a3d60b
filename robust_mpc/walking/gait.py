"""Gait planning: footsteps, support phases, ZMP reference, support polygons, swing feet.

Conventions (see ``docs/walking_gait.md``)
------------------------------------------
* World frame: x forward, y left, z up; a footstep is the *ankle projection* of a foot on
  the ground, with a heading ``yaw``. The sole (:class:`~robust_mpc.walking.support.SoleGeometry`)
  is placed about it.
* ``footsteps[0]`` and ``footsteps[1]`` are the two feet of the initial stance;
  ``footsteps[0]`` is the first foot to swing. For ``j >= 2``, footstep ``j`` is reached by
  the foot that stood on footstep ``j - 2`` while footstep ``j - 1`` is the stance foot.
* Step cycle ``Tc`` (default 0.6 s) = single support ``(1 - d) Tc`` + double support
  ``d Tc`` with the double-support fraction ``d`` (default 0.25, the paper's 25/75 split).
* Time line::

      start_hold | start (DS) | SS_2 | DS_2 | SS_3 | DS_3 | ... | SS_M | stop (DS) | end_hold

  ``start_hold``: both feet down, ZMP at the centre of the two feet; ``start``: initial
  double support, the ZMP moves from that centre to the first stance foot
  (``footsteps[1]``); ``SS_j``: single support on footstep ``j - 1`` while the other foot
  swings from ``j - 2`` to ``j``; ``DS_j``: double support on ``j - 1`` and ``j``, the ZMP
  moves from ``j - 1`` to ``j``; ``stop``: final double support, the ZMP moves from the last
  stance foot back to the centre of the two feet; ``end_hold``: stays there.
* ZMP reference: on the stance foot's ZMP point (ankle projection plus ``zmp_offset`` in
  the foot frame) during single support; in double support it moves **linearly in time**
  from the foot it leaves to the foot it reaches (``zmp_transition="smooth"`` uses the
  quintic blend instead, with zero ZMP velocity at both ends).
* ZMP bounds (per axis, ``[x_min, x_max, y_min, y_max]``, usable as decoupled ZMP
  constraints): ``bounds_mode="interpolated"`` (default) uses the sole box of the stance
  foot in single support and, in double support, the box interpolated between the two
  feet's boxes with the same blend as the ZMP reference. The box of a turned foot is the
  largest axis-aligned box inside its sole
  (:func:`~robust_mpc.walking.support.sole_inner_box`; the sole itself for a foot along
  the x or y axis). That box is a convex combination of boxes inside the two soles, so it
  always lies inside the true support polygon (the convex hull of both soles) and always
  contains the reference: satisfying it is *sufficient* for balance.
  ``bounds_mode="hull"`` uses the bounding box of the convex hull of the feet in contact
  (the bounding boxes of turned soles): larger, but only *necessary* (its corners may lie
  outside the hull when the feet are offset in x and y, which they are in every walking
  double support).
* The exact support polygon (:meth:`GaitPlan.support_polygon`) is the convex hull of the
  soles in contact.

Sampled quantities use ``t_k = k Ts``; the preview window at sample ``k`` holds samples
``k + 1 .. k + N2`` (the paper's ``W_Z = [w_1 .. w_N2]``), padded past the end of the plan
with its last value.

Online re-planning (push recovery): :class:`GaitPlan` is immutable;
:meth:`GaitPlan.with_footstep` returns a new plan with one footstep moved (optionally
with all the following ones), with the same timing, and :meth:`GaitPlan.evaluate`
gives everything at a time ``t``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ..exceptions import ProblemDefinitionError
from . import _validate as _v
from .support import (
    SoleGeometry,
    convex_hull,
    polygon_violation,
    sole_box,
    sole_corners,
    sole_inner_box,
)
from .swing import quintic_blend, swing_foot_trajectory

__all__ = [
    "FeetState",
    "Footstep",
    "GaitPlan",
    "GaitSample",
    "GaitTiming",
    "GaitTrajectory",
    "Phase",
    "Side",
    "SupportKind",
    "ZmpReference",
    "footstep_sequence",
    "walking_plan",
]

_EPS_T = 1e-9  # time tolerance for phase look-up [s]


class Side(str, Enum):
    """Which foot."""

    LEFT = "left"
    RIGHT = "right"

    @property
    def index(self) -> int:  # type: ignore[override]  # shadows str.index: the foot's column
        """Column of this foot in per-foot arrays: 0 = left, 1 = right."""
        return 0 if self is Side.LEFT else 1

    @property
    def sign(self) -> float:
        """+1 for the left foot (y > 0 side), -1 for the right foot."""
        return 1.0 if self is Side.LEFT else -1.0

    @property
    def other(self) -> Side:
        return Side.RIGHT if self is Side.LEFT else Side.LEFT


class SupportKind(str, Enum):
    """Contact state of a phase."""

    DOUBLE = "double"
    SINGLE = "single"


@dataclass(frozen=True)
class Footstep:
    """A foot placement.

    Parameters
    ----------
    x, y : float, ankle projection on the ground [m]
    yaw : float, heading [rad]
    side : Side, which foot
    """

    x: float
    y: float
    yaw: float = 0.0
    side: Side = Side.LEFT

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _v.finite("footstep x", self.x))
        object.__setattr__(self, "y", _v.finite("footstep y", self.y))
        object.__setattr__(self, "yaw", _v.finite("footstep yaw", self.yaw))
        try:
            object.__setattr__(self, "side", Side(self.side))
        except ValueError:
            raise ProblemDefinitionError(
                f"footstep side must be 'left' or 'right' (got {self.side!r})"
            ) from None

    @property
    def pose(self) -> tuple[float, float, float]:
        """``(x, y, yaw)`` [m, m, rad]."""
        return (self.x, self.y, self.yaw)


@dataclass(frozen=True)
class GaitTiming:
    """Durations of the gait phases.

    Parameters
    ----------
    step_cycle : float, duration of one step, single plus double support [s] (paper: 0.6)
    double_support_fraction : float, share of the step cycle in double support, in (0, 1)
        (paper: 0.25)
    hold_start : float, standing time at the start, ZMP at the centre of the feet [s], >= 0
    start_duration : float or None, initial double support in which the ZMP moves from the
        centre to the first stance foot [s]; ``None``: one double-support duration
    stop_duration : float or None, final double support in which the ZMP moves from the
        last stance foot back to the centre [s]; ``None``: one double-support duration
    hold_end : float, standing time at the end [s], >= 0
    """

    step_cycle: float = 0.6
    double_support_fraction: float = 0.25
    hold_start: float = 0.5
    start_duration: float | None = None
    stop_duration: float | None = None
    hold_end: float = 0.5

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "step_cycle", _v.positive("step_cycle", self.step_cycle, " s"))
        set_(
            self,
            "double_support_fraction",
            _v.open_unit("double_support_fraction", self.double_support_fraction),
        )
        set_(self, "hold_start", _v.non_negative("hold_start", self.hold_start, " s"))
        set_(self, "hold_end", _v.non_negative("hold_end", self.hold_end, " s"))
        for name in ("start_duration", "stop_duration"):
            val = getattr(self, name)
            if val is not None:
                set_(self, name, _v.positive(name, val, " s"))

    @property
    def double_support(self) -> float:
        """Double-support duration ``d Tc`` [s]."""
        return self.double_support_fraction * self.step_cycle

    @property
    def single_support(self) -> float:
        """Single-support (swing) duration ``(1 - d) Tc`` [s]."""
        return (1.0 - self.double_support_fraction) * self.step_cycle

    @property
    def start(self) -> float:
        """Initial double-support duration [s]."""
        return self.double_support if self.start_duration is None else self.start_duration

    @property
    def stop(self) -> float:
        """Final double-support duration [s]."""
        return self.double_support if self.stop_duration is None else self.stop_duration


@dataclass(frozen=True)
class Phase:
    """One phase of a gait plan.

    Attributes
    ----------
    index : int, position in :attr:`GaitPlan.phases`
    label : str, ``"start_hold"``, ``"start"``, ``"single"``, ``"double"``, ``"stop"`` or
        ``"end_hold"``
    kind : SupportKind
    t_start, t_end : float, phase interval ``[t_start, t_end)`` [s]
    contacts : tuple of int, footstep indices in contact
    swing : (int, int) or None, (lift-off footstep, touch-down footstep) in single support
    zmp_start, zmp_end : (float, float), ZMP reference at the ends of the phase [m]
    bounds_start, bounds_end : 4-tuple, ``(x_min, x_max, y_min, y_max)`` at the ends [m]
    """

    index: int
    label: str
    kind: SupportKind
    t_start: float
    t_end: float
    contacts: tuple[int, ...]
    swing: tuple[int, int] | None
    zmp_start: tuple[float, float]
    zmp_end: tuple[float, float]
    bounds_start: tuple[float, float, float, float]
    bounds_end: tuple[float, float, float, float]

    @property
    def duration(self) -> float:
        """``t_end - t_start`` [s]."""
        return self.t_end - self.t_start


@dataclass(frozen=True)
class FeetState:
    """Both feet at some times; the axis before the last is (left, right).

    Attributes
    ----------
    position : (..., 2, 3) array, ankle projection plus height [m]
    velocity : (..., 2, 3) array [m/s]
    acceleration : (..., 2, 3) array [m/s^2]
    yaw : (..., 2) array [rad]
    contact : (..., 2) bool array, foot on the ground
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: np.ndarray
    contact: np.ndarray


@dataclass(frozen=True)
class GaitSample:
    """Everything a controller needs from the plan at one time ``t``.

    Attributes
    ----------
    t : float [s]
    phase : Phase
    zmp_reference : (2,) array [m]
    zmp_bounds : (4,) array, ``[x_min, x_max, y_min, y_max]`` [m]
    support_polygon : (m, 2) array, convex hull of the soles in contact, CCW [m]
    feet : FeetState, without leading time axis
    next_footstep : int or None, index of the next footstep to touch down (the current
        swing target in single support), None after the last touch-down
    time_to_touchdown : float or None, time left until that touch-down [s]
    """

    t: float
    phase: Phase
    zmp_reference: np.ndarray
    zmp_bounds: np.ndarray
    support_polygon: np.ndarray
    feet: FeetState
    next_footstep: int | None
    time_to_touchdown: float | None


def _ro(arr: np.ndarray, dtype: type = float) -> np.ndarray:
    out: np.ndarray = np.array(arr, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class GaitTrajectory:
    """A gait plan sampled at ``t_k = k Ts``, k = 0 .. K-1 (read-only arrays).

    Attributes
    ----------
    Ts : float, sampling period [s]
    t : (K,) array [s]
    zmp_reference : (K, 2) array [m]
    zmp_bounds : (K, 4) array, ``[x_min, x_max, y_min, y_max]`` [m]
    double_support : (K,) bool array
    phase_index : (K,) int array
    feet : FeetState with a leading (K,) axis
    """

    Ts: float
    t: np.ndarray
    zmp_reference: np.ndarray
    zmp_bounds: np.ndarray
    double_support: np.ndarray
    phase_index: np.ndarray
    feet: FeetState

    @property
    def n_samples(self) -> int:
        """K."""
        return int(self.t.shape[0])

    def _window(self, arr: np.ndarray, k: int, N2: int) -> np.ndarray:
        k = _v.integer_at_least("k", k, 0)
        N2 = _v.integer_at_least("N2", N2, 1)
        idx = np.minimum(np.arange(k + 1, k + N2 + 1), self.n_samples - 1)
        return arr[idx]

    def zmp_window(self, k: int, N2: int) -> np.ndarray:
        """ZMP reference over the preview window, samples ``k+1 .. k+N2``.

        Parameters
        ----------
        k : int, current sample (>= 0)
        N2 : int, window length (prediction horizon) [samples], >= 1

        Returns
        -------
        (N2, 2) array [m], padded with the last sample past the end.
        """
        return self._window(self.zmp_reference, k, N2)

    def bounds_window(self, k: int, N2: int) -> np.ndarray:
        """ZMP bounds ``[x_min, x_max, y_min, y_max]`` over samples ``k+1 .. k+N2``, (N2, 4) [m]."""
        return self._window(self.zmp_bounds, k, N2)

    def reference(self) -> ZmpReference:
        """The ZMP reference and bounds as a :class:`ZmpReference`."""
        return ZmpReference(self.Ts, self.zmp_reference, self.zmp_bounds)


@dataclass(frozen=True)
class ZmpReference:
    """A sampled ZMP reference with its per-axis support bounds (read-only arrays).

    What the walking generator, the closed loop and the metrics need from a plan; build it
    from your own arrays, or get it from :meth:`GaitPlan.reference` /
    :meth:`GaitTrajectory.reference`. Sample ``k`` is at ``t = k Ts``.

    Parameters
    ----------
    Ts : float, sampling period [s], > 0
    zmp_reference : (K, 2) array, ``(p_x, p_y)`` per sample [m], K >= 1
    zmp_bounds : (K, 4) array, ``[x_min, x_max, y_min, y_max]`` per sample [m], with
        ``min <= max``
    """

    Ts: float
    zmp_reference: np.ndarray
    zmp_bounds: np.ndarray

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "Ts", _v.positive("Ts", self.Ts, " s"))
        ref = _v.finite_array("zmp_reference", self.zmp_reference, shape=(None, 2))
        if ref.shape[0] < 1:
            raise ProblemDefinitionError("zmp_reference must have at least one sample (got 0)")
        K = ref.shape[0]
        bnd = _v.finite_array("zmp_bounds", self.zmp_bounds, shape=(K, 4))
        bad = np.flatnonzero((bnd[:, 0] > bnd[:, 1]) | (bnd[:, 2] > bnd[:, 3]))
        if bad.size:
            raise ProblemDefinitionError(
                f"zmp_bounds must have x_min <= x_max and y_min <= y_max (got {bnd[bad[0]]} "
                f"at sample {int(bad[0])})"
            )
        set_(self, "zmp_reference", _ro(ref))
        set_(self, "zmp_bounds", _ro(bnd))

    @property
    def n_samples(self) -> int:
        """K."""
        return int(self.zmp_reference.shape[0])

    @property
    def t(self) -> np.ndarray:
        """(K,) sample times ``k Ts`` [s]."""
        return _ro(np.arange(self.n_samples) * self.Ts)

    def windows(self, k: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """The generator's windows at sample ``k``: reference ``p_ref(k) .. p_ref(k +
        horizon)`` (horizon + 1, 2) and the bounds at the same samples (horizon + 1, 4) [m],
        held at the last sample past the end (``gen.jerk(X, *ref.windows(k, gen.horizon))``)."""
        k = _v.integer_at_least("k", k, 0)
        horizon = _v.integer_at_least("horizon", horizon, 0)
        idx = np.minimum(np.arange(k, k + horizon + 1), self.n_samples - 1)
        return self.zmp_reference[idx], self.zmp_bounds[idx]


@functools.lru_cache(maxsize=4096)
def _cached_box(hull_mode: bool, x: float, y: float, yaw: float, sole: SoleGeometry) -> np.ndarray:
    """The (read-only) bounding box (hull mode) or inner box of a sole pose; re-plans move
    one footstep at a time, so the boxes of the others are reused."""
    box = (sole_box if hull_mode else sole_inner_box)(x, y, yaw, sole)
    box.setflags(write=False)
    return box


def _box_hull(boxes: Sequence[np.ndarray]) -> np.ndarray:
    b = np.array(boxes)
    return np.array([b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max()])


@dataclass(frozen=True)
class GaitPlan:
    """An immutable footstep plan with its timing: ZMP reference, supports and swing feet.

    Parameters
    ----------
    footsteps : sequence of Footstep, at least 3; ``footsteps[0]``, ``footsteps[1]`` are the
        initial feet (opposite sides), ``footsteps[0]`` swings first, sides alternate
    timing : GaitTiming
    sole : SoleGeometry
    swing_height : float, swing-foot apex height [m], >= 0
    zmp_offset : (float, float), ZMP reference point in the foot frame [m] ((0, 0): the
        ankle projection, the paper's ``x_foot``)
    zmp_transition : ``"linear"`` (default) or ``"smooth"``, ZMP motion in double support
    bounds_mode : ``"interpolated"`` (default) or ``"hull"``, see the module docstring
    swing_durations : tuple of float, the single-support duration of each step (one per
        step, ``n_steps`` values) [s]; empty (default): ``timing.single_support`` for all.
        Set by the timing adaptation (:meth:`with_swing_duration`)
    double_support_durations : tuple of float, the duration of the double support before
        each step's swing (one per step, ``n_steps`` values; the first is the initial
        double support ``start``) [s]; empty (default): the timing's. Set by the
        double-support timing of the step adaptation (:meth:`with_double_support_duration`)

    Notes
    -----
    All time functions accept scalars or arrays and clamp ``t`` to ``[0, duration]``.
    """

    footsteps: tuple[Footstep, ...]
    timing: GaitTiming = GaitTiming()
    sole: SoleGeometry = SoleGeometry()
    swing_height: float = 0.04
    zmp_offset: tuple[float, float] = (0.0, 0.0)
    zmp_transition: str = "linear"
    bounds_mode: str = "interpolated"
    swing_durations: tuple[float, ...] = ()
    double_support_durations: tuple[float, ...] = ()
    _phases: tuple[Phase, ...] = field(init=False, repr=False, compare=False)
    _t_start: np.ndarray = field(init=False, repr=False, compare=False)
    _t_end: np.ndarray = field(init=False, repr=False, compare=False)
    _t_blend: np.ndarray = field(init=False, repr=False, compare=False)
    _zmp0: np.ndarray = field(init=False, repr=False, compare=False)
    _zmp1: np.ndarray = field(init=False, repr=False, compare=False)
    _b0: np.ndarray = field(init=False, repr=False, compare=False)
    _b1: np.ndarray = field(init=False, repr=False, compare=False)
    _rest: np.ndarray = field(init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        set_ = object.__setattr__
        steps = tuple(self.footsteps)
        if len(steps) < 3:
            raise ProblemDefinitionError(
                "footsteps must hold the two initial feet and at least 1 step "
                f"(got {len(steps)} footsteps)"
            )
        for i, f in enumerate(steps):
            if not isinstance(f, Footstep):
                raise ProblemDefinitionError(
                    f"footsteps[{i}] must be a Footstep (got {type(f).__name__})"
                )
        for i in range(1, len(steps)):
            if steps[i].side == steps[i - 1].side:
                raise ProblemDefinitionError(
                    "footstep sides must alternate (got "
                    f"footsteps[{i - 1}].side = footsteps[{i}].side = {steps[i].side.value!r})"
                )
        set_(self, "footsteps", steps)
        if not isinstance(self.timing, GaitTiming):
            raise ProblemDefinitionError(
                f"timing must be a GaitTiming (got {type(self.timing).__name__})"
            )
        if not isinstance(self.sole, SoleGeometry):
            raise ProblemDefinitionError(
                f"sole must be a SoleGeometry (got {type(self.sole).__name__})"
            )
        set_(self, "swing_height", _v.non_negative("swing_height", self.swing_height, " m"))
        off = _v.finite_array("zmp_offset", self.zmp_offset, shape=(2,))
        set_(self, "zmp_offset", (float(off[0]), float(off[1])))
        if self.zmp_transition not in ("linear", "smooth"):
            raise ProblemDefinitionError(
                f"zmp_transition must be 'linear' or 'smooth' (got {self.zmp_transition!r})"
            )
        if self.bounds_mode not in ("interpolated", "hull"):
            raise ProblemDefinitionError(
                f"bounds_mode must be 'interpolated' or 'hull' (got {self.bounds_mode!r})"
            )
        self._check_swing_durations()
        self._build_phases()

    def _check_swing_durations(self) -> None:
        for name in ("swing_durations", "double_support_durations"):
            durs = tuple(float(d) for d in getattr(self, name))
            if durs and len(durs) != len(self.footsteps) - 2:
                raise ProblemDefinitionError(
                    f"{name} must give one duration per step ({len(self.footsteps) - 2}) "
                    f"or none (got {len(durs)})"
                )
            for i, d in enumerate(durs):
                _v.positive(f"{name}[{i}]", d, " s")
            object.__setattr__(self, name, durs)

    def _zmp_point(self, i: int) -> np.ndarray:
        f = self.footsteps[i]
        c, s = math.cos(f.yaw), math.sin(f.yaw)
        ox, oy = self.zmp_offset
        return np.array([f.x + c * ox - s * oy, f.y + s * ox + c * oy])

    def _raw_phases(self) -> list[tuple]:
        """``(label, kind, duration, contacts, swing, z0, z1, b0, b1)`` of every phase."""
        tm = self.timing
        steps = self.footsteps
        M = len(steps) - 1
        zp = [self._zmp_point(i) for i in range(len(steps))]
        hull_mode = self.bounds_mode == "hull"
        # a turned sole: its bounding box in "hull" mode (necessary), the largest box inside
        # it in "interpolated" mode (sufficient); both are the sole itself for yaw = 0
        box = [_cached_box(hull_mode, f.x, f.y, f.yaw, self.sole) for f in steps]
        durs, dsd = self.swing_durations, self.double_support_durations
        raw: list[tuple] = []

        def double(label: str, dur: float, a: int, b: int, z0, z1, b_from, b_to) -> None:
            if hull_mode:
                b_from = b_to = _box_hull([box[a], box[b]])
            raw.append((label, SupportKind.DOUBLE, dur, (a, b), None, z0, z1, b_from, b_to))

        c0, avg01 = 0.5 * (zp[0] + zp[1]), 0.5 * (box[0] + box[1])
        if tm.hold_start > 0.0:
            double("start_hold", tm.hold_start, 0, 1, c0, c0, avg01, avg01)
        double("start", dsd[0] if dsd else tm.start, 0, 1, c0, zp[1], avg01, box[1])
        for j in range(2, M + 1):
            zs, bs = zp[j - 1], box[j - 1]
            raw.append(
                ("single", SupportKind.SINGLE, durs[j - 2] if durs else tm.single_support)
                + ((j - 1,), (j - 2, j), zs, zs)
                + (bs, bs)
            )
            if j < M:
                dur = dsd[j - 1] if dsd else tm.double_support
                double("double", dur, j - 1, j, zp[j - 1], zp[j], bs, box[j])
        cM, avgM = 0.5 * (zp[M - 1] + zp[M]), 0.5 * (box[M - 1] + box[M])
        double("stop", tm.stop, M - 1, M, zp[M - 1], cM, box[M - 1], avgM)
        if tm.hold_end > 0.0:
            double("end_hold", tm.hold_end, M - 1, M, cM, cM, avgM, avgM)
        return raw

    def _build_phases(self) -> None:
        steps = self.footsteps
        raw = self._raw_phases()
        phases = []
        t = 0.0
        t_start, t_end = [], []
        # resting footstep of each foot (left, right) during each phase; the swinging foot
        # keeps its lift-off footstep
        rest = []
        current = {steps[0].side: 0, steps[1].side: 1}
        for p, (label, kind, dur, contacts, swing, z0, z1, b0, b1) in enumerate(raw):
            phases.append(
                Phase(
                    index=p,
                    label=label,
                    kind=kind,
                    t_start=t,
                    t_end=t + dur,
                    contacts=contacts,
                    swing=swing,
                    zmp_start=tuple(np.asarray(z0, dtype=float).tolist()),
                    zmp_end=tuple(np.asarray(z1, dtype=float).tolist()),
                    bounds_start=tuple(np.asarray(b0, dtype=float).tolist()),
                    bounds_end=tuple(np.asarray(b1, dtype=float).tolist()),
                )
            )
            rest.append((current[Side.LEFT], current[Side.RIGHT]))
            if swing is not None:
                current[steps[swing[1]].side] = swing[1]
            t_start.append(t)
            t += dur
            t_end.append(t)
        set_ = object.__setattr__
        set_(self, "_phases", tuple(phases))
        set_(self, "_t_start", np.array(t_start))
        set_(self, "_t_end", np.array(t_end))
        # a lengthened double support moves the ZMP and the bounds forward in its first
        # nominal double-support duration and sideways in its last one (world axes weighted
        # by the heading of the foot it moves to): the sideways ZMP stays on the foot that
        # lifts off next while the lift-off waits
        ds = self.timing.double_support
        blend = []
        for ph in phases:
            t0, t1 = ph.t_start, ph.t_end
            if ph.label == "double" and ph.duration > ds + 1e-9:
                c2 = math.cos(steps[ph.contacts[1]].yaw) ** 2
                blend.append((t0, t0 + ds, t1 - ds, t1, c2))
            else:
                blend.append((t0, t1, t0, t1, 1.0))
        set_(self, "_t_blend", np.array(blend))
        set_(self, "_zmp0", np.array([ph.zmp_start for ph in phases]))
        set_(self, "_zmp1", np.array([ph.zmp_end for ph in phases]))
        set_(self, "_b0", np.array([ph.bounds_start for ph in phases]))
        set_(self, "_b1", np.array([ph.bounds_end for ph in phases]))
        set_(self, "_rest", np.array(rest, dtype=int))

    # ------------------------------------------------------------------ structure
    @property
    def phases(self) -> tuple[Phase, ...]:
        """All phases in time order."""
        return self._phases

    @property
    def duration(self) -> float:
        """End time of the plan [s]."""
        return float(self._t_end[-1])

    @property
    def n_steps(self) -> int:
        """Number of swing phases (steps), ``len(footsteps) - 2``."""
        return len(self.footsteps) - 2

    @property
    def footstep_array(self) -> np.ndarray:
        """``(len(footsteps), 3)`` read-only array of ``(x, y, yaw)`` [m, m, rad]."""
        return _ro(np.array([f.pose for f in self.footsteps]))

    def phase_instant(self, j: int, which: str, share: float) -> float:
        """The instant [s] at ``share`` (in [0, 1]) of the single support of the swing to
        footstep ``j`` (``which = "single"``) or of the double support before it
        (``"double"``)."""
        if which not in ("single", "double"):
            raise ProblemDefinitionError(f"which must be 'single' or 'double' (got {which!r})")
        single = self.swing_phase(j)
        ph = single if which == "single" else self._phases[single.index - 1]
        return float(ph.t_start + float(share) * ph.duration)

    def swing_phase(self, j: int) -> Phase:
        """The single-support phase in which footstep ``j`` (>= 2) is reached."""
        j = _v.integer_at_least("footstep index", j, 2)
        for ph in self._phases:
            if ph.swing is not None and ph.swing[1] == j:
                return ph
        raise ProblemDefinitionError(
            f"footstep index must be in 2 .. {len(self.footsteps) - 1} (got {j})"
        )

    # ------------------------------------------------------------------ evaluation
    def _clamp(self, t: np.ndarray | float) -> np.ndarray:
        tt = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(tt)):
            raise ProblemDefinitionError("t must be finite (got a NaN or infinite time)")
        return np.clip(tt, 0.0, self.duration)

    def phase_index(self, t: np.ndarray | float) -> np.ndarray:
        """Index of the phase containing ``t`` (``t_start <= t < t_end``; the last phase
        also holds ``t = duration``)."""
        tt = self._clamp(t)
        idx = np.searchsorted(self._t_end, tt + _EPS_T, side="right")
        return np.minimum(idx, len(self._phases) - 1)

    def _blend(self, t: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """The blend weights from the start to the end values of the phase: ``t.shape +
        (1,)``, or ``t.shape + (2,)`` per world axis with a lengthened double support."""
        if not self.double_support_durations:
            t0, t1 = self._t_start[idx], self._t_end[idx]
            s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
            return (quintic_blend(s)[0] if self.zmp_transition == "smooth" else s)[..., None]
        b = self._t_blend[idx]
        f = np.clip((t - b[..., 0]) / (b[..., 1] - b[..., 0]), 0.0, 1.0)
        lat = np.clip((t - b[..., 2]) / (b[..., 3] - b[..., 2]), 0.0, 1.0)
        if self.zmp_transition == "smooth":
            f, lat = quintic_blend(f)[0], quintic_blend(lat)[0]
        c2 = b[..., 4]
        return np.stack([c2 * f + (1.0 - c2) * lat, (1.0 - c2) * f + c2 * lat], axis=-1)

    def _bounds_blend(self, s: np.ndarray) -> np.ndarray:
        """The weights of :meth:`_blend` for ``(x_min, x_max, y_min, y_max)``."""
        return s if s.shape[-1] == 1 else s[..., [0, 0, 1, 1]]

    def zmp_reference(self, t: np.ndarray | float) -> np.ndarray:
        """ZMP reference ``(p_x, p_y)`` at ``t``: shape ``t.shape + (2,)`` [m]."""
        tt = self._clamp(t)
        idx = self.phase_index(tt)
        s = self._blend(tt, idx)
        return self._zmp0[idx] + s * (self._zmp1[idx] - self._zmp0[idx])

    def zmp_windows(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(zmp_reference, zmp_bounds, phase_index)`` at the times ``t`` in one pass (the
        phase look-up and the blend shared)."""
        tt = self._clamp(t)
        idx = self.phase_index(tt)
        s = self._blend(tt, idx)
        ref = self._zmp0[idx] + s * (self._zmp1[idx] - self._zmp0[idx])
        sb = self._bounds_blend(s)
        return ref, self._b0[idx] + sb * (self._b1[idx] - self._b0[idx]), idx

    def zmp_bounds(self, t: np.ndarray | float) -> np.ndarray:
        """Per-axis ZMP bounds ``[x_min, x_max, y_min, y_max]`` at ``t``: ``t.shape + (4,)`` [m]."""
        tt = self._clamp(t)
        idx = self.phase_index(tt)
        s = self._bounds_blend(self._blend(tt, idx))
        return self._b0[idx] + s * (self._b1[idx] - self._b0[idx])

    def double_support(self, t: np.ndarray | float) -> np.ndarray:
        """True where both feet are on the ground."""
        idx = self.phase_index(t)
        kinds = np.array([ph.kind is SupportKind.DOUBLE for ph in self._phases])
        return kinds[idx]

    def support_polygon(self, t: float) -> np.ndarray:
        """Support polygon at a scalar time ``t``: convex hull of the soles in contact,
        (m, 2) counter-clockwise [m]."""
        ph = self._phases[int(self.phase_index(float(t)))]
        pts = np.vstack([sole_corners(*self.footsteps[i].pose, self.sole) for i in ph.contacts])
        return _ro(convex_hull(pts))

    def support_violation(self, t: np.ndarray, zmp: np.ndarray) -> np.ndarray:
        """How far ZMP points lie outside the support polygon at their times [m].

        Parameters
        ----------
        t : (n,) array of times [s]
        zmp : (n, 2) array of ZMP positions [m]

        Returns
        -------
        (n,) array: positive outside (distance beyond the nearest edge line), negative
        inside (minus the margin to the nearest edge); see
        :func:`~robust_mpc.walking.support.polygon_violation`.
        """
        tt = np.atleast_1d(self._clamp(t))
        z = np.asarray(zmp, dtype=float).reshape(-1, 2)
        if len(z) != len(tt):
            raise ProblemDefinitionError(
                f"zmp must have shape ({len(tt)}, 2) (got {np.shape(zmp)})"
            )
        idx = self.phase_index(tt)
        out = np.empty(len(tt))
        cache: dict[int, np.ndarray] = {}
        for p in np.unique(idx):
            ph = self._phases[int(p)]
            if p not in cache:
                pts = np.vstack(
                    [sole_corners(*self.footsteps[i].pose, self.sole) for i in ph.contacts]
                )
                cache[int(p)] = convex_hull(pts)
            m = idx == p
            out[m] = polygon_violation(cache[int(p)], z[m])
        return out

    def feet(self, t: np.ndarray | float) -> FeetState:
        """Both feet (left, right) at ``t``: position, velocity, acceleration, yaw, contact."""
        tt = self._clamp(t)
        idx = self.phase_index(tt)
        fs = self.footstep_array
        rest = self._rest[idx]  # (..., 2)
        pos = np.zeros(tt.shape + (2, 3))
        pos[..., :2] = fs[rest, :2]
        yaw = fs[rest, 2].copy()
        vel = np.zeros_like(pos)
        acc = np.zeros_like(pos)
        contact = np.ones(tt.shape + (2,), dtype=bool)
        for p in np.unique(idx):
            ph = self._phases[int(p)]
            if ph.swing is None:
                continue
            mask = idx == ph.index
            a, b = ph.swing
            col = self.footsteps[b].side.index
            sw = swing_foot_trajectory(
                tt[mask],
                self.footsteps[a].pose,
                self.footsteps[b].pose,
                t_lift=ph.t_start,
                duration=ph.duration,
                height=self.swing_height,
            )
            pos[mask, col] = sw.position
            vel[mask, col] = sw.velocity
            acc[mask, col] = sw.acceleration
            yaw[mask, col] = sw.yaw
            contact[mask, col] = False
        return FeetState(
            position=_ro(pos),
            velocity=_ro(vel),
            acceleration=_ro(acc),
            yaw=_ro(yaw),
            contact=_ro(contact, bool),
        )

    def next_touchdown(self, t: float) -> tuple[int, float] | None:
        """Next footstep to touch down after ``t`` and its touch-down time.

        In single support this is the current swing target; in double support (or
        before the first step) the target of the next swing. ``None`` after the last
        touch-down.

        Returns
        -------
        (footstep index, touch-down time [s]) or None
        """
        tt = float(self._clamp(float(t)))
        for ph in self._phases[int(self.phase_index(tt)) :]:
            if ph.swing is not None:
                return ph.swing[1], ph.t_end
        return None

    def evaluate(self, t: float) -> GaitSample:
        """Everything at one time ``t`` [s] (clamped to ``[0, duration]``)."""
        tt = float(self._clamp(float(t)))
        ph = self._phases[int(self.phase_index(tt))]
        nxt = self.next_touchdown(tt)
        return GaitSample(
            t=tt,
            phase=ph,
            zmp_reference=_ro(self.zmp_reference(tt)),
            zmp_bounds=_ro(self.zmp_bounds(tt)),
            support_polygon=self.support_polygon(tt),
            feet=self.feet(tt),
            next_footstep=None if nxt is None else nxt[0],
            time_to_touchdown=None if nxt is None else nxt[1] - tt,
        )

    def sample(self, Ts: float) -> GaitTrajectory:
        """Sample the plan at ``t_k = k Ts`` for ``k = 0 .. floor(duration / Ts)``.

        Parameters
        ----------
        Ts : float, sampling period [s], > 0
        """
        Ts = _v.positive("Ts", Ts, " s")
        K = int(math.floor(self.duration / Ts + 1e-9)) + 1
        t = np.arange(K) * Ts
        return GaitTrajectory(
            Ts=Ts,
            t=_ro(t),
            zmp_reference=_ro(self.zmp_reference(t)),
            zmp_bounds=_ro(self.zmp_bounds(t)),
            double_support=_ro(self.double_support(t), bool),
            phase_index=_ro(self.phase_index(t), int),
            feet=self.feet(t),
        )

    def reference(self, Ts: float) -> ZmpReference:
        """The ZMP reference and bounds sampled at ``t_k = k Ts`` (as :meth:`sample`)."""
        Ts = _v.positive("Ts", Ts, " s")
        K = int(math.floor(self.duration / Ts + 1e-9)) + 1
        t = np.arange(K) * Ts
        return ZmpReference(Ts, self.zmp_reference(t), self.zmp_bounds(t))

    @classmethod
    def from_footsteps(
        cls,
        poses: Sequence[Sequence[float]],
        *,
        first_swing: Side | str = Side.RIGHT,
        timing: GaitTiming | None = None,
        sole: SoleGeometry | None = None,
        **options: object,
    ) -> GaitPlan:
        """A plan on your own footstep list.

        Parameters
        ----------
        poses : sequence of ``(x, y, yaw)`` [m, m, rad], at least 3: the two initial feet
            (``poses[0]`` swings first), then every footstep in walking order (sides
            alternate)
        first_swing : ``"left"`` or ``"right"``, the side of ``poses[0]``
        timing : GaitTiming or None (default timing)
        sole : SoleGeometry or None (default sole)
        **options : the other :class:`GaitPlan` fields (``swing_height``, ``zmp_offset``,
            ``zmp_transition``, ``bounds_mode``)

        Returns
        -------
        GaitPlan
        """
        arr = _v.finite_array("poses", poses, shape=(None, 3))
        if arr.shape[0] < 3:
            raise ProblemDefinitionError(
                f"poses must hold the two initial feet and at least 1 step (got {arr.shape[0]})"
            )
        try:
            side = Side(first_swing)
        except ValueError:
            raise ProblemDefinitionError(
                f"first_swing must be 'left' or 'right' (got {first_swing!r})"
            ) from None
        steps = []
        for x, y, yaw in arr:
            steps.append(Footstep(float(x), float(y), float(yaw), side))
            side = side.other
        return cls(
            tuple(steps),
            timing=timing or GaitTiming(),
            sole=sole or SoleGeometry(),
            **options,  # type: ignore[arg-type]
        )

    def _window_times(self, k: int, N2: int, Ts: float) -> np.ndarray:
        k = _v.integer_at_least("k", k, 0)
        N2 = _v.integer_at_least("N2", N2, 1)
        Ts = _v.positive("Ts", Ts, " s")
        return np.arange(k + 1, k + N2 + 1) * Ts

    def zmp_window(self, k: int, N2: int, *, Ts: float) -> np.ndarray:
        """ZMP reference at samples ``k+1 .. k+N2`` (``t = j Ts``), (N2, 2) [m], held at the
        final value past the end of the plan."""
        return self.zmp_reference(self._window_times(k, N2, Ts))

    def bounds_window(self, k: int, N2: int, *, Ts: float) -> np.ndarray:
        """ZMP bounds at samples ``k+1 .. k+N2``, (N2, 4) ``[x_min, x_max, y_min, y_max]`` [m]."""
        return self.zmp_bounds(self._window_times(k, N2, Ts))

    # ------------------------------------------------------------------ re-planning
    def with_footstep(
        self,
        index: int,
        *,
        x: float | None = None,
        y: float | None = None,
        yaw: float | None = None,
        shift_following: bool = False,
    ) -> GaitPlan:
        """A new plan with footstep ``index`` moved; timing and everything else unchanged.

        Parameters
        ----------
        index : int, footstep to move, ``0 <= index < len(footsteps)``
        x, y, yaw : float or None, new values (None keeps the current one) [m, m, rad]
        shift_following : bool, also translate every later footstep by the same
            ``(dx, dy)`` (keeps the later step lengths; yaw of later footsteps unchanged)

        Returns
        -------
        GaitPlan
        """
        n = len(self.footsteps)
        if (
            isinstance(index, bool)
            or not isinstance(index, (int, np.integer))
            or not 0 <= index < n
        ):
            raise ProblemDefinitionError(
                f"index must be an integer in 0 .. {n - 1} (got {index!r})"
            )
        old = self.footsteps[index]
        nx = old.x if x is None else _v.finite("x", x)
        ny = old.y if y is None else _v.finite("y", y)
        nyaw = old.yaw if yaw is None else _v.finite("yaw", yaw)
        dx, dy = nx - old.x, ny - old.y
        steps = list(self.footsteps)
        steps[index] = dataclasses.replace(old, x=nx, y=ny, yaw=nyaw)
        if shift_following:
            for j in range(index + 1, n):
                steps[j] = dataclasses.replace(steps[j], x=steps[j].x + dx, y=steps[j].y + dy)
        return self._derived(footsteps=tuple(steps))

    def _derived(self, **changes) -> GaitPlan:
        """A copy with ``footsteps`` (valid Footsteps of the same sides) or
        ``swing_durations`` (validated by the caller) replaced, without re-validating the
        rest: the re-plans of a walk build one plan per tick."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        for k, v in changes.items():
            object.__setattr__(new, k, v)
        new._build_phases()
        return new

    def with_poses(self, poses: Mapping[int, Sequence[float]]) -> GaitPlan:
        """A new plan with the footsteps ``index -> (x, y, yaw)`` [m, m, rad] of ``poses``
        moved (sides and timing unchanged)."""
        steps = list(self.footsteps)
        for i, pose in poses.items():
            if not 0 <= int(i) < len(steps):
                raise ProblemDefinitionError(
                    f"footstep index must be in 0 .. {len(steps) - 1} (got {i!r})"
                )
            x, y, yaw = (_v.finite("footstep pose", float(v)) for v in pose)
            steps[int(i)] = dataclasses.replace(steps[int(i)], x=x, y=y, yaw=yaw)
        return self._derived(footsteps=tuple(steps))

    def swing_duration(self, j: int) -> float:
        """Single-support duration of the swing that reaches footstep ``j`` (>= 2) [s]."""
        return self.swing_durations[j - 2] if self.swing_durations else self.timing.single_support

    def with_swing_duration(self, j: int, duration: float) -> GaitPlan:
        """A new plan in which the swing reaching footstep ``j`` (>= 2) lasts ``duration``
        [s] (> 0); the later phases move with its end (the timing adaptation)."""
        n = len(self.footsteps) - 2
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 2 <= j <= n + 1:
            raise ProblemDefinitionError(
                f"footstep index must be an integer in 2 .. {n + 1} (got {j!r})"
            )
        d = _v.positive("swing duration", duration, " s")
        durs = list(self.swing_durations or (self.timing.single_support,) * n)
        durs[j - 2] = d
        return self._derived(swing_durations=tuple(durs))

    def double_support_duration(self, j: int) -> float:
        """Duration of the double support before the swing that reaches footstep ``j``
        (>= 2; for 2 the initial double support) [s]."""
        if self.double_support_durations:
            return self.double_support_durations[j - 2]
        return self.timing.start if j == 2 else self.timing.double_support

    def with_double_support_duration(self, j: int, duration: float) -> GaitPlan:
        """A new plan in which the double support before the swing that reaches footstep
        ``j`` (>= 2) lasts ``duration`` [s] (> 0); the later phases move with its end (the
        double-support timing: the lift-off waits). A double support longer than the
        timing's holds the ZMP reference and bounds on the foot it starts on and moves them
        in its last ``timing.double_support``."""
        n = len(self.footsteps) - 2
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 2 <= j <= n + 1:
            raise ProblemDefinitionError(
                f"footstep index must be an integer in 2 .. {n + 1} (got {j!r})"
            )
        d = _v.positive("double-support duration", duration, " s")
        tm = self.timing
        durs = list(self.double_support_durations or (tm.start,) + (tm.double_support,) * (n - 1))
        durs[j - 2] = d
        return self._derived(double_support_durations=tuple(durs))


def footstep_sequence(
    n_steps: int,
    *,
    step_length: float = 0.25,
    step_width: float = 0.15,
    yaw_per_step: float | Sequence[float] = 0.0,
    first_swing: Side | str = Side.RIGHT,
    close_feet: bool = True,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[Footstep, ...]:
    """Footsteps of a walk: the initial stance, ``n_steps`` advancing steps, a closing step.

    The walking path starts at ``start = (x, y, heading)``; the two initial feet stand
    ``step_width / 2`` on either side of it. Step ``j = 1 .. n_steps`` turns the heading by
    ``yaw_per_step[j-1]`` and advances the path point by ``step_length`` along the new
    heading; the foot lands ``step_width / 2`` to its side of that point. With
    ``close_feet`` a last step brings the trailing foot beside the leading one (feet
    parallel, the final stance).

    Parameters
    ----------
    n_steps : int, number of advancing steps, >= 1
    step_length : float, advance of the path between successive footsteps [m]
        (paper: 0.25; negative walks backwards)
    step_width : float, lateral distance between the two feet [m], > 0
    yaw_per_step : float or sequence of n_steps floats, heading change per step [rad]
    first_swing : Side, the foot that makes the first step
    close_feet : bool, add the closing step
    start : (x, y, heading) of the initial path point [m, m, rad]

    Returns
    -------
    tuple of Footstep, ``n_steps + 2`` (or ``+ 3`` with ``close_feet``) long
    """
    n_steps = _v.integer_at_least("n_steps", n_steps, 1)
    L = _v.finite("step_length", step_length)
    w = _v.positive("step_width", step_width, " m")
    if np.ndim(yaw_per_step) == 0:
        yaws = np.full(n_steps, _v.finite("yaw_per_step", yaw_per_step))
    else:
        yaws = _v.finite_array("yaw_per_step", yaw_per_step, shape=(n_steps,))
    try:
        side = Side(first_swing)
    except ValueError:
        raise ProblemDefinitionError(
            f"first_swing must be 'left' or 'right' (got {first_swing!r})"
        ) from None
    sx, sy, heading = (float(v) for v in _v.finite_array("start", start, shape=(3,)))

    def place(cx: float, cy: float, th: float, s: Side) -> Footstep:
        return Footstep(
            x=cx - math.sin(th) * s.sign * w / 2,
            y=cy + math.cos(th) * s.sign * w / 2,
            yaw=th,
            side=s,
        )

    steps = [place(sx, sy, heading, side), place(sx, sy, heading, side.other)]
    cx, cy, th = sx, sy, heading
    s = side
    for j in range(n_steps):
        th = th + float(yaws[j])
        cx, cy = cx + L * math.cos(th), cy + L * math.sin(th)
        steps.append(place(cx, cy, th, s))
        s = s.other
    if close_feet:
        steps.append(place(cx, cy, th, s))
    return tuple(steps)


def walking_plan(
    n_steps: int,
    *,
    step_length: float = 0.25,
    step_width: float = 0.15,
    yaw_per_step: float | Sequence[float] = 0.0,
    first_swing: Side | str = Side.RIGHT,
    close_feet: bool = True,
    timing: GaitTiming | None = None,
    sole: SoleGeometry | None = None,
    swing_height: float = 0.04,
    zmp_offset: tuple[float, float] = (0.0, 0.0),
    zmp_transition: str = "linear",
    bounds_mode: str = "interpolated",
) -> GaitPlan:
    """A :class:`GaitPlan` on :func:`footstep_sequence` (see both for the parameters).

    Examples
    --------
    The paper's gait, 10 steps of 0.25 m with a 0.6 s cycle, sampled at 5 ms:

    >>> plan = walking_plan(10, step_length=0.25, timing=GaitTiming(step_cycle=0.6))
    >>> traj = plan.sample(0.005)
    >>> traj.zmp_window(0, 400).shape
    (400, 2)
    """
    steps = footstep_sequence(
        n_steps,
        step_length=step_length,
        step_width=step_width,
        yaw_per_step=yaw_per_step,
        first_swing=first_swing,
        close_feet=close_feet,
    )
    return GaitPlan(
        steps,
        timing=timing or GaitTiming(),
        sole=sole or SoleGeometry(),
        swing_height=swing_height,
        zmp_offset=zmp_offset,
        zmp_transition=zmp_transition,
        bounds_mode=bounds_mode,
    )
