"""Every field of the walk spec reaches the physics walk it builds, or is refused.

The lesson of a constructor argument silently ignored for years: for each field a physics
walk uses, a non-default value must change what ``coman_walk.build`` assembles (the plan,
the generator and its controllers, the walker and its options, the pushes, the physics
model, the IK tasks, the torque feed-forward) or raise a named error. Options that only
act together with another one (the blocking growth with blocking moves, the impulse with an
impulse push, ...) are tried with that one switched on (``walking.spec.enabling_values``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking import spec as ws

pytestmark = pytest.mark.physics

#: fields whose effect is at run time, checked by a short run instead
AT_RUN_TIME = {"plant.duration"}


def _scalars(obj: Any) -> dict[str, str]:
    return {
        k: repr(v)
        for k, v in vars(obj).items()
        if isinstance(v, (bool, int, float, str, tuple, type(None))) or isinstance(v, ws.Spec)
    }


def _fingerprint(ctx: Any) -> dict[str, Any]:
    """What the walk is made of, as comparable values."""
    g, w, plan = ctx.generator, ctx.walker, ctx.plan
    return {
        "footsteps": np.round(plan.footstep_array, 12).tolist(),
        "timing": repr(plan.timing),
        "swing_height": plan.swing_height,
        "generator": _scalars(g),
        "controllers": [
            {**_scalars(c), "parameterization": repr(c.parameterization)} for c in g.controllers
        ],
        "walker": _scalars(w),
        "pushes": repr(w.pushes),
        "q0": np.round(w.q, 9).tolist(),
        "physics": (ctx.physics.timestep, repr(ctx.physics.projectile)),
        "ik_tasks": [(type(t).__name__, getattr(t, "weight", None)) for t in ctx.ik.tasks],
        "torque_ff": None if w.torque_ff is None else _scalars(w.torque_ff),
    }


def _non_default(f: ws.SpecField) -> Any:
    if f.kind.startswith("rows"):  # a turning command, a waypoint
        return ((0.0, 0.1, 0.0, 0.1),) if f.kind == "rows4" else ((0.5, 0.0, 90.0),)
    if f.kind == "bool":
        return not f.default
    if f.info.choices is not None:
        return next((c for c in f.info.choices if c != f.default), None)
    lo = f.info.low if f.info.low is not None else -10.0
    hi = f.info.high if f.info.high is not None else 10.0
    if f.default is None:
        value = lo + 0.01 * (hi - lo)
    else:
        value = (
            f.default + 0.05 * (hi - f.default)
            if f.default < hi
            else f.default - 0.05 * (f.default - lo)
        )
    if f.kind == "int":
        value = int(round(value))
        value = value if value != f.default else f.default + 1
    if f.info.low_open and value == lo:
        value = lo + 0.01 * (hi - lo)
    return value


def _physics_fields():
    for section, fields in ws.schema().items():
        for f in fields:
            yield pytest.param(section, f, id=f"{section}.{f.name}")


@pytest.fixture(scope="module")
def build():
    pytest.importorskip("mujoco")
    from robust_mpc.problems import coman_walk as cw

    cache: dict[str, Any] = {}

    def _build(values: dict[str, Any]):
        key = repr(sorted(values.items()))
        if key not in cache:
            cache[key] = _fingerprint(cw.build(cw.DEFAULT.with_values(values)))
        return cache[key]

    return _build


@pytest.mark.parametrize(("section", "f"), list(_physics_fields()))
def test_every_field_changes_the_walk_or_is_refused(section, f, build):
    name = f"{section}.{f.name}"
    value = _non_default(f)
    if value is None:
        pytest.skip("a single allowed value")
    if name in AT_RUN_TIME:
        from robust_mpc.problems import coman_walk as cw

        log, _, _ = cw.run(cw.DEFAULT.with_values({name: 0.05}))
        assert len(log.t) == 10  # 0.05 s at 5 ms
        return
    base = ws.enabling_values(name)
    try:
        changed = build({**base, name: value})
    except ProblemDefinitionError:
        return  # refused with a named error
    assert changed != build(base), f"{name}={value!r} changes nothing the walk is built from"
