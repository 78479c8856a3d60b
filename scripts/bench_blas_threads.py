"""BLAS threads and the small dense linear algebra of a step, under load.

Starts ``--load`` busy processes (plain Python loops; default 2: both cores of the
project's machine), then
measures, each in a fresh process:

* a 250x50 ``numpy.linalg.pinv`` and a 50x50 Cholesky solve with the default OpenBLAS
  threads and with one thread (``threadpoolctl``);
* NEPSAC steps on the cart-pole of ``problems/cart_pole.py`` with the controller's own
  limit (``robust_mpc.blas``, one BLAS thread during a step: the default), without it
  (``set_step_blas_threads(None)``) and with ``OPENBLAS_NUM_THREADS=1`` for the process.

Prints medians and p95 [ms] and writes JSON::

    python scripts/bench_blas_threads.py --out bench_out/blas_threads.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, sys, time, warnings
import numpy as np
mode = sys.argv[1]
out = {}
if mode == "linalg":
    from threadpoolctl import threadpool_limits
    import scipy.linalg as sl
    rng = np.random.default_rng(0)
    A = rng.standard_normal((250, 50))
    H = A.T @ A + 1e-2 * np.eye(50)
    def t(f, n=200):
        f(); ts = []
        for _ in range(n):
            t0 = time.perf_counter(); f(); ts.append(time.perf_counter() - t0)
        return ts
    for name, f in (("pinv_250x50", lambda: np.linalg.pinv(A)),
                    ("cholesky_50", lambda: sl.cho_solve(sl.cho_factor(H), A.T))):
        out[name + "_default"] = t(f)
        with threadpool_limits(1):
            out[name + "_1thread"] = t(f)
else:
    from robust_mpc.blas import set_step_blas_threads
    from robust_mpc.problems import cart_pole as cp
    if mode == "nepsac_unlimited":
        set_step_blas_threads(None)
    warnings.simplefilter("ignore")
    loop = cp.run_closed_loop(cp.epsac_policy(cp.controller("nepsac", nepsac_tol=1e-4)),
                              scenario=cp.Scenario(steps=150))
    out[mode] = loop.times.tolist()
print(json.dumps(out))
"""


def _busy(stop) -> None:  # pragma: no cover - a load generator
    x = 0
    while not stop.is_set():  # one core busy in plain Python
        for _ in range(100_000):
            x += 1


def _child(mode: str, env: dict[str, str]) -> dict[str, list[float]]:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, mode], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench_out") / "blas_threads.json")
    ap.add_argument("--load", type=int, default=2, help="busy processes (0: no load)")
    args = ap.parse_args(argv)
    if args.load < 0:
        ap.error(f"--load must be >= 0 (got {args.load})")
    stop = mp.Event()
    workers = [mp.Process(target=_busy, args=(stop,), daemon=True) for _ in range(args.load)]
    for w in workers:
        w.start()
    time.sleep(1.0)
    base_env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    one = {**base_env, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    results: dict[str, list[float]] = {}
    try:
        results.update(_child("linalg", base_env))
        results.update(_child("nepsac_limited", base_env))
        results.update(_child("nepsac_unlimited", base_env))
        env_one = _child("nepsac_limited", one)
        results["nepsac_env_1thread"] = env_one["nepsac_limited"]
    finally:
        stop.set()
        for w in workers:
            w.join(timeout=5)
    import numpy as np

    summary = {}
    for name, ts in results.items():
        t = np.asarray(ts) * 1e3
        summary[name] = {"median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95))}
        med, p95 = summary[name]["median_ms"], summary[name]["p95_ms"]
        print(f"{name:24s} median {med:8.3f} ms  p95 {p95:8.3f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"load_processes": args.load, "summary": summary}, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
