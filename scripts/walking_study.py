"""The cart-table walking study of the paper (Figs. 5-12): EPSAC vs Robust EPSAC, and what tracks.

Usage::

    python scripts/walking_study.py --out DIR [--duration SECONDS] [--smoke]

Runs every configuration of ``robust_mpc.problems.cart_table.CONFIGURATIONS`` and Kajita's
preview control on the nominal plant (zc = 0.41 m) and the mismatched one (zc = 0.38 m;
the model stays at 0.41 m) and writes ``DIR/fig5.png`` .. ``DIR/fig12.png``,
``DIR/fig_best.png`` (the tracking configurations against preview control),
``DIR/top_view.png`` and ``DIR/metrics.json`` keyed ``"<configuration>/<plant>"``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np

from robust_mpc.problems import cart_table as ct
from robust_mpc.viz.gait_plots import plot_gait_top_view
from robust_mpc.viz.walking_plots import (
    WalkingTrace,
    plot_control_effort,
    plot_singular_values,
    plot_step_response,
    plot_zmp_errors,
    plot_zmp_responses,
)
from robust_mpc.walking.cart_table import CartTable, simulate

PLANTS = ("nominal", "mismatch")


def _clean(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def step_response(params: ct.CartTableParams, duration: float = 1.0) -> dict[str, Any]:
    """Fig. 5 data: ZMP of the discrete cart-table under a unit jerk step, and the
    non-minimum-phase interval, computed (closed form and on the samples)."""
    ctab = CartTable(params.model_zc, params.g)
    d = ctab.discretize(params.Ts)
    n = int(round(duration / params.Ts))
    traj = simulate(d, np.zeros(3), np.ones(n))
    neg = np.flatnonzero(traj.zmp[1:] < 0.0)
    last_neg = float(traj.t[1:][neg[-1]]) if neg.size else 0.0
    return {
        "t": traj.t,
        "zmp": traj.zmp,
        "nmp_time_s": ctab.non_minimum_phase_time(),
        "nmp_time_discrete_s": last_neg,
        "paper_nmp_time_s": 0.475,
        "zeros": ctab.zeros_poles_gain()[0].tolist(),
        "gain": ctab.zeros_poles_gain()[2],
    }


def run(out: Path, n_samples: int | None, params: ct.CartTableParams = ct.PARAMS) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    plan = ct.gait_plan(params)
    traj = plan.sample(params.Ts)
    metrics: dict[str, Any] = {}
    traces: dict[str, WalkingTrace] = {}
    results: dict[str, Any] = {}
    built: dict[str, Any] = {}
    for plant in PLANTS:
        res, m = ct.run_preview(plant, params, n_samples=n_samples)
        key = f"preview/{plant}"
        metrics[key] = m
        traces[key] = WalkingTrace("preview control", res.t, res.zmp, res.zmp_reference, res.jerk)
        results[key] = res
        for cfg in ct.CONFIGURATIONS:
            res, m, c = ct.run_configuration(
                cfg, plant, params, n_samples=n_samples, controller=built.get(cfg.name)
            )
            built[cfg.name] = c
            key = f"{cfg.name}/{plant}"
            if cfg.kind == "robust-epsac":
                r0 = c.controllers[0]
                m.update(
                    {
                        "singular_values": r0.singular_values.tolist(),
                        "robust_singular_values": r0.robust_singular_values.tolist(),
                        "condition_number": r0.condition_number,
                        "robust_condition_number": r0.robust_condition_number,
                    }
                )
            metrics[key] = m
            traces[key] = WalkingTrace(
                cfg.name, res.t, res.zmp, res.zmp_reference, res.jerk, res.diverged
            )
            results[key] = res

    # ---------------------------------------------------------------- figures
    sr = step_response(params)
    metrics["step_response"] = {k: v for k, v in sr.items() if k not in ("t", "zmp")}
    figs = {
        "fig5.png": plot_step_response(
            sr["t"],
            sr["zmp"],
            nmp_time=sr["nmp_time_s"],
            nmp_time_discrete=sr["nmp_time_discrete_s"],
            title=f"Fig. 5: cart-table ZMP step response, zc = {params.model_zc} m",
        ),
    }
    four = [
        "paper/epsac/unconstrained",
        "paper/robust/unconstrained",
        "paper/epsac/constrained",
        "paper/robust/constrained",
    ]
    nom = [traces[f"{k}/nominal"] for k in four]
    K = len(nom[0].zmp_reference) if n_samples is None else min(n_samples, traj.n_samples)
    t_all, ref_all, bnd_all = traj.t[:K], traj.zmp_reference[:K], traj.zmp_bounds[:K]
    figs["fig6.png"] = plot_control_effort(
        nom, title="Fig. 6: control effort, zc = 0.41 m, Nu = 10 (paper configurations)"
    )
    figs["fig7.png"] = plot_zmp_responses(
        nom,
        t=t_all,
        zmp_reference=ref_all,
        zmp_bounds=bnd_all,
        title="Fig. 7: ZMP responses, Nu = 10, nominal plant",
    )
    figs["fig8.png"] = plot_zmp_errors(nom, title="Fig. 8: ZMP errors, Nu = 10, nominal plant")
    rob = built["paper/robust/unconstrained"].controllers[0]
    figs["fig9.png"] = plot_singular_values(
        {
            "EPSAC sigma (G)": rob.singular_values,
            "Robust EPSAC sigma_C (eq. 12 map)": rob.robust_singular_values,
        },
        title="Fig. 9: singular values of G, N2 = 400, Nu = 10",
    )
    mm = lambda names: [traces[f"{k}/mismatch"] for k in names]  # noqa: E731
    figs["fig10.png"] = plot_zmp_responses(
        mm(["paper/epsac/unconstrained", "paper/epsac/constrained"]),
        t=t_all,
        zmp_reference=ref_all,
        zmp_bounds=bnd_all,
        title="Fig. 10: EPSAC, plant zc = 0.38 m (model 0.41 m)",
    )
    figs["fig11.png"] = plot_zmp_responses(
        mm(["paper/robust/unconstrained", "paper/robust/constrained"]),
        t=t_all,
        zmp_reference=ref_all,
        zmp_bounds=bnd_all,
        title="Fig. 11: Robust EPSAC, plant zc = 0.38 m (model 0.41 m)",
    )
    figs["fig12.png"] = plot_zmp_errors(
        mm(
            [
                "paper/robust/unconstrained",
                "paper/robust/constrained",
                "paper/robust/constrained/soft-0.03",
            ]
        ),
        title="Fig. 12: Robust EPSAC errors, plant zc = 0.38 m",
    )
    best = [
        "preview",
        "combo/feedforward+bounds+eq16",
        "combo/robust/feedforward+bounds+eq16",
        "combo/blocking+bounds-0.5s+eq16",
    ]
    bt = [traces[f"{k}/{p}"] for p in PLANTS for k in best]
    bt = [
        WalkingTrace(f"{tr.label} ({p})", tr.t, tr.zmp, tr.zmp_reference, tr.jerk, tr.diverged)
        for tr, p in zip(bt, [p for p in PLANTS for _ in best], strict=True)
    ]
    figs["fig_best.png"] = plot_zmp_errors(
        bt,
        band=None,
        ylim=0.03,
        title="Tracking configurations vs preview control (nominal and zc = 0.38 m)",
    )
    b = results["combo/feedforward+bounds+eq16/nominal"]
    figs["top_view.png"] = plot_gait_top_view(
        plan,
        Ts=params.Ts,
        zmp=b.zmp,
        com=b.com,
        title="combo/feedforward+bounds+eq16, nominal plant: footsteps, support polygons, ZMP, COM",
    )
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=110)
    metrics = _clean(metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    return metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated time [s] (default: the whole plan)"
    )
    parser.add_argument("--smoke", action="store_true", help="short run for CI (0.3 s)")
    args = parser.parse_args(argv)
    duration = 0.3 if args.smoke else args.duration
    if duration is not None and not duration >= 0.1:
        parser.error(f"--duration must be at least 0.1 s (got {duration})")
    n = None if duration is None else int(round(duration / ct.PARAMS.Ts))
    metrics = run(args.out, n)
    for key, m in metrics.items():
        if "zmp_rms_m" in m:
            rms, out = m["zmp_rms_m"] * 1e3, m["support_violation_max_m"] * 1e3
            med = m.get("step_median_ms", float("nan"))
            print(
                f"{key:55s} rms={rms:8.2f} mm  out={out:7.2f} mm"
                f"  diverged={m.get('diverged')}  median={med:.3f} ms"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
