"""Random pushes on random gaits, for settings compared on cases drawn after the choice.

Each case draws (Python's ``random.Random(seed)``, in this order) a gait of ``GAITS``, the
push direction in 0-360 deg, a gait phase, the footstep of that phase in 5-11, the ball's
speed in ``--speed LO HI`` and the height of the hit, and runs the physics walk
(``robust_mpc.problems.coman_walk``) once per ``--config`` in a process pool. It prints
how many walks each setting survives, a Markdown table of the cases where they differ or
fall, and writes JSON::

    python scripts/random_push_study.py --out bench_out/random --seed 2027
    python scripts/random_push_study.py --out D --seed 2028 --speed 12 17 \\
        --config default --config no-timing:adaptation.timing=false

A ``--config`` is ``LABEL`` or ``LABEL:key=value,key=value`` with spec fields by dotted
name (values read as JSON: ``false``, ``0.05``, ...; else as text).
"""

from __future__ import annotations

import argparse
import json
import os
import random
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

#: the gaits drawn from (spec values; the first is the default gait)
GAITS: tuple[dict[str, Any], ...] = (
    {},
    {"gait.step_length": 0.2, "gait.step_cycle": 0.7, "gait.double_support_fraction": 0.2},
    {"gait.step_length": 0.28, "gait.step_cycle": 0.6, "gait.double_support_fraction": 0.3},
    {"gait.step_length": 0.15, "gait.step_cycle": 0.5, "gait.double_support_fraction": 0.25},
)
PHASES = ("double-support", "early-single", "mid-single", "late-single")
HEIGHTS = (0.6, 0.75)


def draw_cases(seed: int, n: int, speed: tuple[float, float]) -> list[tuple[int, dict[str, Any]]]:
    """``n`` cases: the index of the gait in ``GAITS`` and the spec values (the projectile
    push of the walk spec)."""
    rng = random.Random(seed)
    cases = []
    for _ in range(n):
        gait = rng.randrange(len(GAITS))
        cases.append(
            (
                gait,
                {
                    **GAITS[gait],
                    "push.direction_deg": round(rng.uniform(0.0, 360.0), 1),
                    "push.phase": rng.choice(PHASES),
                    "push.step": rng.randint(5, 11),
                    "push.speed": round(rng.uniform(*speed), 2),
                    "push.height": rng.choice(HEIGHTS),
                },
            )
        )
    return cases


def parse_config(text: str) -> tuple[str, dict[str, Any]]:
    """``LABEL[:key=value,...]`` -> ``(label, values)``."""
    label, _, rest = text.partition(":")
    if not label:
        raise argparse.ArgumentTypeError(f"a config needs a label (got {text!r})")
    values: dict[str, Any] = {}
    for item in filter(None, rest.split(",")):
        key, eq, raw = item.partition("=")
        if not eq or not key:
            raise argparse.ArgumentTypeError(f"expected key=value in {text!r} (got {item!r})")
        try:
            values[key] = json.loads(raw)
        except json.JSONDecodeError:
            values[key] = raw
    return label, values


def run_case(job: tuple[int, str, dict[str, Any]]) -> dict[str, Any]:
    """One walk: the case's index, the config's label, whether it fell and when."""
    index, label, values = job
    from robust_mpc.problems import coman_walk as cw

    log, _, _ = cw.run(cw.resolved(cw.DEFAULT.with_values(values)))
    return {"case": index, "config": label, "fallen": bool(log.fallen), "fall_time": log.fall_time}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=2027)
    ap.add_argument("--n", type=int, default=32, help="number of cases (default 32)")
    ap.add_argument("--speed", type=float, nargs=2, default=(9.0, 13.0), metavar=("LO", "HI"))
    ap.add_argument("--config", type=parse_config, action="append", default=None)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    if a.n < 1:
        ap.error(f"--n must be >= 1 (got {a.n})")
    lo, hi = a.speed
    if not 0.0 < lo <= hi:
        ap.error(f"--speed needs 0 < LO <= HI [m/s] (got {lo} {hi})")
    configs = a.config or [("default", {})]
    labels = [label for label, _ in configs]
    if len(set(labels)) != len(labels):
        ap.error(f"config labels must differ (got {labels})")
    from robust_mpc.problems import coman_walk as cw

    cases = draw_cases(a.seed, a.n, (lo, hi))
    for _, values in configs:  # a misspelled field fails here, before any walk
        cw.DEFAULT.with_values({**cases[0][1], **values})
    jobs = [
        (i, label, {**case, **values})
        for i, (_, case) in enumerate(cases)
        for label, values in configs
    ]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        rows = list(pool.map(run_case, jobs))
    a.out.mkdir(parents=True, exist_ok=True)
    result = {
        "seed": a.seed,
        "speed": [lo, hi],
        "cases": [{"gait": g, **v} for g, v in cases],
        "configs": dict(configs),
        "runs": rows,
    }
    (a.out / "random_push_study.json").write_text(json.dumps(result, indent=1))
    by = {(r["case"], r["config"]): r for r in rows}
    for label in labels:
        walked = sum(not by[(i, label)]["fallen"] for i in range(a.n))
        print(f"{label}: {walked} of {a.n} walk")
    head = ["case", "direction [deg]", "phase", "footstep", "speed [m/s]", "height [m]", "gait"]
    print("\n| " + " | ".join(head + labels) + " |")
    print("| --- " * (len(head) + len(labels)) + "|")
    for i, (gait, case) in enumerate(cases):
        out = [by[(i, label)] for label in labels]
        if all(not r["fallen"] for r in out):
            continue
        cells = ["walks" if not r["fallen"] else f"falls at {r['fall_time']:.2f} s" for r in out]
        print(
            f"| {i} | {case['push.direction_deg']} | {case['push.phase']} | {case['push.step']} | "
            f"{case['push.speed']} | {case['push.height']} | {gait} | " + " | ".join(cells) + " |"
        )


if __name__ == "__main__":
    main()
