"""Swing feet: a minimum-jerk quintic re-planned every tick towards a possibly moving target."""

from __future__ import annotations

import numpy as np

__all__ = ["quintic_to_target", "SwingReplanner"]


def quintic_to_target(p0, v0, a0, target, T: float, t: float):
    """Minimum-jerk quintic from ``(p0, v0, a0)`` to ``(target, 0, 0)`` in ``T``, at time ``t``.

    Returns ``(p, v, a)`` (arrays like ``p0``). Re-planned every tick with a fixed target it
    reproduces the original quintic (Bellman consistency of minimum jerk).
    """
    p0, v0, a0, pf = (np.asarray(z, dtype=float) for z in (p0, v0, a0, target))
    if T <= 1e-9:
        return pf.copy(), np.zeros_like(pf), np.zeros_like(pf)
    t = min(max(t, 0.0), T)
    d = pf - p0 - v0 * T - 0.5 * a0 * T**2
    c3 = (10 * d - 4 * (0 - v0 - a0 * T) * T + 0.5 * (0 - a0) * T**2) / T**3
    c4 = (-15 * d + 7 * (0 - v0 - a0 * T) * T - (0 - a0) * T**2) / T**4
    c5 = (6 * d - 3 * (0 - v0 - a0 * T) * T + 0.5 * (0 - a0) * T**2) / T**5
    p = p0 + v0 * t + 0.5 * a0 * t**2 + c3 * t**3 + c4 * t**4 + c5 * t**5
    v = v0 + a0 * t + 3 * c3 * t**2 + 4 * c4 * t**3 + 5 * c5 * t**4
    a = a0 + 6 * c3 * t + 12 * c4 * t**2 + 20 * c5 * t**3
    return p, v, a


class SwingReplanner:
    """Horizontal swing-foot motion re-planned every tick towards a possibly moving target.

    The height profile stays the plan's (``64 h tau^3 (1 - tau)^3``); the horizontal
    position follows :func:`quintic_to_target` from the commanded state of the previous
    tick, so a target moved mid-swing changes the foot's path smoothly (no jump).
    """

    def __init__(self) -> None:
        self.state: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def command(
        self,
        foot: int,
        plan_feet_pos: np.ndarray,
        *,
        swinging: bool,
        target,
        t_touchdown: float,
        t: float,
        Ts: float,
    ) -> np.ndarray:
        """Commanded position (3,) of ``foot`` at ``t + Ts``.

        ``plan_feet_pos`` is the plan's position at ``t + Ts`` (its z is kept).
        """
        out = np.array(plan_feet_pos, dtype=float)
        if not swinging:
            self.state[foot] = (out[:2].copy(), np.zeros(2), np.zeros(2))
            return out
        p0, v0, a0 = self.state.get(foot, (out[:2].copy(), np.zeros(2), np.zeros(2)))
        p, v, a = quintic_to_target(
            p0, v0, a0, np.asarray(target, dtype=float)[:2], max(t_touchdown - t, 0.0), Ts
        )
        self.state[foot] = (p, v, a)
        out[:2] = p
        return out
