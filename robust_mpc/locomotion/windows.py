"""The plan's windows on the tick grid, cached between re-plans."""

from __future__ import annotations

import math

import numpy as np

from ..walking.gait import GaitPlan, Phase
from ..walking.support import convex_hull, polygon_edges, sole_corners

__all__ = ["PlanWindows"]


class PlanWindows:
    """The plan's ZMP reference, ZMP bounds, feet and phase index on the tick grid,
    evaluated in one vectorised call per chunk of ticks and reused until the plan object
    changes (a re-plan) or the window leaves the chunk. Equal to evaluating the plan at
    every tick (tested): the plan is a pure function of time.

    The feet are needed at two ticks only (now and the next): they are evaluated over
    ``feet_chunk`` ticks. After a re-plan (the step adaptation changes the plan at most
    once per tick) the windows cover ``replan_chunk`` ticks beyond the horizon, since the
    next re-plan is likely to come soon.

    Parameters
    ----------
    Ts : tick period [s]
    horizon : samples after the current one the windows need
    chunk : ticks covered by one evaluation beyond the horizon
    feet_chunk : ticks covered by one evaluation of the feet
    replan_chunk : ticks beyond the horizon evaluated after a re-plan
    """

    def __init__(
        self, Ts: float, horizon: int, chunk: int = 200, feet_chunk: int = 24, replan_chunk: int = 8
    ) -> None:
        self.Ts = float(Ts)
        self.H = int(horizon)
        self.chunk = int(chunk)
        self.feet_chunk = max(int(feet_chunk), 3)
        self.replan_chunk = max(int(replan_chunk), 1)
        self.plan: GaitPlan | None = None
        self.k0 = 0
        self.n = 0
        self.evaluations = 0
        # the support polygon's edges per set of contact poses (kept across re-plans: a
        # re-plan moves the swing target, not the feet on the ground)
        self._hulls: dict[tuple, list[tuple[float, float, float, float]]] = {}
        self._feet_plan: GaitPlan | None = None
        self._feet_k0 = 0

    def _fill(self, plan: GaitPlan, k: int) -> None:
        replan = self.plan is not None and plan is not self.plan
        n = self.H + (self.replan_chunk if replan else self.chunk) + 2
        t = (k + np.arange(n)) * self.Ts
        self.ref, self.bnd, self.phase = plan.zmp_windows(t)
        self.plan, self.k0, self.n = plan, int(k), n
        self.evaluations += 1

    def at(self, plan: GaitPlan, k: int) -> int:
        """Offset of tick ``k`` in the arrays (re-evaluates when needed)."""
        if plan is not self.plan or k < self.k0 or k + self.H + 1 >= self.k0 + self.n:
            self._fill(plan, k)
        return k - self.k0

    def windows(self, plan: GaitPlan, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(zmp_reference, zmp_bounds)`` at ticks ``k .. k + horizon``."""
        i = self.at(plan, k)
        return self.ref[i : i + self.H + 1], self.bnd[i : i + self.H + 1]

    def phase_at(self, plan: GaitPlan, k: int) -> Phase:
        """The plan's phase at tick ``k``."""
        i = self.at(plan, k)
        return plan.phases[int(self.phase[i])]

    def next_touchdown(self, plan: GaitPlan, k: int) -> tuple[int, float] | None:
        """``(footstep index, time [s])`` of the next touch-down after tick ``k`` (the
        current swing's in single support), None after the last one
        (:meth:`~robust_mpc.walking.gait.GaitPlan.next_touchdown`)."""
        for ph in plan.phases[int(self.phase[self.at(plan, k)]) :]:
            if ph.swing is not None:
                return ph.swing[1], ph.t_end
        return None

    def feet_at(self, plan: GaitPlan, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(position (2, 3), yaw (2,), contact (2,))`` at tick ``k``."""
        i = k - self._feet_k0
        if plan is not self._feet_plan or i < 0 or i >= self.feet_chunk:
            f = plan.feet((k + np.arange(self.feet_chunk)) * self.Ts)
            self.feet_pos, self.feet_yaw, self.feet_contact = f.position, f.yaw, f.contact
            self._feet_plan, self._feet_k0, i = plan, int(k), 0
        return self.feet_pos[i], self.feet_yaw[i], self.feet_contact[i]

    def support_violation(self, plan: GaitPlan, k: int, p: np.ndarray) -> float:
        """Signed distance of ``p`` (2,) to the planned support polygon at tick ``k``."""
        i = self.at(plan, k)
        ip = int(self.phase[i])
        poses = tuple(plan.footsteps[j].pose for j in plan.phases[ip].contacts)
        key = (plan.sole, poses)
        edges = self._hulls.get(key)
        if edges is None:
            if len(self._hulls) > 64:
                self._hulls.clear()
            pts = np.vstack([sole_corners(*pose, plan.sole) for pose in poses])
            a, normal = polygon_edges(convex_hull(pts))
            edges = self._hulls[key] = [
                (*e, *n) for e, n in zip(a.tolist(), normal.tolist(), strict=True)
            ]
        p0, p1 = (float(v) for v in p)
        if not (math.isfinite(p0) and math.isfinite(p1)):
            return math.nan
        # polygon_violation's numbers, one point in scalar arithmetic
        return max((p0 - x0) * n0 + (p1 - x1) * n1 for x0, x1, n0, n1 in edges)
