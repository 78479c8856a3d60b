"""scripts/push_grid_survival.py: the survival figures it reads from a sweep's results.csv
(no walk: the rows are written here), and the errors on results it cannot trust."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

HEADER = [
    "run_id",
    "status",
    "error",
    "param.push.direction_deg",
    "param.push.phase",
    "param.push.phase_shift",
    "fallen",
    "fall_time_s",
]


@pytest.fixture(scope="module")
def survival(load_script):
    return load_script("push_grid_survival")


def _write(d: Path, rows: list[list]) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    with (d / "results.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(HEADER)
        w.writerows(rows)
    return d


def _grid(falls: set[tuple[float, str, float]]) -> list[list]:
    rows = []
    for d in (0.0, 90.0):
        for ph in ("double-support", "early-single", "mid-single", "late-single"):
            for s in (-0.1, 0.0, 0.1):
                fell = (d, ph, s) in falls
                rows.append([len(rows), "ok", "", d, ph, s, fell, 7.0 if fell else ""])
    return rows


def test_the_rates_count_each_cell_over_its_instants(survival, tmp_path):
    falls = {
        (90.0, "double-support", 0.0),
        (90.0, "double-support", 0.1),
        (0.0, "late-single", -0.1),
    }
    d = _write(tmp_path / "a", _grid(falls))
    s = survival.survival(survival.read_runs(d))
    assert s["runs"] == 24 and s["survived"] == 21 and s["n_cells"] == 8
    assert s["cells_survived_at_every_instant"] == 6
    assert s["cells_survived_at_phase_point"] == 7  # only 90/double-support falls at shift 0
    assert s["cells"]["90/double-support"]["survived"] == 1
    assert s["cells"]["90/double-support"]["fallen_shifts"] == [0.0, 0.1]
    worst = s["worst_phase_rate_per_direction"]
    assert worst == {"0": pytest.approx(2 / 3), "90": pytest.approx(1 / 3)}
    table = survival.markdown(s, "default")
    assert "| 90 | 1/3 | 3/3 | 3/3 | 3/3 | 33 % |" in table
    assert table.startswith("default: 21 of 24 runs survived (88 %)")


def test_main_compares_directories_and_writes_json_and_png(survival, tmp_path, capsys):
    a = _write(tmp_path / "a", _grid(set()))
    b = _write(tmp_path / "b", _grid({(0.0, "mid-single", 0.0)}))
    assert survival.main([str(a), str(b), "--label", "one", "--label", "two"]) == 0
    out = json.loads((a / "survival.json").read_text())
    assert out["one"]["survived"] == 24 and out["two"]["survived"] == 23
    assert (a / "survival.png").stat().st_size > 1000
    assert "two: 23 of 24 runs survived" in capsys.readouterr().out


def test_results_it_cannot_trust_are_refused(survival, tmp_path):
    rows = _grid(set())
    rows[3][1], rows[3][2] = "error", "boom"
    with pytest.raises(SystemExit, match=r"run 3 failed: boom"):
        survival.read_runs(_write(tmp_path / "err", rows))
    rows = _grid(set())
    rows[0][6] = "maybe"
    with pytest.raises(SystemExit, match=r"fallen must be true or false \(got 'maybe'\)"):
        survival.read_runs(_write(tmp_path / "bad", rows))
    rows = _grid(set())
    rows[0][4] = "mid-singel"
    with pytest.raises(SystemExit, match=r"push.phase 'mid-singel' is not one of"):
        survival.read_runs(_write(tmp_path / "phase", rows))
    with pytest.raises(SystemExit, match=r"no results.csv"):
        survival.read_runs(tmp_path / "missing")
    (tmp_path / "cols").mkdir()
    (tmp_path / "cols" / "results.csv").write_text("run_id,status\n0,ok\n")
    with pytest.raises(SystemExit, match=r"columns \['param.push.direction_deg'"):
        survival.read_runs(tmp_path / "cols")
    with pytest.raises(SystemExit):
        survival.main([str(_write(tmp_path / "c", _grid(set()))), "--label", "a", "--label", "b"])
