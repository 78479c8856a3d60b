"""The dead-time examples of docs/delays.md: figures and metrics.

Usage::

    python scripts/delay_examples.py [--out docs/figures] [--json metrics.json]

Writes ``delay_steps.png`` (the exact discretisation of a first-order lag with 2.5 s and
3 s of dead time against the continuous step response), ``delay_fopdt.png`` (EPSAC on the
first-order process with dead time, its model with and without the dead time) and
``delay_wood_berry.png`` (the Wood-Berry column: top-composition set-point change with input
bounds), and prints the metrics of both runs (per-step time: median and p99 of the
controller's step, machine-dependent).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from robust_mpc import LinearModel
from robust_mpc.problems import fopdt, wood_berry

DPI = 90


def figure_steps(path: Path) -> dict[str, Any]:
    """The delayed models' samples on the continuous step ``K (1 - e^-(t-theta)/tau)``."""
    t_fine = np.linspace(0.0, 20.0, 801)
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    err = {}
    for theta, colour in ((2.5, "C0"), (3.0, "C1")):
        m = LinearModel.from_transfer_function([fopdt.K], [fopdt.TAU, 1.0], Ts=1.0, delay=theta)
        g = np.concatenate([[0.0], m.step_response(20).ravel()])
        t = np.arange(21.0)
        cont = np.where(t_fine > theta, fopdt.K * (1 - np.exp(-(t_fine - theta) / fopdt.TAU)), 0)
        exact = np.where(t > theta, fopdt.K * (1 - np.exp(-(t - theta) / fopdt.TAU)), 0)
        err[f"theta={theta}"] = float(np.abs(g - exact).max())
        ax.plot(t_fine, cont, color=colour, lw=1, label=f"continuous, theta = {theta} s")
        ax.plot(t, g, "o", color=colour, ms=4, label=f"model samples, delay = {m.delay[0, 0]:g}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("step response")
    ax.set_title("Exact ZOH of the dead time (Ts = 1 s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return {"max_abs_error": err}


def figure_fopdt(path: Path) -> dict[str, Any]:
    runs = {flag: fopdt.run(delay_in_model=flag) for flag in (True, False)}
    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for flag, run in runs.items():
        label = "model with its dead time" if flag else "model without its dead time"
        ax_y.plot(run.t, run.y[:, 0], lw=1.5 if flag else 1.0, label=label)
        ax_u.step(run.t, run.u[:, 0], where="post", lw=1.5 if flag else 1.0, label=label)
    run = runs[True]
    ax_y.step(run.t, run.w[:, 0], "k--", where="post", lw=0.8, label="set-point")
    ax_y.set_ylabel("y")
    ax_u.set_ylabel("u")
    ax_u.set_xlabel("t [s]")
    ax_y.set_title("EPSAC on 2 e^(-3 s) / (10 s + 1), Ts = 1 s, N2 = 8, Nu = 1")
    for ax in (ax_y, ax_u):
        ax.grid(alpha=0.3)
    ax_y.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return {("with_delay" if k else "without_delay"): fopdt.metrics(r) for k, r in runs.items()}


def figure_wood_berry(path: Path) -> dict[str, Any]:
    run = wood_berry.run()
    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    for i, name in enumerate(wood_berry.OUTPUTS):
        ax_y.plot(run.t, run.y[:, i], label=f"y{i + 1} {name}")
        ax_y.step(run.t, run.w[:, i], f"C{i}--", where="post", lw=0.8)
    for j, name in enumerate(wood_berry.INPUTS):
        ax_u.step(run.t, run.u[:, j], where="post", label=f"u{j + 1} {name}")
    for b in wood_berry.U_MAX:
        ax_u.axhline(b, color="k", lw=0.8, ls=":")
        ax_u.axhline(-b, color="k", lw=0.8, ls=":")
    ax_y.set_ylabel("composition [mol %]")
    ax_u.set_ylabel("flow [lb/min]")
    ax_u.set_xlabel("t [min]")
    ax_y.set_title("Wood-Berry column: EPSAC, N2 = 30, Nu = 3, |u| <= 0.2 lb/min")
    for ax in (ax_y, ax_u):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax_y.set_xlim(0, 80)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return wood_berry.metrics(run)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--json", type=Path, default=None, help="also write the metrics here")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    metrics = {
        "steps": figure_steps(args.out / "delay_steps.png"),
        "fopdt": figure_fopdt(args.out / "delay_fopdt.png"),
        "wood_berry": figure_wood_berry(args.out / "delay_wood_berry.png"),
    }
    text = json.dumps(metrics, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text)
    return metrics


if __name__ == "__main__":
    main()
