"""Benchmark and tracking figures of Kajita's ZMP preview control on a straight walk.

    python scripts/bench_preview.py [--steps 10] [--repeat 5] [--json out.json]

Plan: 10 steps of 0.25 m, 0.6 s cycle (25 % double support), step width 0.15 m,
Ts = 5 ms; design zc = 0.41 m, Qe = 1, R = 1e-6, 1.6 s preview. Prints, for the nominal
plant (zc = 0.41 m) and the mismatched one (0.38 m), the ZMP RMS and max error, the
support-polygon margin, and the per-step time (median and p99 over all steps of all repeats)
of the bare law (``PreviewController.step``) and of the preview generator
(``CartTableGenerator(kind="preview").jerk``, what the closed loop
:func:`robust_mpc.walking.loop.simulate` times), then writes the figures to JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from robust_mpc.walking.gait import GaitTiming, walking_plan
from robust_mpc.walking.generator import CartTableGenerator
from robust_mpc.walking.loop import simulate
from robust_mpc.walking.preview import PreviewController, design_preview_controller


def _generator() -> CartTableGenerator:
    return CartTableGenerator(
        0.41, 0.005, kind="preview", saturation="none", Qe=1.0, R=1e-6, preview_time=1.6
    )


def time_controller_steps(gains, ref: np.ndarray, repeat: int) -> np.ndarray:
    """Per-step wall time [s] of :meth:`PreviewController.step` (both axes) in closed loop."""
    m = gains.model
    NL = gains.NL
    padded = np.vstack([ref, np.repeat(ref[-1:], NL + 1, axis=0)])
    AdT, b = m.Ad.T, m.Bd[:, 0]
    out = []
    for _ in range(repeat):
        ctrl = PreviewController(gains, n_axes=2)
        X = np.zeros((2, 3))
        X[:, 0] = ref[0]
        dt = np.empty(len(ref))
        for k in range(len(ref)):
            window = padded[k : k + NL + 1]
            z = m.zmp(X)
            t0 = time.perf_counter()
            u = ctrl.step(X, z, window)
            dt[k] = time.perf_counter() - t0
            X = X @ AdT + u[:, None] * b
        out.append(dt)
    return np.concatenate(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", type=Path, default=Path("bench_preview.json"))
    args = ap.parse_args()

    Ts = 0.005
    plan = walking_plan(
        args.steps, step_length=0.25, step_width=0.15, timing=GaitTiming(step_cycle=0.6)
    )
    traj = plan.sample(Ts)
    t0 = time.perf_counter()
    gains = design_preview_controller(0.41, Ts, Qe=1.0, R=1e-6, preview_time=1.6)
    t_design = time.perf_counter() - t0
    report: dict = {
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "processor": platform.processor() or platform.machine(),
        },
        "plan": {
            "n_steps": args.steps,
            "step_length": 0.25,
            "step_cycle": 0.6,
            "Ts": Ts,
            "samples": traj.n_samples,
            "duration_s": plan.duration,
        },
        "design": {"zc": 0.41, "Qe": 1.0, "R": 1e-6, "NL": gains.NL, "time_s": t_design},
        "tracking": {},
    }
    ref = traj.reference()
    for zc in (0.41, 0.38):
        res = simulate(_generator(), ref, plant_zc=zc)
        margin = -plan.support_violation(res.t, res.zmp).max()
        row = {
            "rms_mm": (1e3 * res.rms_error).round(3).tolist(),
            "max_mm": (1e3 * res.max_error).round(3).tolist(),
            "rms_norm_mm": round(1e3 * float(np.sqrt(np.mean(np.sum(res.error**2, axis=1)))), 3),
            "min_support_margin_mm": round(1e3 * float(margin), 3),
            "support_violation_samples": int(np.sum(plan.support_violation(res.t, res.zmp) > 0)),
        }
        report["tracking"][f"plant_zc_{zc}"] = row
        print(
            f"plant zc={zc}: ZMP error rms x/y = {row['rms_mm']} mm, max = {row['max_mm']} mm, "
            f"min margin to the support polygon = {row['min_support_margin_mm']} mm, "
            f"violations = {row['support_violation_samples']}"
        )
    dt = time_controller_steps(gains, traj.zmp_reference, args.repeat)
    gens = [_generator() for _ in range(args.repeat)]
    t0 = time.perf_counter()
    gen_dt = [simulate(gen, ref, plant_zc=0.41).step_time for gen in gens]
    loop = (time.perf_counter() - t0) / (args.repeat * traj.n_samples)
    g = np.concatenate(gen_dt)
    report["timing_us"] = {
        "step_median": 1e6 * float(np.median(dt)),
        "step_p99": 1e6 * float(np.percentile(dt, 99)),
        "generator_step_median": 1e6 * float(np.median(g)),
        "generator_step_p99": 1e6 * float(np.percentile(g, 99)),
        "loop_per_sample": 1e6 * loop,
        "n": int(dt.size),
    }
    t = report["timing_us"]
    print(
        f"PreviewController.step (x and y): median {t['step_median']:.2f} us, "
        f"p99 {t['step_p99']:.2f} us over {dt.size} steps; the preview generator's jerk(): "
        f"median {t['generator_step_median']:.2f} us, p99 {t['generator_step_p99']:.2f} us; "
        f"the closed loop {t['loop_per_sample']:.2f} us per sample (generator + plant + logs)"
    )
    args.json.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
