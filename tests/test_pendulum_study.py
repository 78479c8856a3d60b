"""Smoke run of scripts/pendulum_study.py (short horizon) and its outputs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).parent.parent / "scripts" / "pendulum_study.py"
KEYS = {
    "settling_time_s",
    "overshoot_pct",
    "iae_cart_m_s",
    "peak_abs_u_N",
    "peak_abs_du_N",
    "total_variation_u_N",
    "u_violations",
    "du_violations",
    "upright",
    "singular_values",
    "condition_number",
    "robust_singular_values",
    "robust_condition_number",
    "structure",
}


def test_study_smoke(tmp_path):
    spec = importlib.util.spec_from_file_location("pendulum_study", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--smoke"]) == 0
    for name in ("fig2.png", "fig3.png", "fig4.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for ctrl in ("epsac/Nu=1", "epsac/Nu=5", "robust/Nu=5", "robust-box/Nu=5"):
        for plant in ("nominal", "mismatch"):
            entry = metrics[f"{ctrl}/{plant}"]
            assert KEYS <= set(entry), KEYS - set(entry)
            assert entry["u_violations"] == 0 and entry["du_violations"] == 0
    assert len(metrics["robust/Nu=5/nominal"]["robust_singular_values"]) == 5
    assert metrics["epsac/Nu=5/nominal"]["robust_singular_values"] is None
