"""The benchmark engine with a toy client of its own schema (a level ``square``): sweeps,
runners, results, report and summaries work without any walking key."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from robust_mpc import bench as B
from robust_mpc.bench import Key, Level, Metric, ScenarioError, Schema
from robust_mpc.exceptions import ProblemDefinitionError


def _check_square(cfg):
    p = cfg["problem"]
    if p["offset"] > 0 and p["mode"] == "plain":
        raise ProblemDefinitionError(
            f"problem.offset needs mode='shifted' (got offset={p['offset']})"
        )


SQUARE = Schema(
    sections={
        "problem": {
            "x": Key("float", 1.0, "the input", low=-10.0, high=10.0),
            "offset": Key("int", 0, "added to x**2", low=0),
            "mode": Key("str", "plain", "how y is made", choices=("plain", "shifted")),
            "labels": Key("str-list", [], "free labels"),
        },
        "limits": {"y_max": Key("float", 4.0, "largest y that passes", low=0.0)},
    },
    arrays={"problem.extra": {"w": Key("float", None, "a weight", required=True)}},
    check=_check_square,
    default_level="square",
)
METRICS = (Metric("y", "x squared", "{:.3f}", plot="y over the runs", figure="y.png"),)


def square(cfg):
    """The toy level: ``y = x**2 + offset``; passes when ``y <= y_max``."""
    p = cfg["problem"]
    y = p["x"] ** 2 + p["offset"] + sum(e["w"] for e in p["extra"])
    return {"y": y, "passed": y <= cfg["limits"]["y_max"], "note": p["mode"]}


def cube_fails(cfg):
    raise RuntimeError("cube exploded")


LEVELS = {
    "square": Level("square", square, schema=SQUARE, metrics=METRICS),
    "cube": Level("cube", cube_fails, schema=SQUARE),
}


def toy(**sections):
    d = {"scenario": {"name": "sq"}, "problem": {"x": 1.0}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return d


def test_the_engine_knows_no_walking_key():
    src = Path(B.__file__).resolve().parent
    pattern = re.compile(r"zmp|gait|push|walk|step_adaptation|coman|epsac", re.I)
    for f in sorted(src.glob("*.py")):
        hits = [ln for ln in f.read_text().splitlines() if pattern.search(ln)]
        assert not hits, (f.name, hits)
    # and a scenario of the engine alone has only its own section
    sc = B.parse_scenario({"scenario": {"name": "bare", "level": "any"}})
    assert set(sc.config) == {"scenario"}
    with pytest.raises(ScenarioError, match=r"unknown section \[problem\]"):
        B.parse_scenario(toy())


def test_a_toy_client_sweeps_runs_and_reports(tmp_path):
    sc = B.parse_scenario(
        toy(
            sweep={"problem.x": {"start": 0.0, "stop": 3.0, "step": 1.0}},
            summary={"threshold_of": "problem.x", "ok": "passed"},
        ),
        source="sq.toml",
        levels=LEVELS,
    )
    assert sc.level == "square" and sc.summary == {
        "threshold_of": "problem.x",
        "ok": "passed",
        "by": [],
    }
    runs = sc.runs()
    assert [r.run_id for r in runs] == [f"sq[problem.x={x}]" for x in (0, 1, 2, 3)]
    serial = B.run_benchmark([sc], LEVELS, backend="serial")
    pool = B.run_benchmark([sc], LEVELS, backend="process", workers=2)
    rows = B.deterministic_rows(serial.rows)
    assert [r["y"] for r in rows] == [0.0, 1.0, 4.0, 9.0]
    assert [r["passed"] for r in rows] == [True, True, True, False]
    assert B.deterministic_rows(pool.rows) == rows
    assert serial.meta["metrics"] == [
        {
            "key": "y",
            "header": "x squared",
            "fmt": "{:.3f}",
            "scale": 1.0,
            "plot": "y over the runs",
            "figure": "y.png",
            "log": False,
            "whisker": None,
        }
    ]
    assert serial.meta["summaries"] == [{"scenario": "sq", **sc.summary}]
    header, table = B.threshold_table(serial.rows, serial.meta["summaries"][0])
    assert header[0] == "largest problem.x with every smaller one passed"
    assert table == [["2", "0, 1, 2", "3"]]

    B.write_results(tmp_path / "a", serial)
    back = B.read_results(tmp_path / "a")
    assert B.deterministic_rows(back.rows) == json.loads(json.dumps(rows))
    csv_head = (tmp_path / "a" / "results.csv").read_text().splitlines()[0].split(",")
    assert {"run_id", "param.problem.x", "y", "passed", "git_revision"} <= set(csv_head)
    paths = B.render_report(tmp_path / "a", baseline=tmp_path / "a")
    md = paths["markdown"].read_text()
    assert "| x squared |" in md and "| 9.000 |" in md  # the client's column and format
    assert "## Summary: sq" in md and "| 2 | 0, 1, 2 | 3 |" in md
    assert "Against the baseline" in md and "+0.0 %" in md
    assert paths["y"].stat().st_size > 1000 and paths["summary_sq"].stat().st_size > 1000
    assert "<table>" in paths["html"].read_text()


def test_without_metrics_the_report_shows_the_numbers_of_the_rows(tmp_path):
    plain = {"square": Level("square", square, schema=SQUARE)}  # no metrics
    sc = B.parse_scenario(toy(sweep={"problem.x": [1.0, -2.0]}), levels=plain)
    res = B.run_benchmark([sc], plain, backend="serial")
    assert res.meta["metrics"] is None
    assert [m.key for m in B.report_metrics(res)] == ["y", "passed"]
    B.write_results(tmp_path / "r", res)
    md = B.render_report(tmp_path / "r", plots=False)["markdown"].read_text()
    assert "| run | level | status | y | passed |" in md
    assert "| sq[problem.x=-2] | square | ok | 4 | yes |" in md
    cmp = B.compare_results(res, res)
    assert [r[1] for r in cmp["rows"]] == ["y", "passed", "y", "passed"]


def test_summary_groups_by_the_other_swept_keys_and_a_failed_run_does_not_pass():
    sc = B.parse_scenario(
        toy(
            problem={"mode": "shifted"},
            sweep={"problem.offset": [0, 5], "problem.x": [0.0, 1.0, 1.5]},
            summary={"threshold_of": "problem.x", "ok": "passed"},
        ),
        levels=LEVELS,
    )
    assert sc.summary is not None and sc.summary["by"] == ["problem.offset"]
    res = B.run_benchmark([sc], LEVELS, backend="serial")
    header, table = B.threshold_table(res.rows, {"scenario": "sq", **sc.summary})
    assert header[0] == "problem.offset"
    assert table == [["0", "1.5", "0, 1, 1.5", "-"], ["5", "-", "-", "0, 1, 1.5"]]
    failed = B.run_benchmark(
        [B.parse_scenario(toy(scenario={"name": "c", "level": "cube"}), levels=LEVELS)],
        LEVELS,
        backend="serial",
    )
    row = failed.rows[0]
    assert row["status"] == "error" and "cube exploded" in row["error"]
    _, t = B.threshold_table(failed.rows, {"scenario": "c", "threshold_of": "y", "ok": "passed"})
    assert t == []  # no value of y: nothing to tabulate


BAD = [
    ({"problem": {"xx": 2.0}}, ["unknown key 'xx' in [problem]", "did you mean 'x'?"]),
    ({"problme": {"x": 2.0}}, ["unknown section [problme]", "did you mean 'problem'?"]),
    ({"problem": {"mode": "shiftd"}}, ["problem.mode", "did you mean 'shifted'?"]),
    ({"problem": {"x": 11.0}}, ["problem.x must be >= -10 and <= 10", "got 11.0"]),
    ({"problem": {"offset": 1.5}}, ["problem.offset must be an integer"]),
    ({"problem": {"labels": "a"}}, ["problem.labels must be a list of strings"]),
    ({"problem": {"offset": 2}}, ["problem.offset needs mode='shifted'"]),
    ({"problem": {"extra": [{}]}}, ["problem.extra.0.w is required"]),
    ({"problem": {"extra": [{"w": 1.0, "v": 2}]}}, ["unknown key 'v' in [problem.extra.0]"]),
    ({"problem": {"extra": {"w": 1.0}}}, ["problem.extra must be an array of tables"]),
    ({"sweep": {"problem.xs": [1.0]}}, ["sweep 'problem.xs'", "did you mean 'x'?"]),
    ({"sweep": {"problme.x": [1.0]}}, ["sweep 'problme.x'", "did you mean 'problem'?"]),
    ({"sweep": {"problem.x": [1.0, 20.0]}}, ["problem.x", "sweep point problem.x=20"]),
    ({"summary": {"ok": "passed"}}, ["summary.threshold_of is required"]),
    (
        {
            "sweep": {"problem.x": [1.0]},
            "summary": {"threshold_of": "y", "ok": "p", "by": ["problem.xx"]},
        },
        ["summary.by must list swept keys", "did you mean 'problem.x'?"],
    ),
    ({"scenario": {"level": "squar"}}, ["scenario.level must be one of", "did you mean 'square'?"]),
]


@pytest.mark.parametrize(("change", "words"), BAD, ids=[str(i) for i in range(len(BAD))])
def test_a_mistake_in_a_toy_scenario_names_the_key_with_a_suggestion(change, words):
    with pytest.raises(ScenarioError) as err:
        B.parse_scenario(toy(**change), source="toy.toml", levels=LEVELS)
    msg = str(err.value)
    assert msg.startswith("toy.toml: ") and "\n" not in msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def test_schema_given_directly_or_as_a_plain_mapping():
    sc = B.parse_scenario(toy(), schema=SQUARE)
    assert sc.config["problem"] == {
        "x": 1.0,
        "offset": 0,
        "mode": "plain",
        "labels": [],
        "extra": [],
    }
    plain = {"problem": {"x": Key("float", 0.0, "the input")}}
    sc = B.parse_scenario(toy(scenario={"level": "square"}), schema=plain)
    assert sc.config["problem"] == {"x": 1.0}
    with pytest.raises(ScenarioError, match="scenario.level is required"):
        B.parse_scenario(toy(), schema=plain)  # a plain mapping has no default level
    with pytest.raises(ProblemDefinitionError, match=r"engine's section \[summary\]"):
        Schema(sections={"summary": {}})
    with pytest.raises(ProblemDefinitionError, match="Schema.arrays"):
        Schema(sections={"a": {}}, arrays={"b.c": {}})
    with pytest.raises(ProblemDefinitionError, match="Key.kind"):
        Key("complex", None, "no such kind")


def test_overrides_set_keys_replace_sweeps_and_reject_bad_syntax():
    assert B.parse_overrides(["problem.x=2", "problem.mode=shifted", "a.b.0.c=[1, 2]"]) == [
        ("problem.x", 2),
        ("problem.mode", "shifted"),
        ("a.b.0.c", [1, 2]),
    ]
    for bad in ("problem.x", "x=2", "problem..x=1", "problem.x=", ".x=1"):
        with pytest.raises(B.OverrideError, match="section.key=value|has no value"):
            B.parse_overrides([bad])
    data = toy(problem={"extra": [{"w": 0.5}]}, sweep={"problem": {"x": [1.0, 2.0]}})
    data["summary"] = {"threshold_of": "y", "ok": "passed", "by": ["problem.x"]}
    out = B.apply_overrides(data, [("problem.x", 3.0), ("problem.extra.0.w", 0.25)])
    assert out["problem"]["x"] == 3.0 and out["problem"]["extra"] == [{"w": 0.25}]
    assert "sweep" not in out or not out["sweep"]
    assert out["summary"]["by"] == []
    assert data["problem"]["x"] == 1.0  # the input is not changed
    with pytest.raises(B.OverrideError, match="has no item '3'"):
        B.apply_overrides(data, [("problem.extra.3.w", 1.0)])
    with pytest.raises(B.OverrideError, match="problem.x is not a table"):
        B.apply_overrides(data, [("problem.x.y", 1.0)])


def test_execution_options_are_checked_before_anything_runs():
    assert B.check_backend("process", None, None) == "process"
    assert B.check_backend("serial", 2, "local") == "dask"
    for args, words in [
        (("threads", None, None), "backend must be one of 'serial', 'process', 'dask'"),
        (("process", 0, None), "workers must be an integer >= 1 (got 0)"),
        (("process", True, None), "workers must be an integer >= 1"),
        (("process", None, "localhost:8786"), "scheduler must be 'local' or an address"),
    ]:
        with pytest.raises(B.BackendError, match=re.escape(words)):
            B.check_backend(*args)
    sc = B.parse_scenario(toy(), levels=LEVELS)
    with pytest.raises(B.BackendError, match="workers"):
        B.run_benchmark([sc], LEVELS, workers=-1)
    with pytest.raises(ProblemDefinitionError, match="appears twice"):
        B.run_benchmark([sc, sc], LEVELS, backend="serial")
    with pytest.raises(ProblemDefinitionError, match="scenario.level must be one of"):
        B.run_benchmark([sc], {"cube": cube_fails}, backend="serial")


def test_results_errors_are_named(tmp_path):
    with pytest.raises(B.ResultsError, match="no results.json"):
        B.read_results(tmp_path / "nothing")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "results.json").write_text("{not json")
    with pytest.raises(B.ResultsError, match="not a results file"):
        B.read_results(bad)
    afile = tmp_path / "f"
    afile.write_text("")
    with pytest.raises(B.ResultsError, match="is a file"):
        B.write_results(afile, B.ResultSet(rows=()))
