"""Smoke runs of scripts/walking_study.py and scripts/bench_walking.py."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from robust_mpc.problems import cart_table as ct

SCRIPTS = Path(__file__).parent.parent / "scripts"
KEYS = {
    "zmp_rms_m",
    "zmp_max_error_m",
    "support_violation_max_m",
    "jerk_peak",
    "com_final_x_m",
    "diverged",
    "step_median_ms",
    "step_p99_ms",
}


def _load(name):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_study_smoke(tmp_path):
    assert _load("walking_study").main(["--out", str(tmp_path), "--smoke"]) == 0
    for i in range(5, 13):
        assert (tmp_path / f"fig{i}.png").stat().st_size > 10_000
    assert (tmp_path / "top_view.png").stat().st_size > 10_000
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for plant in ("nominal", "mismatch"):
        for key in ["preview"] + [c.name for c in ct.CONFIGURATIONS]:
            entry = metrics[f"{key}/{plant}"]
            assert KEYS <= set(entry), KEYS - set(entry)
    sr = metrics["step_response"]
    assert sr["nmp_time_s"] == pytest.approx(0.5010, abs=1e-3)
    assert abs(sr["nmp_time_discrete_s"] - sr["nmp_time_s"]) <= 0.005
    assert len(metrics["paper/robust/unconstrained/nominal"]["robust_singular_values"]) == 10


def test_study_rejects_a_tiny_duration(tmp_path):
    with pytest.raises(SystemExit):
        _load("walking_study").main(["--out", str(tmp_path), "--duration", "0.01"])
