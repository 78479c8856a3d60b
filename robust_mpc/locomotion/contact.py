"""Contact detection from the feet's force/torque sensors: touch-down and lift-off events.

:class:`ContactDetector` keeps a contact state per foot from the measured normal force
``f_n`` (the vertical component of the F/T force in the world), with hysteresis and a
debounce: a foot in the air touches down when ``f_n > touchdown`` for ``touchdown_ticks``
consecutive ticks; a foot in contact lifts off when ``f_n < liftoff`` for ``liftoff_ticks``
consecutive ticks (``liftoff < touchdown``). The thresholds are shares of the robot's
weight, so that one setting serves robots of any mass; the default touch-down threshold
(15 % of the weight) lies above the brief scuffs of a swing foot leaving the floor, and the
lift-off threshold (5 %) above the sensor noise. Every change is an event ``(t, foot,
kind)`` with ``kind`` ``"touchdown"`` or ``"liftoff"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = ["ContactDetector", "ContactEvent", "true_touchdowns", "touchdown_latencies"]


@dataclass(frozen=True)
class ContactEvent:
    """A detected change of contact.

    Attributes
    ----------
    t : time of the reading that completed the event [s]
    foot : index of the foot (0 left, 1 right)
    kind : ``"touchdown"`` or ``"liftoff"``
    """

    t: float
    foot: int
    kind: str


class ContactDetector:
    """Touch-down and lift-off per foot (see the module docstring).

    Parameters
    ----------
    weight : robot weight ``m g`` [N]
    touchdown, liftoff : thresholds as shares of ``weight`` (``0 < liftoff < touchdown``)
    touchdown_ticks, liftoff_ticks : debounce ticks (>= 1)
    n_feet : number of feet
    """

    def __init__(
        self,
        weight: float,
        *,
        touchdown: float = 0.15,
        liftoff: float = 0.05,
        touchdown_ticks: int = 1,
        liftoff_ticks: int = 2,
        n_feet: int = 2,
    ) -> None:
        w = float(weight)
        if not (math.isfinite(w) and w > 0.0):
            raise ProblemDefinitionError(f"weight must be a positive force [N] (got {weight!r})")
        if not (0.0 < float(liftoff) < float(touchdown) <= 1.0):
            raise ProblemDefinitionError(
                "the contact thresholds must satisfy 0 < liftoff < touchdown <= 1 (shares of "
                f"the weight; got liftoff={liftoff!r}, touchdown={touchdown!r})"
            )
        for name, v in (("touchdown_ticks", touchdown_ticks), ("liftoff_ticks", liftoff_ticks)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ProblemDefinitionError(f"{name} must be an integer >= 1 (got {v!r})")
        self.on = float(touchdown) * w
        self.off = float(liftoff) * w
        self.touchdown_ticks = touchdown_ticks
        self.liftoff_ticks = liftoff_ticks
        self.n_feet = int(n_feet)
        self.contact = np.zeros(self.n_feet, dtype=bool)
        self._count = np.zeros(self.n_feet, dtype=int)
        self.events: list[ContactEvent] = []

    def reset(self, contact: Sequence[bool]) -> None:
        """Start from the contact state ``contact`` (e.g. both feet down), no events."""
        c = np.asarray(contact, dtype=bool).reshape(-1)
        if c.shape != (self.n_feet,):
            raise ProblemDefinitionError(
                f"contact must have {self.n_feet} entries (got shape {np.shape(contact)})"
            )
        self.contact = c.copy()
        self._count[:] = 0
        self.events = []

    def update(self, t: float, normal_forces: np.ndarray) -> list[ContactEvent]:
        """One tick with the measured normal forces (n_feet,) [N]; returns the new events
        (the contact state :attr:`contact` is updated)."""
        f = np.asarray(normal_forces, dtype=float)
        if f.shape != (self.n_feet,) or not math.isfinite(float(f.sum())):
            raise ProblemDefinitionError(
                f"normal_forces must be {self.n_feet} finite forces [N] (got {normal_forces!r})"
            )
        new: list[ContactEvent] = []
        for i, fi in enumerate(f.tolist()):
            if self.contact[i]:
                crossing, need, kind = fi < self.off, self.liftoff_ticks, "liftoff"
            else:
                crossing, need, kind = fi > self.on, self.touchdown_ticks, "touchdown"
            self._count[i] = self._count[i] + 1 if crossing else 0
            if self._count[i] >= need:
                self.contact[i] = not self.contact[i]
                self._count[i] = 0
                new.append(ContactEvent(round(float(t), 9), i, kind))
        self.events.extend(new)
        return new

    @property
    def touchdowns(self) -> list[tuple[float, int]]:
        """``(t, foot)`` of the touch-down events so far."""
        return [(e.t, e.foot) for e in self.events if e.kind == "touchdown"]


def true_touchdowns(
    t: np.ndarray, foot_forces: np.ndarray, *, Ts: float, min_stance: float = 0.025
) -> list[tuple[float, int]]:
    """The physical touch-downs ``(t, foot)`` of ground-truth normal forces (K, n_feet):
    the first tick with a positive force after a tick without, of a contact that lasts at
    least ``min_stance`` [s] (brief scuffs of a swing foot are no touch-downs)."""
    F = np.asarray(foot_forces, dtype=float)
    on = np.nan_to_num(F) > 0.0
    need = max(1, int(round(min_stance / Ts)))
    out = []
    for i in range(F.shape[1]):
        for k in range(1, F.shape[0]):
            if on[k, i] and not on[k - 1, i] and np.all(on[k : k + need, i]):
                out.append((float(t[k]), i))
    return sorted(out)


def touchdown_latencies(
    true: Sequence[tuple[float, int]],
    detected: Sequence[tuple[float, int]],
    *,
    window: float = 0.1,
) -> list[float]:
    """For each physical touch-down, the time to the first detected touch-down of the same
    foot at or after it within ``window`` [s] (NaN when none) [s]."""
    out = []
    for t0, foot in true:
        later = [t for t, f in detected if f == foot and t0 - 1e-9 <= t <= t0 + window]
        out.append(min(later) - t0 if later else math.nan)
    return out
