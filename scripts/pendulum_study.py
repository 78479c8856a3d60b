"""The inverted-pendulum study of the paper (Figs. 2-4): EPSAC vs Robust EPSAC.

Usage::

    python scripts/pendulum_study.py --out DIR [--duration 10] [--smoke]

Writes ``DIR/fig2.png`` (nominal plant), ``DIR/fig3.png`` (singular values, Nu = 5),
``DIR/fig4.png`` (robustness test: M 0.9 kg, m 0.6 kg, l 0.4 m in the plant) and
``DIR/metrics.json``, keyed ``"<controller>/Nu=<Nu>/<plant>"`` (plus variants suffixed
``/outputs=cart`` and ``/structure=independent``). Every run: nonlinear plant, controller on
the linearised nominal model, realigned structure unless the key says otherwise.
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

from robust_mpc import simulate
from robust_mpc.problems import inverted_pendulum as ip
from robust_mpc.viz.pendulum_plots import PendulumRun, plot_pendulum_runs, plot_singular_values


def _clean(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return obj


def run(out: Path, duration: float) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    scenario = ip.StudyScenario(duration=duration)
    W = ip.reference(scenario)[: scenario.steps]
    box = ip.uncertainty_set()
    metrics: dict[str, Any] = {}
    runs: dict[str, PendulumRun] = {}
    ctrl: dict[str, Any] = {}

    def one(
        key: str,
        label: str,
        kind: str,
        Nu: int,
        plant_kind: str,
        *,
        use_box: bool = False,
        outputs: str = "centre",
        structure: str = "realigned",
    ) -> None:
        # qpOASES returns points violating the bounds on the badly scaled "cart" problem
        # (see docs/robust_epsac.md): those runs use DAQP
        solver = "daqp" if outputs == "cart" else "qpoases"
        c = ip.controller(
            kind,
            Nu,
            uncertainty=box if use_box else None,
            outputs=outputs,
            structure=structure,
            solver=solver,
            on_failure="fallback",
            on_infeasible="fallback",
        )
        res = simulate(c, ip.plant(plant_kind, outputs=outputs), steps=scenario.steps, setpoint=W)
        m = ip.run_metrics(res, scenario, c)
        m.update(
            {
                "controller": label,
                "Nu": Nu,
                "plant": plant_kind,
                "outputs": outputs,
                "solver": solver,
            }
        )
        metrics[key] = m
        runs[key] = PendulumRun(
            f"{label} Nu={Nu}", np.asarray(res.t) + ip.TS, res.x[1:, 0], res.x[1:, 2], res.u[:, 0]
        )
        ctrl[key] = c

    for plant_kind in ("nominal", "mismatch"):
        for label, kind, Nu, use_box in ip.STUDY_CONTROLLERS:
            one(f"{label}/Nu={Nu}/{plant_kind}", label, kind, Nu, plant_kind, use_box=use_box)
    # documented alternatives: the literal outputs [x, phi], and the independent model
    for label, kind, Nu, _ in ip.STUDY_CONTROLLERS[:3]:
        one(f"{label}/Nu={Nu}/nominal/outputs=cart", label, kind, Nu, "nominal", outputs="cart")
        one(
            f"{label}/Nu={Nu}/mismatch/structure=independent",
            label,
            kind,
            Nu,
            "mismatch",
            structure="independent",
        )

    t = np.arange(scenario.steps) * ip.TS
    sp = (t, W[:, 0])
    main = ["epsac/Nu=1/{p}", "epsac/Nu=5/{p}", "robust/Nu=5/{p}"]
    plot_pendulum_runs(
        [runs[k.format(p="nominal")] for k in main],
        out / "fig2.png",
        setpoint=sp,
        u_limit=ip.U_MAX,
        title="Fig. 2: nominal plant (Table 1), N2 = 10, realigned model",
    )
    plot_pendulum_runs(
        [runs[k.format(p="mismatch")] for k in main + ["robust-box/Nu=5/{p}"]],
        out / "fig4.png",
        setpoint=sp,
        u_limit=ip.U_MAX,
        title="Fig. 4: robustness test (plant M 0.9 kg, m 0.6 kg, l 0.4 m; model Table 1)",
    )
    r = ctrl["robust/Nu=5/nominal"]
    rb = ctrl["robust-box/Nu=5/nominal"]
    plot_singular_values(
        {
            "EPSAC sigma (nominal G)": r.singular_values,
            "Robust EPSAC sigma_C (map)": r.robust_singular_values,
            "Robust EPSAC sigma_C (box hypersphere)": rb.robust_singular_values,
        },
        out / "fig3.png",
        sets={"box vertices sigma": rb.uncertainty_singular_values},
        title="Fig. 3: singular values, N2 = 10, Nu = 5",
    )
    metrics = _clean(metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    return metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--duration", type=float, default=ip.StudyScenario().duration, help="simulated time [s]"
    )
    parser.add_argument("--smoke", action="store_true", help="short run for CI (1 s)")
    args = parser.parse_args(argv)
    duration = 1.0 if args.smoke else args.duration
    if not duration > 0.2:
        parser.error(f"--duration must exceed 0.2 s (got {duration})")
    metrics = run(args.out, duration)
    for key, m in metrics.items():
        print(
            f"{key:45s} settle={m['settling_time_s']} upright={m['upright']} "
            f"TV={m['total_variation_u_N']:.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
