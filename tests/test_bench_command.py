"""``robust-mpc bench run|report|compare|list`` end to end (short cart-table walks)."""

from __future__ import annotations

import json

import pytest

from robust_mpc.cli import main


def test_bench_list_shows_the_shipped_scenarios(capsys):
    assert main(["bench", "list"]) == 0
    out = capsys.readouterr().out
    for stem in ("paper_epsac_constrained", "best_feedforward", "preview", "physics_paper_push"):
        assert stem in out


def test_bench_run_report_compare(tmp_path, capsys):
    scen = tmp_path / "mine.toml"
    scen.write_text("""
[scenario]
name = "mine"
[gait]
n_steps = 2
[controller]
type = "preview"
[sweep]
"plant.zc" = [0.41, 0.38]
""")
    a, b = tmp_path / "a", tmp_path / "b"
    assert (
        main(
            [
                "bench",
                "run",
                str(scen),
                "best_blocking",
                "--set",
                "gait.n_steps=2",
                "--out",
                str(a),
                "--serial",
                "--no-progress",
                "--report",
            ]
        )
        == 0
    )
    data = json.loads((a / "results.json").read_text())
    ids = [r["run_id"] for r in data["rows"]]
    assert ids == [
        "mine[plant.zc=0.41]",
        "mine[plant.zc=0.38]",
        "combo/blocking+bounds-0.5s+eq16[plant.zc=0.41]",
        "combo/blocking+bounds-0.5s+eq16[plant.zc=0.38]",
    ]
    assert all(r["status"] == "ok" and r["samples_planned"] == 591 for r in data["rows"])
    assert (
        (a / "results.csv").exists() and (a / "report.md").exists() and (a / "report.html").exists()
    )
    # the --set override replaced the sweep value, not only the base
    assert (
        main(
            [
                "bench",
                "run",
                str(scen),
                "--set",
                "plant.zc=0.40",
                "--out",
                str(b),
                "--serial",
                "--no-progress",
            ]
        )
        == 0
    )
    rows_b = json.loads((b / "results.json").read_text())["rows"]
    assert [r["run_id"] for r in rows_b] == ["mine"] and rows_b[0]["plant_zc_m"] == 0.40
    capsys.readouterr()
    assert main(["bench", "compare", str(a), str(a), "--out", str(tmp_path / "cmp.md")]) == 0
    out = capsys.readouterr().out
    assert "mine[plant.zc=0.41]" in out and "+0.0 %" in out
    assert (
        main(["bench", "report", str(a), "--baseline", str(a), "--out", str(tmp_path / "rep")]) == 0
    )
    assert "Against the baseline" in (tmp_path / "rep" / "report.md").read_text()


def test_bench_dry_run_and_errors(tmp_path, capsys):
    assert (
        main(["bench", "run", "paper_epsac_unconstrained", "--out", str(tmp_path), "--dry-run"])
        == 0
    )
    assert "2 runs" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\n[controller]\nNu = 0\n')
    assert main(["bench", "run", str(bad), "--out", str(tmp_path / "o"), "--serial"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "controller.Nu" in err
    assert main(["bench", "run", "paper_epsac_unconstraind", "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'paper_epsac_unconstrained'" in capsys.readouterr().err
    assert main(["bench", "run", "preview", "--set", "nodot=1", "--out", str(tmp_path / "o")]) == 2
    assert main(["bench", "report", str(tmp_path / "missing")]) == 2


@pytest.mark.physics
def test_physics_level_smoke(tmp_path):
    pytest.importorskip("mujoco")
    scen = tmp_path / "phys.toml"
    scen.write_text("""
[scenario]
name = "phys"
level = "physics"
[gait]
n_steps = 2
[controller]
type = "preview"
[simulation]
duration = 0.3
""")
    assert (
        main(["bench", "run", str(scen), "--out", str(tmp_path / "p"), "--serial", "--no-progress"])
        == 0
    )
    row = json.loads((tmp_path / "p" / "results.json").read_text())["rows"][0]
    assert row["status"] == "ok", row["error"]
    assert row["survived"] is True and row["simulated_s"] == pytest.approx(0.3, abs=0.01)
    assert 0 < row["time_step_median_ms"] <= row["time_step_p99_ms"]
