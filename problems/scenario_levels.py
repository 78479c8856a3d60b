"""The simulation levels of ``robust-mpc bench``: validated scenarios -> walking runs.

The walking client of the benchmark engine :mod:`robust_mpc.bench`. A walking scenario
is a walk spec (:mod:`robust_mpc.walking.spec`): its sections and keys are the spec's,
with the spec's names (``[generator] kind`` is ``--generator.kind`` on the command line
and ``spec.generator.kind`` in Python). :data:`SCHEMA` is derived from
:func:`robust_mpc.walking.spec.schema`, one :class:`~robust_mpc.bench.Key` per field;
every key defaults to ``None``, "the level's default": a run's walk spec is
:func:`level_defaults` of its level with the scenario's values applied
(:meth:`~robust_mpc.walking.spec.WalkSpec.with_values`, :func:`walk_spec`), so the spec's
own validation (cross-field rules included) runs on every run.

Two levels, registered by :func:`levels`; each uses the fields :data:`LEVEL_SCOPE` lists
(a key outside it is an error naming the level):

``"cart-table"``
    :mod:`robust_mpc.problems.cart_table`: two decoupled cart-tables (x, y) driven by
    ``generator.build()`` on a plant of COM height ``cart_table.plant_zc``. Defaults are
    the paper's cart-table study (:func:`level_defaults`: ``model_zc = 0.41`` m, step
    width 0.145 m, 10 steps, EPSAC, hold base, the paper's moves, no saturation, no QP
    bounds, realigned structure, qpOASES, no push). The push changes the plant COM
    velocity by ``impulse / (robot_mass x mass_scale)`` at the first sample at or after
    ``push.time`` (a projectile's impulse is its momentum, mass x speed);
    ``cart_table.measurement_noise`` adds seeded white noise to the measured COM
    position. "Survived" means: not diverged (ZMP error below ``cart_table.divergence``)
    until the end.
``"physics"``
    :mod:`robust_mpc.problems.coman_walk`: COMAN in MuJoCo with whole-body IK and step
    adaptation; defaults ``WalkSpec()``, the ``robust-mpc walk`` default (the paper's
    push included). "Survived" means: did not fall.

Both levels: a push of zero impulse (``push.impulse = 0`` or ``push.speed = 0``) is no
push; push keys the push's kind does not use are errors.

Metrics (flat): ``tracking_rms_mm`` (cart-table: 2-D ZMP error; physics: 2-D CoP error
against the ZMP reference), ``tracking_max_mm``, ``support_violation_max_mm``,
``survived``, ``push_impulse_Ns``, ``time_step_median_ms`` / ``time_step_p99_ms`` (one
control step; physics: one 5 ms tick with IK and physics), and level-specific extras.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from functools import cache
from typing import Any

import numpy as np

from robust_mpc.bench import Key, Level, Metric, Schema
from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking import spec as ws
from robust_mpc.walking.spec import PUSH_USES, PushSpec, WalkSpec

__all__ = [
    "COMAN_MASS",
    "LEVEL_SCOPE",
    "REPORT_METRICS",
    "SCHEMA",
    "SECTIONS",
    "check_cart_table",
    "check_physics",
    "controller_label",
    "envelope_ladders",
    "level_defaults",
    "levels",
    "markdown_table",
    "push_impulse",
    "run_cart_table",
    "run_physics",
    "scenario_values",
    "walk_spec",
]

#: COMAN's mass in our description [kg] (docs/walking_physics.md)
COMAN_MASS = 28.893

# ------------------------------------------------------------------------------- the schema

#: bounds a scenario key widens over the spec's: a zero projectile speed is no push
_WIDER: dict[str, dict[str, Any]] = {"push.speed": {"low_open": False}}


def _key(section: str, f: ws.SpecField) -> Key:
    """The scenario key of one spec field (default None: the level's default)."""
    i = f.info
    unit = f" [{i.unit}]" if i.unit else ""
    bounds: dict[str, Any] = {
        "low": i.low,
        "high": i.high,
        "low_open": i.low_open,
        "high_open": i.high_open,
    }
    bounds.update(_WIDER.get(f"{section}.{f.name}", {}))
    return Key(f.kind, None, f"{i.doc}{unit}", choices=i.choices, **bounds)


#: section -> key -> :class:`~robust_mpc.bench.Key`: the walk spec's sections and fields
SECTIONS: dict[str, dict[str, Key]] = {
    section: {f.name: _key(section, f) for f in fields} for section, fields in ws.schema().items()
}

#: the fields each level uses: whole sections or ``"section.key"``, minus ``"-section.key"``
LEVEL_SCOPE: dict[str, tuple[str, ...]] = {
    "cart-table": (
        "gait",
        "-gait.swing_height",
        "-gait.command",
        "-gait.path",
        "generator",
        "push",
        "-push.height",
        "plant.duration",
        "cart_table",
    ),
    "physics": tuple(s for s in SECTIONS if s != "cart_table"),
}


@cache
def _used(level: str) -> frozenset[str]:
    """The dotted names of the fields ``level`` uses (from :data:`LEVEL_SCOPE`)."""
    used: set[str] = set()
    for item in LEVEL_SCOPE[level]:
        name = item.lstrip("-")
        names = {f"{name}.{k}" for k in SECTIONS[name]} if "." not in name else {name}
        used = used - names if item.startswith("-") else used | names
    return frozenset(used)


#: the push keys each push kind uses (the walk spec's table)
_PUSH_USES = PUSH_USES


@cache
def level_defaults(level: str) -> WalkSpec:
    """The walk spec a scenario of ``level`` starts from.

    ``"physics"``: ``WalkSpec()``, the ``robust-mpc walk`` default. ``"cart-table"``: the
    paper's cart-table study (:data:`robust_mpc.problems.cart_table.PARAMS` and its
    ``paper/epsac/unconstrained`` configuration), no push.
    """
    if level == "physics":
        return WalkSpec()
    if level != "cart-table":
        raise ProblemDefinitionError(
            f"level must be one of {', '.join(map(repr, LEVEL_SCOPE))} "
            f"(got {level!r}{ws.did_you_mean(level, list(LEVEL_SCOPE))})"
        )
    from robust_mpc.problems import cart_table as ct

    p, c = ct.PARAMS, ct.Configuration("defaults")
    return WalkSpec().with_values(
        {
            "gait.n_steps": p.n_steps,
            "gait.step_length": p.step_length,
            "gait.step_width": p.step_width,
            "gait.step_cycle": p.step_cycle,
            "gait.double_support_fraction": p.double_support_fraction,
            "generator.kind": "epsac",
            "generator.Ts": p.Ts,
            "generator.model_zc": p.model_zc,
            "generator.N2": p.N2,
            "generator.Nu": p.Nu,
            "generator.base": c.base,
            "generator.parameterization": c.parameterization,
            "generator.blocking_growth": p.blocking_growth,
            "generator.laguerre_pole": p.laguerre_pole,
            "generator.zmp_bounds": c.zmp_bounds,
            "generator.bound_constraints": "soft",
            "generator.bound_margin": p.soft_bound,
            "generator.saturation": c.saturation,
            "generator.terminal": c.terminal,
            "generator.structure": c.structure,
            "generator.alpha": c.alpha,
            "generator.solver": p.solver,
            "generator.preview_time": p.preview_time,
            "push.kind": "none",
        }
    )


def scenario_values(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """``{"section.key": value}`` of the walk-spec keys a validated scenario gives."""
    return {
        f"{section}.{key}": value
        for section in SECTIONS
        for key, value in cfg[section].items()
        if value is not None
    }


def _cell(value: Any) -> str:
    if value is None:
        return "None"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    return f"{value:g}"


def _accepted(f: ws.SpecField, key: Key) -> str:
    if key.choices is not None:
        return " \\| ".join(f"`{c}`" for c in key.choices)
    if f.kind == "bool":
        return "true, false"
    if f.kind.startswith("rows"):
        return f"rows of {f.kind[4:]} numbers"
    lo = "" if key.low is None else f"{key.low:g} {'<' if key.low_open else '<='} "
    hi = "" if key.high is None else f" {'<' if key.high_open else '<='} {key.high:g}"
    return f"{lo}{f.kind}{hi}"


def markdown_table() -> str:
    """The reference table of the walking keys (``docs/scenarios.md``): per key the values
    it accepts, each level's default (or "not used") and the meaning."""
    head = ["section", "key", "accepted", *(f"{lv} default" for lv in LEVEL_SCOPE), "meaning"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for section, fields in ws.schema().items():
        for f in fields:
            name, key = f"{section}.{f.name}", SECTIONS[section][f.name]
            defaults = [
                f"`{_cell(getattr(getattr(level_defaults(lv), section), f.name))}`"
                if name in _used(lv)
                else "not used"
                for lv in LEVEL_SCOPE
            ]
            cells = [f"`[{section}]`", f"`{f.name}`", _accepted(f, key), *defaults, key.doc]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def push_impulse(push: PushSpec) -> float:
    """The impulse of a push [N s] (a projectile's: mass x speed; none: 0)."""
    if push.kind == "projectile":
        return float(push.mass * push.speed)
    return float(push.impulse) if push.kind == "impulse" else 0.0


def _check_push(values: Mapping[str, Any], base: PushSpec) -> None:
    kind = values.get("push.kind", base.kind)
    for name in values:
        section, _, key = name.partition(".")
        if section == "push" and key != "kind" and key not in _PUSH_USES[kind]:
            raise ProblemDefinitionError(
                f"{name} does not apply to push.kind={kind!r} (it uses "
                f"{', '.join(_PUSH_USES[kind]) or 'no other key'})"
            )


def walk_spec(cfg: Mapping[str, Any]) -> WalkSpec:
    """The :class:`~robust_mpc.walking.spec.WalkSpec` of a validated scenario's run:
    :func:`level_defaults` of its level with the scenario's values; a push of zero
    impulse becomes ``push.kind = "none"``.

    Raises
    ------
    ProblemDefinitionError
        a key the level does not use (naming the level), a push key the push's kind does
        not use, Robust EPSAC with other moves than the paper's, or what the walk spec's own
        validation rejects
    """
    level = cfg["scenario"]["level"]
    base = level_defaults(level)
    values = scenario_values(cfg)
    used = _used(level)
    for name in values:
        if name not in used:
            raise ProblemDefinitionError(f"{name} is not used by the {level} level")
    _check_push(values, base.push)
    kind = values.get("push.kind", base.push.kind)
    amount = {
        "projectile": values.get("push.speed", base.push.speed),
        "impulse": values.get("push.impulse", base.push.impulse),
    }.get(kind)
    if amount == 0.0:  # a zero push is no push
        values = {k: v for k, v in values.items() if not k.startswith("push.")}
        values["push.kind"] = "none"
    spec = base.with_values(values)
    g = spec.generator
    if g.kind == "robust-epsac" and g.parameterization != "epsac":
        raise ProblemDefinitionError(
            "generator.parameterization must be 'epsac' for generator.kind='robust-epsac' "
            f"(the eq. 12 map needs the paper's moves; got {g.parameterization!r})"
        )
    return spec


#: the walking scenarios' schema: the walk spec's sections; every run's spec is built
SCHEMA = Schema(sections=SECTIONS, default_level="cart-table")

#: the columns the report and ``bench compare`` show
REPORT_METRICS: tuple[Metric, ...] = (
    Metric(
        "tracking_rms_mm",
        "ZMP/CoP RMS [mm]",
        "{:.2f}",
        plot="tracking error (ZMP or CoP RMS)",
        figure="tracking.png",
    ),
    Metric("tracking_max_mm", "max err [mm]", "{:.1f}"),
    Metric(
        "support_violation_max_mm",
        "outside polygon [mm]",
        "{:.1f}",
        plot="largest distance outside the support polygon",
        figure="support.png",
    ),
    Metric("survived", "survived", "{}"),
    Metric("push_impulse_Ns", "push [N s]", "{:.2f}"),
    Metric(
        "time_step_median_ms",
        "step median [ms]",
        "{:.3f}",
        plot="time per control step (median; | = p99)",
        figure="time_per_step.png",
        log=True,
        whisker="time_step_p99_ms",
    ),
    Metric("time_step_p99_ms", "step p99 [ms]", "{:.3f}"),
)


# ------------------------------------------------------------------------------- cart-table


def check_cart_table(cfg: dict[str, Any]) -> None:
    """What the cart-table level cannot do (raises :class:`ProblemDefinitionError`)."""
    walk_spec(cfg)


def _cart_table_params(spec: WalkSpec) -> Any:
    """The :class:`~robust_mpc.problems.cart_table.CartTableParams` of a cart-table run."""
    from robust_mpc.problems import cart_table as ct

    g, c = spec.gait, spec.generator
    plant_zc = spec.cart_table.plant_zc
    return ct.with_params(
        n_steps=g.n_steps,
        step_length=g.step_length,
        step_width=g.step_width if g.step_width is not None else ct.PARAMS.step_width,
        step_cycle=g.step_cycle,
        double_support_fraction=g.double_support_fraction,
        model_zc=c.model_zc,
        plant_zc=plant_zc if plant_zc is not None else c.model_zc,
        Ts=c.Ts,
        N2=c.N2,
        Nu=c.Nu,
    )


def run_cart_table(cfg: dict[str, Any]) -> dict[str, Any]:
    """One cart-table walk of a validated scenario; flat metrics."""
    from robust_mpc.problems import cart_table as ct
    from robust_mpc.walking.loop import simulate, walking_metrics

    spec = walk_spec(cfg)
    params = _cart_table_params(spec)
    plan = ct.gait_plan(params)
    ref = plan.reference(params.Ts)
    K = ref.n_samples
    if spec.plant.duration is not None:
        K = min(K, max(1, int(round(spec.plant.duration / params.Ts))))
    tab = spec.cart_table
    mass = (tab.robot_mass or COMAN_MASS) * tab.mass_scale
    kicks: dict[int, np.ndarray] = {}
    impulse = push_impulse(spec.push)
    if spec.push.kind != "none":
        t_push = spec.push.arrival_time(plan)
        k = int(math.ceil(t_push / params.Ts - 1e-9))
        if k >= K:
            raise ProblemDefinitionError(
                f"the push at {t_push} s (push.time or push.phase) is after the end of the "
                f"run ({K * params.Ts:.3f} s)"
            )
        kicks[k] = impulse * np.asarray(spec.push.direction, dtype=float) / mass
    res = simulate(
        spec.generator.build(),
        ref,
        plant_zc=params.plant_zc,
        n_samples=K,
        divergence=tab.divergence,
        velocity_kicks=kicks,
        measurement_noise=float(tab.measurement_noise),
        rng=np.random.default_rng(cfg["scenario"]["seed"]),
    )
    n, diverged, counts = max(len(res.t), 1), res.diverged, res.status_counts
    met = walking_metrics(res, plan)
    out: dict[str, Any] = {
        "tracking_rms_mm": 1e3 * met["zmp_rms_m"],
        "tracking_max_mm": 1e3 * met["zmp_max_error_m"],
        "support_violation_max_mm": 1e3 * met["support_violation_max_m"],
        "survived": not diverged,
        "diverged": diverged,
        "diverged_at_s": float(n * params.Ts) if diverged else None,
        "push_impulse_Ns": impulse,
        "time_step_median_ms": met["step_median_ms"],
        "time_step_p99_ms": met["step_p99_ms"],
        "tracking_rms_x_mm": 1e3 * met["zmp_rms_x_m"],
        "tracking_rms_y_mm": 1e3 * met["zmp_rms_y_m"],
        "support_violation_samples": met["support_violation_samples"],
        "jerk_peak": met["jerk_peak"],
        "com_final_x_m": met["com_final_x_m"],
        "samples": int(n),
        "samples_planned": int(K),
        "plant": "nominal" if params.plant_zc == params.model_zc else "mismatch",
        "model_zc_m": params.model_zc,
        "plant_zc_m": params.plant_zc,
    }
    if spec.generator.kind != "preview":
        out.update(
            {
                "time_axis_step_median_ms": met["axis_step_median_ms"],
                "time_axis_step_p99_ms": met["axis_step_p99_ms"],
                "saturated_samples": met["saturated_samples"],
                "slack_max_m": met["slack_max_m"],
                "fallback_steps": sum(
                    counts.get(s, 0) for s in ("failed", "infeasible", "max_iterations")
                ),
            }
        )
    return out


# ---------------------------------------------------------------------------------- physics


def check_physics(cfg: dict[str, Any]) -> None:
    """What the physics level cannot do (raises :class:`ProblemDefinitionError`)."""
    walk_spec(cfg)


def run_physics(cfg: dict[str, Any], *, steps_after: float | None = None) -> dict[str, Any]:
    """One MuJoCo walk of a validated scenario; flat metrics.

    ``steps_after``: the walk ends ``steps_after`` step cycles after the push arrives (or
    at the end of the plan or ``plant.duration``, whichever comes first); None: the whole
    walk. The push envelope (``robust-mpc bench envelope``) shortens its runs this way.
    """
    from robust_mpc.problems import coman_walk

    sc = walk_spec(cfg)
    ctx = coman_walk.build(sc)
    duration = ctx.plan.duration if sc.plant.duration is None else sc.plant.duration
    t_push = sc.push.arrival_time(ctx.plan) if sc.push.kind != "none" else None
    if steps_after is not None and t_push is not None:
        # a push at a gait phase follows the walk, and each touch-down wait before it can
        # delay it by up to touchdown_wait: the window after the push keeps its length
        point = sc.push.phase_point(ctx.plan)
        late = 0.0 if point is None else point[0] * sc.gait.touchdown_wait
        duration = min(duration + late, t_push + late + steps_after * sc.gait.step_cycle)
    stamps: list[float] = [time.perf_counter()]
    t0 = time.perf_counter()
    log = ctx.walker.run(duration, on_tick=lambda t, q: stamps.append(time.perf_counter()))
    m = coman_walk.metrics(log, ctx, time.perf_counter() - t0)
    ticks = np.diff(np.asarray(stamps)) * 1e3
    cop = m["cop_tracking_rms_mm"]
    return {
        "push_time_s": t_push,
        "walk_end_s": float(duration),
        "tracking_rms_mm": float(math.hypot(*cop)),
        # the support polygon of the soles in planned contact at their measured poses
        "support_violation_max_mm": m["cop_outside_support_polygon_max_not_transient_mm"],
        "survived": not m["fallen"],
        "fallen": m["fallen"],
        "fall_time_s": m["fall_time"],
        "push_impulse_Ns": push_impulse(sc.push),
        "time_step_median_ms": float(np.median(ticks)) if ticks.size else None,
        "time_step_p99_ms": float(np.percentile(ticks, 99)) if ticks.size else None,
        "time_real_time_factor": m["real_time_factor"],
        "simulated_s": m["simulated_s"],
        "steps_walked": m["steps_walked"],
        "steps_to_recover": m.get("steps_to_recover"),
        "step_length_change_max_m": m["step_length_change_max"],
        "cop_outside_samples": m["cop_outside_support_polygon_not_transient"],
        "cop_outside_plan_world_samples": m["cop_outside_planned_polygon_not_transient"],
        "cop_samples": m["cop_samples"],
        "base_tilt_max_deg": m["base_tilt_max_deg"],
        "pelvis_height_min_m": m["pelvis_height_min"],
        "joint_tracking_rms_deg": m["joint_tracking_rms_deg"],
    }


# ---------------------------------------------------------------------------- push envelope


def controller_label(values: Mapping[str, Any]) -> str:
    """A short name of a controller of the push envelope from its dotted spec values, e.g.
    ``"robust-epsac, adaptation, open loop"``."""
    words = {
        "adaptation.enabled": ("adaptation", "no adaptation"),
        "feedback.closed_loop": ("closed loop", "open loop"),
    }
    parts = []
    for key, value in values.items():
        if key in words and isinstance(value, bool):
            parts.append(words[key][0 if value else 1])
        elif key == "generator.kind":
            parts.append(str(value))
        else:
            parts.append(f"{key}={value}")
    return ", ".join(parts)


def _push_value(run: Any, key: str) -> Any:
    value = run.config["push"][key]
    return getattr(level_defaults(run.level).push, key) if value is None else value


def envelope_ladders(runs: Any, *, ladder: str) -> list[Any]:
    """The ladders of the push envelope (:func:`robust_mpc.bench.envelope.ladders_of`) of a
    walking scenario's runs: the rungs are the values of the swept key ``ladder`` (e.g.
    ``push.speed`` or ``push.impulse``), their impulses :func:`push_impulse` [N s]."""
    import dataclasses

    from robust_mpc.bench.envelope import ladders_of

    out = []
    for ld in ladders_of(
        runs,
        ladder=ladder,
        impulse=lambda r: push_impulse(walk_spec(r.config).push),
        direction=lambda r: float(_push_value(r, "direction_deg")),
        phase=lambda r: str(_push_value(r, "phase")),
        label=controller_label,
        axes=("push.direction_deg", "push.phase"),
    ):
        # the generator and the adaptation switch name the controller, swept or not
        spec = walk_spec(ld.points[-1][0].config)
        fixed = {
            "generator.kind": spec.generator.kind,
            "adaptation.enabled": spec.adaptation.enabled,
        }
        values = {**fixed, **{k: v for k, v in ld.labels.items() if "." in k}}
        labels = {k: v for k, v in ld.labels.items() if "." not in k}
        labels.update(values, controller=controller_label(values))
        out.append(dataclasses.replace(ld, labels=labels))
    return out


def levels() -> dict[str, Level]:
    """The registry handed to :func:`robust_mpc.bench.run_benchmark`: both levels take
    the scenarios of :data:`SCHEMA` and report :data:`REPORT_METRICS`."""
    return {
        "cart-table": Level(
            "cart-table",
            run_cart_table,
            check_cart_table,
            "two cart-tables (x, y), EPSAC / Robust EPSAC / preview control",
            schema=SCHEMA,
            metrics=REPORT_METRICS,
        ),
        "physics": Level(
            "physics",
            run_physics,
            check_physics,
            "COMAN in MuJoCo: gait generator, step adaptation, whole-body IK",
            schema=SCHEMA,
            metrics=REPORT_METRICS,
        ),
    }
