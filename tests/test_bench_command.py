"""``robust-mpc bench run|report|compare|list`` end to end (short cart-table walks)."""

from __future__ import annotations

import json
import math

import pytest

from robust_mpc.bench import (
    BackendError,
    OverrideError,
    ResultsError,
    ScenarioError,
    ScenarioNotFoundError,
    deterministic_rows,
)
from robust_mpc.cli import build_parser, main
from robust_mpc.exceptions import ProblemDefinitionError


def test_bench_list_shows_the_shipped_scenarios(capsys):
    assert main(["bench", "list"]) == 0
    out = capsys.readouterr().out
    for stem in (
        "paper_epsac_constrained",
        "best_feedforward",
        "preview",
        "physics_paper_push",
        "physics_push_sweep",
    ):
        assert stem in out


def test_bench_run_report_compare(tmp_path, capsys):
    scen = tmp_path / "mine.toml"
    scen.write_text("""
[scenario]
name = "mine"
[gait]
n_steps = 2
[generator]
kind = "preview"
[sweep]
"cart_table.plant_zc" = [0.41, 0.38]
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
        "mine[cart_table.plant_zc=0.41]",
        "mine[cart_table.plant_zc=0.38]",
        "combo/blocking+bounds-0.5s+eq16[cart_table.plant_zc=0.41]",
        "combo/blocking+bounds-0.5s+eq16[cart_table.plant_zc=0.38]",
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
                "cart_table.plant_zc=0.40",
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
    assert "mine[cart_table.plant_zc=0.41]" in out and "+0.0 %" in out
    assert (
        main(["bench", "report", str(a), "--baseline", str(a), "--out", str(tmp_path / "rep")]) == 0
    )
    assert "Against the baseline" in (tmp_path / "rep" / "report.md").read_text()


def bench(*argv: str) -> int:
    """``robust-mpc bench ...`` through the command itself: its errors propagate (the
    command line prints them as one line with exit status 2)."""
    args = build_parser().parse_args(["bench", *argv])
    return args._run(args)


def test_bench_dry_run_lists_the_runs(tmp_path, capsys):
    assert bench("run", "paper_epsac_unconstrained", "--out", str(tmp_path), "--dry-run") == 0
    assert "2 runs" in capsys.readouterr().out
    # a shipped scenario by its [scenario] name, with the sweep reduced by overrides
    argv = ["run", "physics/push-sweep", "--out", str(tmp_path), "--dry-run"]
    argv += ["--set", "push.direction_deg=90", "--set", "plant.duration=1"]
    assert bench(*argv) == 0
    out = capsys.readouterr().out
    assert "12 runs" in out and "physics/push-sweep[push.speed=0," in out


def _mistakes(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\n[generator]\nNu = 0\n')
    afile = tmp_path / "afile"
    afile.write_text("")
    out = ["--out", str(tmp_path / "o")]
    empty = tmp_path / "empty"
    empty.mkdir()
    return [
        # (arguments, error class, words of the message)
        (["run", "paper_epsac_unconstraind", *out], ScenarioNotFoundError, ["did you mean"]),
        (["run", str(tmp_path / "nope.toml"), *out], ScenarioNotFoundError, ["no such scenario"]),
        (["run", str(empty), *out], ScenarioNotFoundError, ["no *.toml scenario"]),
        (["run", str(bad), *out], ScenarioError, ["bad.toml", "generator.Nu", ">= 1"]),
        (["run", "preview", "--set", "nodot=1", *out], OverrideError, ["section.key=value"]),
        (["run", "preview", "--set", "gait.n_steps", *out], OverrideError, ["section.key=value"]),
        (
            ["run", "preview", "--set", "gait.n_stepz=2", *out],
            ScenarioError,
            ["unknown key 'n_stepz' in [gait]", "did you mean 'n_steps'"],
        ),
        (
            ["run", "preview", "--set", "generator.kind=mpc", *out],
            ScenarioError,
            ["generator.kind must be one of"],
        ),
        (
            ["run", "preview", "--set", "generator.kind=previw", *out],
            ScenarioError,
            ["generator.kind must be one of", "did you mean 'preview'"],
        ),
        (
            ["run", "preview", "--set", "adaptation.enabled=false", *out],
            ScenarioError,
            ["preview.toml", "adaptation.enabled is not used by the cart-table level"],
        ),
        (
            ["run", "physics_paper_push", "--set", "cart_table.divergence=2", *out],
            ScenarioError,
            ["cart_table.divergence is not used by the physics level"],
        ),
        (
            ["run", "preview", "--set", "gait.n_steps.x=1", *out],
            OverrideError,
            ["gait.n_steps is not a table"],
        ),
        (["run", "preview", "--scheduler", "localhost", *out], BackendError, ["scheduler"]),
        (["run", "preview", "--jobs", "0", *out], BackendError, ["--jobs must be", "got 0"]),
        (
            ["run", "preview", "--set", "push.speed=3", *out],
            ScenarioError,
            ["push.speed does not apply to push.kind='none'"],
        ),
        (["run", "preview", "-j", "-2", *out], BackendError, ["got -2"]),
        (["run", "preview", "--out", str(afile)], ResultsError, ["a file, not a folder"]),
        (["report", str(tmp_path / "missing")], ResultsError, ["no results.json"]),
        (["compare", str(tmp_path / "m1"), str(tmp_path / "m2")], ResultsError, ["m1"]),
    ]


def test_bench_mistakes_raise_named_one_line_errors_before_anything_runs(tmp_path, monkeypatch):
    import robust_mpc.bench

    def must_not_run(*args, **kwargs):
        raise AssertionError("the benchmark ran despite a bad argument")

    monkeypatch.setattr(robust_mpc.bench, "run_benchmark", must_not_run)
    for argv, cls, words in _mistakes(tmp_path):
        with pytest.raises(cls) as err:
            bench(*argv)
        msg = str(err.value)
        assert isinstance(err.value, ProblemDefinitionError) and "\n" not in msg, msg
        for w in words:
            assert w in msg, (argv, msg)
    assert not (tmp_path / "o").exists()


@pytest.mark.physics
def test_the_push_sweep_runs_through_the_command_with_a_short_duration(tmp_path):
    pytest.importorskip("mujoco")
    argv = ["run", "physics_push_sweep", "--out", str(tmp_path / "s"), "--serial"]
    argv += ["--no-progress", "--report"]
    for kv in (
        "gait.n_steps=2",
        "plant.duration=0.3",
        "adaptation.enabled=true",
        "push.direction_deg=0",
        "push.speed=0",
    ):
        argv += ["--set", kv]
    assert bench(*argv) == 0
    rows = json.loads((tmp_path / "s" / "results.json").read_text())["rows"]
    assert [r["run_id"] for r in rows] == ["physics/push-sweep"]
    md = (tmp_path / "s" / "report.md").read_text()
    assert "## Summary: physics/push-sweep" in md
    assert "largest push_impulse_Ns with every smaller one survived" in md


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
[generator]
kind = "preview"
[plant]
duration = 0.3
""")
    assert (
        main(["bench", "run", str(scen), "--out", str(tmp_path / "p"), "--serial", "--no-progress"])
        == 0
    )
    row = json.loads((tmp_path / "p" / "results.json").read_text())["rows"][0]
    assert row["status"] == "ok", row["error"]
    assert row["survived"] is True and row["simulated_s"] == pytest.approx(0.3, abs=0.01)
    # the wall-clock columns are recorded and kept out of the deterministic rows
    assert math.isfinite(row["time_step_median_ms"]) and math.isfinite(row["time_step_p99_ms"])
    assert "time_step_median_ms" not in deterministic_rows([row])[0]
