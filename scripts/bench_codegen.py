"""Per-step time of the generated C step against ``Epsac.step`` in Python.

Two problems: a first-order SISO plant (N2 = 10, Nu = 2) and the cart-table of the walking
controller (3 states, Ts = 5 ms, N2 = 100, Nu = 5), both with input and rate bounds,
tracking a square-wave set-point. For each variant (unconstrained law with clipping; the
constrained QP with DAQP and with qrqp) the step is generated and compiled with a C main
that runs the closed loop and times every step (``clock_gettime``); the same loop runs in
Python with the controller's own back-end (qpOASES). The inputs of the two loops are
compared (largest difference printed). Prints median and p99 per step, writes JSON.

    python scripts/bench_codegen.py --steps 4000 --out bench_codegen.json
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import robust_mpc
from robust_mpc import Epsac, LinearModel
from robust_mpc.codegen import controller_state, step_function

MAIN = r"""
#include <stdio.h>
#include <string.h>
#include <time.h>
#include "@NAME@.h"
#define NX @NX@
#define NS @NS@
#define N2 @N2@
static const double A[NX * NX] = {@A@}, B[NX] = {@B@}, C[NX] = {@C@};
int main(void) {
  const casadi_real *arg[@NAME@_SZ_ARG];
  casadi_real *res[@NAME@_SZ_RES];
  casadi_int iw[@NAME@_SZ_IW];
  casadi_real work[@NAME@_SZ_W];
  casadi_real y, w[N2], s[NS] = {0}, s_next[NS], u = 0, viol = 0, x[NX] = {0}, xn[NX];
  struct timespec t0, t1;
  int k, i, j, mem = @NAME@_checkout();
  for (k = 0; k < @STEPS@; ++k) {
    for (y = 0, i = 0; i < NX; ++i) y += C[i] * x[i];
    for (j = 0; j < N2; ++j) w[j] = (k / @PERIOD@) % 2 ? @W@ : -@W@;
    arg[0] = &y; arg[1] = w; arg[2] = s;
    res[0] = &u; res[1] = s_next; res[2] = &viol;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (@NAME@(arg, res, iw, work, mem)) {
      printf("failed %d\n", k);
      return 0;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    memcpy(s, s_next, sizeof s);
    printf("%.17g %ld\n", u, (t1.tv_sec - t0.tv_sec) * 1000000000L + (t1.tv_nsec - t0.tv_nsec));
    for (i = 0; i < NX; ++i) {
      for (xn[i] = B[i] * u, j = 0; j < NX; ++j) xn[i] += A[i * NX + j] * x[j];
    }
    memcpy(x, xn, sizeof x);
  }
  @NAME@_release(mem);
  return 0;
}
"""


def problems() -> dict[str, tuple[LinearModel, dict, float, int]]:
    zc, g = 0.41, 9.81
    cart = LinearModel.from_continuous(
        [[0, 1, 0], [0, 0, 1], [0, 0, 0]], [[0], [0], [1]], [[1, 0, -zc / g]], Ts=0.005
    )
    first = LinearModel([[0.9]], [[0.2]], [[1.0]], Ts=0.1)
    return {
        "first-order N2=10 Nu=2": (
            first,
            dict(N2=10, Nu=2, u_min=-1.0, u_max=1.0, du_max=0.5),
            1.5,
            50,
        ),
        "cart-table N2=100 Nu=5": (
            cart,
            dict(N2=100, Nu=5, u_min=-30.0, u_max=30.0, du_min=-5.0, du_max=5.0),
            0.05,
            200,
        ),
    }


def c_loop(ctrl: Epsac, backend: str | None, name: str, steps: int, w: float, period: int):
    sf = step_function(ctrl, backend=backend, name=name)
    m = ctrl.model
    subs = {
        "@NAME@": name,
        "@NX@": str(m.nx),
        "@NS@": str(sf.n_state),
        "@N2@": str(ctrl.N2),
        "@A@": ", ".join(repr(float(a)) for a in np.asarray(m.A).ravel()),
        "@B@": ", ".join(repr(float(b)) for b in np.asarray(m.B).ravel()),
        "@C@": ", ".join(repr(float(c)) for c in np.asarray(m.C).ravel()),
        "@STEPS@": str(steps),
        "@PERIOD@": str(period),
        "@W@": repr(float(w)),
    }
    src = MAIN
    for key, val in subs.items():
        src = src.replace(key, val)
    with tempfile.TemporaryDirectory() as tmp:
        main = Path(tmp) / "main.c"
        main.write_text(src)
        exe = sf.compile_program(tmp, [main], output="loop")
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    failed = lines[-1].split()[1] if lines and lines[-1].startswith("failed") else None
    rows = lines[:-1] if failed is not None else lines
    table = np.array([line.split() for line in rows], dtype=float).reshape(len(rows), 2)
    return table[:, 0], table[:, 1] * 1e-9, None if failed is None else int(failed)


def py_loop(ctrl: Epsac, steps: int, w: float, period: int):
    m = ctrl.model
    ctrl.reset()
    assert not controller_state(ctrl).any()
    x = np.zeros(m.nx)
    us, ts = [], []
    for k in range(steps):
        y = m.output(x)
        wk = np.full((ctrl.N2, 1), w if (k // period) % 2 else -w)
        t0 = time.perf_counter()
        u = ctrl.step(y, wk).u
        ts.append(time.perf_counter() - t0)
        us.append(u[0])
        x = m.step(x, u)
    return np.array(us), np.array(ts)


def stats(ts: np.ndarray, warmup: int = 20) -> dict[str, float]:
    t = ts[warmup:]
    return {"median_us": float(np.median(t) * 1e6), "p99_us": float(np.percentile(t, 99) * 1e6)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    report: dict = {
        "robust_mpc": robust_mpc.__version__,
        "machine": platform.platform(),
        "steps": args.steps,
        "results": {},
    }
    for label, (model, kw, w, period) in problems().items():
        for mode, backend in (("clipping", None), ("constrained", "daqp"), ("constrained", "qrqp")):
            ctrl = Epsac(model, mode=mode, **kw)
            tag = f"{mode}/{backend or 'law'}"
            u_c, t_c, failed = c_loop(ctrl, backend, "bench_step", args.steps, w, period)
            u_py, t_py = py_loop(ctrl, args.steps, w, period)
            if failed is not None:
                report["results"][f"{label} {tag}"] = {"failed_at_step": failed}
                print(f"{label:24s} {tag:22s} the C step failed at step {failed}")
                continue
            row = {
                "C": stats(t_c),
                "python": stats(t_py),
                "max_input_difference": float(np.max(np.abs(u_c - u_py))),
            }
            row["speedup_median"] = row["python"]["median_us"] / row["C"]["median_us"]
            report["results"][f"{label} {tag}"] = row
            print(
                f"{label:24s} {tag:22s} C {row['C']['median_us']:8.2f} us "
                f"(p99 {row['C']['p99_us']:8.2f})  Python {row['python']['median_us']:8.1f} us "
                f"(p99 {row['python']['p99_us']:8.1f})  x{row['speedup_median']:6.0f}  "
                f"max |du| {row['max_input_difference']:.1e}"
            )
    if args.out:
        args.out.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
