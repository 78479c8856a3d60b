"""Shared set-ups of the sensor, estimator and contact tests (built once per process)."""

from __future__ import annotations

import functools


@functools.cache
def standing(n_steps: int = 1):
    """A built default walk context (the robot standing at its start, nothing run)."""
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    return coman_walk.build(WalkSpec().with_values({"gait.n_steps": n_steps, "push.kind": "none"}))


@functools.cache
def short_walk():
    """A 3-step walk without a push, the sensors with the documented noise and delay:
    ``(log, context)``."""
    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    log, ctx, _ = coman_walk.run(WalkSpec().with_values({"gait.n_steps": 3, "push.kind": "none"}))
    return log, ctx


@functools.cache
def floor_step_walk(height: float):
    """A 6-step walk without a push over an edge ``height`` [m] before footstep 3, the
    sensors with the documented noise and delay: ``(log, context, rows)`` with a row per
    touch-down while the other foot stands, ``(dz_estimated, sole, other_sole)``: 10 ms
    after the touch-down, the height of the latched foot above the other foot's latch;
    the true sole (3,) then and the other foot's at the touch-down."""
    import numpy as np

    from robust_mpc.problems import coman_walk
    from robust_mpc.walking.spec import WalkSpec

    spec = WalkSpec().with_values(
        {
            "gait.n_steps": 6,
            "push.kind": "none",
            "terrain.floor_step": height,
            "terrain.floor_step_at": 3,
        }
    )
    ctx = coman_walk.build(spec)
    walker = ctx.walker
    est, seen, pending, rows = walker.sensing.estimator, [0], [], []

    def sole(f: int) -> np.ndarray:
        return np.array(ctx.sim.body_pose(walker.sole_bodies[f])[0])

    def on_tick(t, q):
        events = est.detector.events
        for ev in events[seen[0] :]:
            if ev.kind == "touchdown" and est.detector.contact[1 - ev.foot]:
                pending.append((ev.t, ev.foot, sole(1 - ev.foot)))
        seen[0] = len(events)
        for item in [p for p in pending if t >= p[0] + 0.01]:
            pending.remove(item)
            _, f, other = item
            if est.detector.contact[f]:
                rows.append((est.latched[f][2] - est.latched[1 - f][2], sole(f), other))

    log = walker.run(spec.plant.duration, on_tick=on_tick)
    return log, ctx, rows
