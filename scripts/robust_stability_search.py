"""How often does Robust EPSAC's conditioning destabilise a loop that plain EPSAC holds?

Random second-order plants (gain, natural frequency, damping, half of them with a
right-half-plane zero), Ts = 0.5 s, an uncertainty set of three gain-scaled copies, random
``N2`` in 5..29 and ``Nu`` in 2..7. For each problem the closed-loop poles of the
unconstrained laws of Robust EPSAC and plain EPSAC are computed on the nominal model and on
each member of the set (:mod:`robust_mpc.stability`). A problem counts when some loop is
unstable with Robust EPSAC and stable with plain EPSAC.

    python scripts/robust_stability_search.py [--problems 300] [--seed 1] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from robust_mpc import Epsac, LinearModel, RobustEpsac
from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.stability import closed_loop_poles


def _problem(rng: np.random.Generator) -> tuple[list[float], list[float], list[float], int, int]:
    wn, zeta, gain = rng.uniform(0.2, 2.0), rng.uniform(0.05, 1.0), rng.uniform(0.5, 3.0)
    num = [gain * wn**2]
    den = [1.0, 2.0 * zeta * wn, wn**2]
    if rng.random() < 0.5:  # a right-half-plane zero
        num = [-gain * wn**2 * rng.uniform(0.5, 3.0), gain * wn**2]
    scales = rng.uniform(0.3, 3.0, size=3).tolist()
    N2 = int(rng.integers(5, 30))
    Nu = int(rng.integers(2, min(N2, 8)))
    return num, den, scales, N2, Nu


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    counted = destabilised = nominal = 0
    for _ in range(args.problems):
        num, den, scales, N2, Nu = _problem(rng)
        model = LinearModel.from_transfer_function(num, den, Ts=0.5)
        members = [
            LinearModel.from_transfer_function([c * x for x in num], den, Ts=0.5) for c in scales
        ]
        try:
            robust = RobustEpsac(model, N2, Nu, uncertainty=members, stability_check="off")
        except ProblemDefinitionError:  # e.g. a zero first coefficient for the eq. 12 profile
            continue
        plain = Epsac(model, N2, Nu)
        counted += 1
        hit = False
        for plant in [None, *members]:
            bad = not closed_loop_poles(robust, plant).stable
            if bad and closed_loop_poles(plain, plant).stable:
                hit = True
                nominal += plant is None
        destabilised += hit
    out = {
        "problems": counted,
        "destabilised": destabilised,
        "destabilised_nominal_loop": nominal,
        "seed": args.seed,
    }
    print(
        f"{destabilised} of {counted} problems have a loop that Robust EPSAC destabilises "
        f"and plain EPSAC holds ({nominal} of them on the nominal model)"
    )
    if args.out is not None:
        args.out.write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
