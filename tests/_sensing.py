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
