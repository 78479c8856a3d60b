"""The simulation levels of ``robust-mpc bench``: validated scenarios -> walking runs.

The walking client of the benchmark engine :mod:`robust_mpc.bench`: the scenarios' key
schema (:data:`SCHEMA`: sections :data:`SECTIONS`, the pushes :data:`PUSH_KEYS` and the
cross-key checks :func:`check_scenario`), the report's columns (:data:`REPORT_METRICS`)
and two levels, registered by :func:`levels`:

``"cart-table"``
    :mod:`robust_mpc.problems.cart_table`: two decoupled cart-tables (x, y), the study's
    controller builder (:func:`~robust_mpc.problems.cart_table.build_controller`) or
    Kajita's preview control, on a plant of COM height ``plant.zc``. Defaults are the
    paper's (``model_zc = 0.41`` m, step width 0.145 m, hold base, the paper's moves, no
    saturation, no QP bounds, realigned structure, qpOASES). Pushes change the plant COM
    velocity by ``impulse / (robot mass x plant.mass_scale)`` at the first sample at or
    after the push time (a projectile's impulse is its momentum, mass x speed);
    ``measurement_noise`` adds seeded white noise to the measured COM position. "Survived"
    means: not diverged (ZMP error below ``simulation.divergence``) until the end.
``"physics"``
    :mod:`robust_mpc.problems.coman_walk`: COMAN in MuJoCo with whole-body IK and step
    adaptation (defaults ``model_zc = plant.zc = 0.50`` m above the floor, preview base,
    eq. 16 and soft support bounds fixed by the generator); at most one push, an impulse
    (a 10 ms force on the torso) or a projectile; a push of zero impulse is no push.
    "Survived" means: did not fall. ``plant.zc`` is the COM height the robot keeps,
    ``controller.model_zc`` the generator's cart-table height.

Metrics (flat): ``tracking_rms_mm`` (cart-table: 2-D ZMP error; physics: 2-D CoP error
against the ZMP reference), ``tracking_max_mm``, ``support_violation_max_mm``,
``survived``, ``push_impulse_Ns`` (sum of the pushes' impulses), ``time_step_median_ms`` /
``time_step_p99_ms`` (one control step; physics: one 5 ms tick with IK and physics), and
level-specific extras.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from robust_mpc.bench import Key, Level, Metric, Schema
from robust_mpc.exceptions import ProblemDefinitionError

__all__ = [
    "COMAN_MASS",
    "PUSH_KEYS",
    "REPORT_METRICS",
    "SCHEMA",
    "SECTIONS",
    "check_scenario",
    "levels",
    "run_cart_table",
    "check_cart_table",
    "run_physics",
    "check_physics",
]

#: COMAN's mass in our description [kg] (docs/walking_physics.md)
COMAN_MASS = 28.893

# ------------------------------------------------------------------------------- the schema

_K = Key
#: section -> key -> :class:`~robust_mpc.bench.Key` of the walking scenarios. ``None``
#: defaults mean "the level's default".
SECTIONS: dict[str, dict[str, Key]] = {
    "robot": {
        "name": _K("str", "coman", "robot of the registry"),
        "mass": _K(
            "float",
            None,
            "robot mass the pushes act on [kg] (None: the robot's)",
            low=0.0,
            low_open=True,
        ),
    },
    "gait": {
        "n_steps": _K("int", 10, "advancing steps of the plan", low=1, high=200),
        "step_length": _K("float", 0.25, "[m]", low=-0.5, high=0.6),
        "step_width": _K(
            "float",
            None,
            "distance between the feet [m] (None: the level's)",
            low=0.0,
            low_open=True,
            high=0.6,
        ),
        "step_cycle": _K("float", 0.6, "duration of one step [s]", low=0.1, high=5.0),
        "double_support_fraction": _K(
            "float", 0.25, "share of the cycle in double support", low=0.0, low_open=True, high=0.9
        ),
    },
    "plant": {
        "zc": _K(
            "float",
            None,
            "plant COM height [m] (None: the model's: no mismatch)",
            low=0.0,
            low_open=True,
            high=2.0,
        ),
        "mass_scale": _K(
            "float",
            1.0,
            "plant mass / robot mass (pushes act on it)",
            low=0.0,
            low_open=True,
            high=10.0,
        ),
    },
    "controller": {
        "type": _K("str", "epsac", "gait generator", choices=("epsac", "robust-epsac", "preview")),
        "N2": _K("int", 400, "prediction horizon [samples]", low=1, high=5000),
        "Nu": _K("int", 10, "number of moves", low=1, high=400),
        "Ts": _K("float", 0.005, "sampling period [s]", low=0.0, low_open=True, high=0.1),
        "model_zc": _K(
            "float",
            None,
            "COM height of the prediction model [m] (None: level's)",
            low=0.0,
            low_open=True,
            high=2.0,
        ),
        "base": _K(
            "str", None, "base input u_base (None: level's)", choices=("hold", "shifted", "preview")
        ),
        "parameterization": _K(
            "str",
            None,
            "moves U (None: the paper's pulses + held step)",
            choices=("epsac", "blocking", "laguerre"),
        ),
        "blocking_growth": _K("float", 1.7, "MoveBlocking.spread growth", low=1.0, high=5.0),
        "laguerre_pole": _K("float", 0.98, "Laguerre pole a", low=0.0, low_open=True, high=0.9999),
        "saturation": _K(
            "str", None, "per-sample saturation (None: level's)", choices=("none", "eq16")
        ),
        "zmp_bounds": _K(
            "str",
            None,
            "soft ZMP rows in the QP (None: level's)",
            choices=("none", "support", "reference"),
        ),
        "bound_rows": _K("int", None, "bound only the first predicted samples (None: all)", low=1),
        "terminal": _K("str", None, "terminal row (None: level's)", choices=("none", "dcm")),
        "alpha": _K("float", None, "reference filter (None: 0)", low=0.0, high=0.9999),
        "structure": _K(
            "str", None, "model structure (None: realigned)", choices=("realigned", "independent")
        ),
        "backend": _K(
            "str",
            None,
            "QP back-end (None: qpoases)",
            choices=("qpoases", "osqp", "daqp", "proxqp", "hpipm", "highs", "qrqp"),
        ),
    },
    "disturbance": {
        "measurement_noise": _K(
            "float",
            0.0,
            "std of white noise on the measured COM position [m] (seeded by scenario.seed)",
            low=0.0,
            high=0.1,
        ),
    },
    "simulation": {
        "duration": _K(
            "float", None, "simulated time [s] (None: the whole plan)", low=0.0, low_open=True
        ),
        "divergence": _K(
            "float",
            1.0,
            "cart-table: stop when the ZMP error exceeds it [m]",
            low=0.0,
            low_open=True,
        ),
        "step_adaptation": _K("bool", True, "physics: DCM step adaptation"),
    },
}

#: the keys of each table of ``[[disturbance.pushes]]``
PUSH_KEYS: dict[str, Key] = {
    "time": _K("float", None, "arrival time [s]", low=0.0, required=True),
    "kind": _K(
        "str",
        "impulse",
        "'impulse' (impulse given) or 'projectile' (mass x speed)",
        choices=("impulse", "projectile"),
    ),
    "impulse": _K("float", None, "impulse [N s] (kind='impulse')", low=0.0),
    "speed": _K("float", 11.0, "projectile speed [m/s]", low=0.0),
    "mass": _K("float", 0.5, "projectile mass [kg]", low=0.0, low_open=True),
    "direction": _K(
        "vec2", None, "horizontal direction (+x: from behind; None: direction_deg, else [1, 0])"
    ),
    "direction_deg": _K(
        "float",
        None,
        "horizontal direction as an angle from +x [deg] (90: towards +y); instead of direction",
        low=-360.0,
        high=360.0,
    ),
    "height": _K(
        "float",
        None,
        "height of the hit [m] (None: the middle of the torso)",
        low=0.0,
        low_open=True,
    ),
}


def _check_pushes(pushes: list[dict[str, Any]]) -> None:
    for i, q in enumerate(pushes):
        if q["kind"] == "impulse" and q["impulse"] is None:
            raise ProblemDefinitionError(
                f"disturbance.pushes.{i}.impulse is required for kind='impulse'"
            )
        if q["kind"] == "projectile" and q["impulse"] is not None:
            raise ProblemDefinitionError(
                f"disturbance.pushes.{i}.impulse must not be given for "
                f"kind='projectile' (the impulse is mass x speed)"
            )
        deg = q.pop("direction_deg", None)
        if deg is not None:
            if q["direction"] is not None:
                raise ProblemDefinitionError(
                    f"disturbance.pushes.{i}: give direction or direction_deg, not both "
                    f"(got direction={q['direction']!r}, direction_deg={deg!r})"
                )
            rad = math.radians(deg)
            q["direction"] = [round(math.cos(rad), 12) + 0.0, round(math.sin(rad), 12) + 0.0]
        elif q["direction"] is None:
            q["direction"] = [1.0, 0.0]
    times = [p["time"] for p in pushes]
    if times != sorted(times):
        raise ProblemDefinitionError(
            f"disturbance.pushes must be in time order (got times {times})"
        )


_NOT_FOR_PREVIEW = (
    "base",
    "parameterization",
    "saturation",
    "zmp_bounds",
    "terminal",
    "bound_rows",
    "alpha",
    "structure",
    "backend",
)


def check_scenario(cfg: dict[str, Any]) -> None:
    """The cross-key checks of a walking scenario (raises :class:`ProblemDefinitionError`).

    Also normalises the pushes: ``direction_deg`` becomes the unit ``direction`` vector
    (and leaves the configuration), an absent direction is ``[1, 0]`` (from behind).
    """
    _check_pushes(cfg["disturbance"]["pushes"])
    c = cfg["controller"]
    if c["Nu"] > c["N2"]:
        raise ProblemDefinitionError(
            f"controller.Nu must satisfy 1 <= Nu <= N2 (got Nu={c['Nu']}, N2={c['N2']})"
        )
    if c["type"] == "robust-epsac" and c["parameterization"] not in (None, "epsac"):
        raise ProblemDefinitionError(
            "controller.parameterization must be 'epsac' for type='robust-epsac' "
            f"(the eq. 12 map needs the paper's moves; got {c['parameterization']!r})"
        )
    if c["bound_rows"] is not None and c["bound_rows"] > c["N2"]:
        raise ProblemDefinitionError(
            f"controller.bound_rows must be <= N2 (got bound_rows={c['bound_rows']}, N2={c['N2']})"
        )
    if c["type"] == "preview":
        for k in _NOT_FOR_PREVIEW:
            if c[k] is not None:
                raise ProblemDefinitionError(
                    f"controller.{k} does not apply to type='preview' (got {c[k]!r})"
                )


#: the walking scenarios' schema: the sections above, the pushes, the cross-key checks
SCHEMA = Schema(
    sections=SECTIONS,
    arrays={"disturbance.pushes": PUSH_KEYS},
    check=check_scenario,
    default_level="cart-table",
)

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


def _impulse(p: dict[str, Any]) -> float:
    return float(p["impulse"]) if p["kind"] == "impulse" else float(p["mass"] * p["speed"])


# ------------------------------------------------------------------------------- cart-table


def check_cart_table(cfg: dict[str, Any]) -> None:
    """What the cart-table level cannot do (raises :class:`ProblemDefinitionError`)."""
    r, g = cfg["robot"], cfg["gait"]
    if r["name"] != "coman":
        missing = [
            k
            for k, v in (("robot.mass", r["mass"]), ("gait.step_width", g["step_width"]))
            if v is None
        ]
        if missing:
            raise ProblemDefinitionError(
                f"the cart-table level knows COMAN's numbers only: robot.name={r['name']!r} needs "
                f"{' and '.join(missing)}"
            )
    if not 0.0 < g["double_support_fraction"] < 1.0:
        raise ProblemDefinitionError(
            f"gait.double_support_fraction must be in (0, 1) (got {g['double_support_fraction']!r})"
        )
    if any(p["height"] is not None for p in cfg["disturbance"]["pushes"]):
        raise ProblemDefinitionError(
            "disturbance.pushes.*.height does not apply to the cart-table level"
        )


def _cart_table_setup(cfg: dict[str, Any]):
    from robust_mpc.problems import cart_table as ct

    g, c, p = cfg["gait"], cfg["controller"], cfg["plant"]
    zc_model = c["model_zc"] if c["model_zc"] is not None else ct.PARAMS.zc_model
    zc_plant = p["zc"] if p["zc"] is not None else zc_model
    params = ct.with_params(
        n_steps=g["n_steps"],
        step_length=g["step_length"],
        step_width=g["step_width"] if g["step_width"] is not None else ct.PARAMS.step_width,
        step_cycle=g["step_cycle"],
        double_support_fraction=g["double_support_fraction"],
        zc_model=zc_model,
        zc_plant=zc_plant,
        Ts=c["Ts"],
        N2=c["N2"],
        Nu=c["Nu"],
        blocking_growth=c["blocking_growth"],
        laguerre_pole=c["laguerre_pole"],
        solver=c["backend"] or ct.PARAMS.solver,
    )
    conf = None
    if c["type"] != "preview":
        conf = ct.Configuration(
            name=cfg["scenario"]["name"],
            controller="robust" if c["type"] == "robust-epsac" else "epsac",
            moves=c["parameterization"] or "epsac",
            base=c["base"] or "hold",
            saturation=c["saturation"] or "none",
            zmp_bounds=c["zmp_bounds"] or "none",
            terminal=c["terminal"] or "none",
            alpha=c["alpha"] or 0.0,
            bound_rows=c["bound_rows"],
            structure=c["structure"] or "realigned",
            description=cfg["scenario"]["description"],
        )
    return ct, params, conf


def run_cart_table(cfg: dict[str, Any]) -> dict[str, Any]:
    """One cart-table walk of a validated scenario; flat metrics."""
    from robust_mpc.walking.loop import simulate, walking_metrics

    ct, params, conf = _cart_table_setup(cfg)
    sim, dist = cfg["simulation"], cfg["disturbance"]
    plan = ct.gait_plan(params)
    ref = plan.reference(params.Ts)
    K = ref.n_samples
    if sim["duration"] is not None:
        K = min(K, max(1, int(round(sim["duration"] / params.Ts))))
    mass = (cfg["robot"]["mass"] or COMAN_MASS) * cfg["plant"]["mass_scale"]
    kicks: dict[int, np.ndarray] = {}
    for push in dist["pushes"]:
        k = int(math.ceil(push["time"] / params.Ts - 1e-9))
        d = np.asarray(push["direction"], dtype=float)
        dv = _impulse(push) * d / np.linalg.norm(d) / mass
        if k < K:
            kicks[k] = kicks.get(k, np.zeros(2)) + dv
    gen = ct.build_preview(params) if conf is None else ct.build_controller(conf, params)
    res = simulate(
        gen,
        ref,
        plant_zc=params.zc_plant,
        n_samples=K,
        divergence=sim["divergence"],
        velocity_kicks=kicks,
        measurement_noise=float(dist["measurement_noise"]),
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
        "push_impulse_Ns": float(sum(_impulse(p) for p in dist["pushes"])),
        "time_step_median_ms": met["step_median_ms"],
        "time_step_p99_ms": met["step_p99_ms"],
        "tracking_rms_x_mm": 1e3 * met["zmp_rms_x_m"],
        "tracking_rms_y_mm": 1e3 * met["zmp_rms_y_m"],
        "support_violation_samples": met["support_violation_samples"],
        "jerk_peak": met["jerk_peak"],
        "com_final_x_m": met["com_final_x_m"],
        "samples": int(n),
        "samples_planned": int(K),
        "plant": "nominal" if params.zc_plant == params.zc_model else "mismatch",
        "model_zc_m": params.zc_model,
        "plant_zc_m": params.zc_plant,
    }
    if conf is not None:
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

_PHYSICS_FIXED = {  # controller keys the physics generator fixes: allowed values
    "parameterization": ("epsac",),
    "saturation": ("eq16",),
    "zmp_bounds": ("support",),
    "terminal": ("none",),
    "structure": ("realigned",),
    "backend": ("qpoases",),
}


def check_physics(cfg: dict[str, Any]) -> None:
    """What the physics level cannot do (raises :class:`ProblemDefinitionError`)."""
    c = cfg["controller"]
    if cfg["robot"]["name"] != "coman":
        raise ProblemDefinitionError(
            f"robot.name must be 'coman' for the physics level (got "
            f"{cfg['robot']['name']!r}): only COMAN has a MuJoCo description"
        )
    for key, allowed in _PHYSICS_FIXED.items():
        if c[key] is not None and c[key] not in allowed:
            raise ProblemDefinitionError(
                f"controller.{key} must be {allowed[0]!r} (or absent) for the "
                f"physics level, whose generator fixes it (got {c[key]!r})"
            )
    for key, unset in (("bound_rows", (None,)), ("alpha", (None, 0.0))):
        if c[key] not in unset:
            raise ProblemDefinitionError(
                f"controller.{key} does not apply to the physics level (got {c[key]!r})"
            )
    if cfg["robot"]["mass"] is not None or cfg["plant"]["mass_scale"] != 1.0:
        raise ProblemDefinitionError(
            "robot.mass and plant.mass_scale do not apply to the physics level "
            "(the MuJoCo model has the URDF's masses)"
        )
    if cfg["disturbance"]["measurement_noise"] != 0.0:
        raise ProblemDefinitionError(
            "disturbance.measurement_noise does not apply to the physics level"
        )
    if len(cfg["disturbance"]["pushes"]) > 1:
        raise ProblemDefinitionError(
            f"the physics level takes at most one push (got {len(cfg['disturbance']['pushes'])})"
        )
    if cfg["gait"]["double_support_fraction"] != 0.25:
        raise ProblemDefinitionError(
            "gait.double_support_fraction must be 0.25 for the physics level "
            f"(got {cfg['gait']['double_support_fraction']!r})"
        )


def _walk_spec(cfg: dict[str, Any]):
    """The :class:`~robust_mpc.walking.spec.WalkSpec` of a validated physics scenario."""
    from robust_mpc.walking.spec import WalkSpec

    g, c, p, sim = cfg["gait"], cfg["controller"], cfg["plant"], cfg["simulation"]
    values: dict[str, Any] = {
        "plant.robot": cfg["robot"]["name"],
        "gait.n_steps": g["n_steps"],
        "gait.step_length": g["step_length"],
        "gait.step_width": g["step_width"],
        "gait.step_cycle": g["step_cycle"],
        "generator.Ts": c["Ts"],
        "generator.kind": c["type"],
        "generator.N2": c["N2"],
        "generator.Nu": c["Nu"],
        "adaptation.enabled": sim["step_adaptation"],
        "plant.duration": sim["duration"],
        "push.kind": "none",
    }
    if p["zc"] is not None:
        values["plant.com_height"] = p["zc"]
    if c["model_zc"] is not None:
        values["generator.model_zc"] = c["model_zc"]
    if c["base"]:
        values["generator.base"] = c["base"]
    pushes = cfg["disturbance"]["pushes"]
    if pushes and _impulse(pushes[0]) > 0.0:  # a zero push is no push
        q = pushes[0]
        values.update(
            {
                "push.kind": q["kind"],
                "push.time": q["time"],
                "push.height": q["height"],
                "push.direction_deg": math.degrees(
                    math.atan2(q["direction"][1], q["direction"][0])
                ),
            }
        )
        if q["kind"] == "projectile":
            values.update({"push.speed": q["speed"], "push.mass": q["mass"]})
        else:
            values["push.impulse"] = q["impulse"]
    return WalkSpec().with_values(values)


def run_physics(cfg: dict[str, Any]) -> dict[str, Any]:
    """One MuJoCo walk of a validated scenario; flat metrics."""
    from robust_mpc.problems import coman_walk

    sc = _walk_spec(cfg)
    stamps: list[float] = [time.perf_counter()]
    log, ctx, wall = coman_walk.run(sc, on_tick=lambda t, q: stamps.append(time.perf_counter()))
    m = coman_walk.metrics(log, ctx, wall)
    ticks = np.diff(np.asarray(stamps)) * 1e3
    cop = m["cop_tracking_rms_mm"]
    return {
        "tracking_rms_mm": float(math.hypot(*cop)),
        # the support polygon of the soles in planned contact at their measured poses
        "support_violation_max_mm": m["cop_outside_support_polygon_max_not_transient_mm"],
        "survived": not m["fallen"],
        "fallen": m["fallen"],
        "fall_time_s": m["fall_time"],
        "push_impulse_Ns": float(sum(_impulse(p) for p in cfg["disturbance"]["pushes"])),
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
