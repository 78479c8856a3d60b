"""The simulation levels of ``robust-mpc bench``: validated scenarios -> walking runs.

Two levels, registered by :func:`levels` for :func:`robust_mpc.scenarios.run_benchmark`:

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
    eq. 16 and soft support bounds fixed by the generator); at most one push.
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

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.scenarios import Level

__all__ = [
    "COMAN_MASS",
    "levels",
    "run_cart_table",
    "check_cart_table",
    "run_physics",
    "check_physics",
]

#: COMAN's mass in our description [kg] (docs/walking_physics.md)
COMAN_MASS = 28.893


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


def _walk_scenario(cfg: dict[str, Any]):
    from robust_mpc.problems.coman_walk import DEFAULT, WalkScenario

    g, c, p, sim = cfg["gait"], cfg["controller"], cfg["plant"], cfg["simulation"]
    kw: dict[str, Any] = dict(
        robot=cfg["robot"]["name"],
        n_steps=g["n_steps"],
        step_length=g["step_length"],
        step_width=g["step_width"],
        step_cycle=g["step_cycle"],
        com_height=p["zc"] if p["zc"] is not None else DEFAULT.com_height,
        zc_model=c["model_zc"] if c["model_zc"] is not None else DEFAULT.zc_model,
        Ts=c["Ts"],
        controller=c["type"],
        epsac_base=c["base"] or DEFAULT.epsac_base,
        N2=c["N2"],
        Nu=c["Nu"],
        adaptation=sim["step_adaptation"],
        duration=sim["duration"],
        push="none",
    )
    pushes = cfg["disturbance"]["pushes"]
    if pushes:
        q = pushes[0]
        kw.update(
            push=q["kind"],
            push_time=q["time"],
            push_height=q["height"],
            push_direction=tuple(q["direction"]),
        )
        if q["kind"] == "projectile":
            kw.update(push_speed=q["speed"], push_mass=q["mass"])
        else:
            kw.update(push_impulse=q["impulse"])
    return WalkScenario(**kw)


def run_physics(cfg: dict[str, Any]) -> dict[str, Any]:
    """One MuJoCo walk of a validated scenario; flat metrics."""
    from robust_mpc.problems import coman_walk

    sc = _walk_scenario(cfg)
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
    """The registry handed to :func:`robust_mpc.scenarios.run_benchmark`."""
    return {
        "cart-table": Level(
            "cart-table",
            run_cart_table,
            check_cart_table,
            "two cart-tables (x, y), EPSAC / Robust EPSAC / preview control",
        ),
        "physics": Level(
            "physics",
            run_physics,
            check_physics,
            "COMAN in MuJoCo: gait generator, step adaptation, whole-body IK",
        ),
    }
