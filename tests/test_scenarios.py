"""The walking scenarios through the engine: validation messages, sweeps, the levels,
runners (serial = pool = Dask), results I/O, the shipped scenario files."""

from __future__ import annotations

import copy
import json
import os

import pytest

from robust_mpc import bench as S
from robust_mpc.bench import ScenarioError
from robust_mpc.problems import scenario_levels as L

LEVELS = L.levels()
SCHEMA = L.SCHEMA


def base(**sections):
    d = {"scenario": {"name": "t"}, "gait": {"n_steps": 2}, "controller": {"type": "epsac"}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return d


# ---------------------------------------------------------------------------- validation

BAD = [
    # (section, change, words the message must contain)
    ({"sectionx": {}}, ["unknown section [sectionx]"]),
    ({"controller": {"N3": 10}}, ["unknown key 'N3'", "[controller]", "did you mean"]),
    ({"gait": {"steps": 3}}, ["unknown key 'steps'", "[gait]", "n_steps"]),
    ({"controller": {"Nu": "ten"}}, ["controller.Nu", "integer", "'ten'"]),
    ({"controller": {"Nu": 0}}, ["controller.Nu", ">= 1", "got 0"]),
    ({"controller": {"Nu": 20, "N2": 10}}, ["controller.Nu", "Nu <= N2", "Nu=20, N2=10"]),
    ({"controller": {"type": "mpc"}}, ["controller.type", "'epsac'", "'mpc'"]),
    ({"controller": {"base": "held"}}, ["controller.base", "did you mean 'hold'"]),
    ({"controller": {"backend": "gurobi"}}, ["controller.backend", "'gurobi'"]),
    (
        {"controller": {"type": "robust-epsac", "parameterization": "laguerre"}},
        ["controller.parameterization", "robust-epsac"],
    ),
    (
        {"controller": {"type": "preview", "saturation": "eq16"}},
        ["controller.saturation", "preview"],
    ),
    ({"controller": {"bound_rows": 500}}, ["controller.bound_rows", "<= N2"]),
    ({"plant": {"zc": -0.4}}, ["plant.zc", "> 0", "-0.4"]),
    ({"plant": {"zc": "high"}}, ["plant.zc", "number", "'high'"]),
    ({"gait": {"step_cycle": 0.0}}, ["gait.step_cycle", ">= 0.1"]),
    ({"gait": {"n_steps": 2.5}}, ["gait.n_steps", "integer", "2.5"]),
    ({"scenario": {"seed": -1}}, ["scenario.seed", ">= 0"]),
    ({"scenario": {"tags": "paper"}}, ["scenario.tags", "list of strings"]),
    ({"scenario": {"level": "fem"}}, ["scenario.level", "'cart-table'", "'fem'"]),
    ({"simulation": {"step_adaptation": "yes"}}, ["simulation.step_adaptation", "true or false"]),
    ({"disturbance": {"pushes": {"time": 1}}}, ["disturbance.pushes", "array of tables"]),
    ({"disturbance": {"pushes": [{"time": 1.0}]}}, ["disturbance.pushes.0.impulse", "required"]),
    ({"disturbance": {"pushes": [{"impulse": 1.0}]}}, ["disturbance.pushes.0.time", "required"]),
    (
        {"disturbance": {"pushes": [{"time": 1.0, "impulse": 2.0, "force": 3}]}},
        ["unknown key 'force'", "[disturbance.pushes.0]"],
    ),
    (
        {"disturbance": {"pushes": [{"time": 1.0, "impulse": 2.0, "direction": [0, 0]}]}},
        ["disturbance.pushes.0.direction", "zero vector"],
    ),
    (
        {"disturbance": {"pushes": [{"time": 1.0, "impulse": 2.0, "direction": [1]}]}},
        ["disturbance.pushes.0.direction", "two numbers"],
    ),
    (
        {"disturbance": {"pushes": [{"time": 1.0, "kind": "projectile", "impulse": 2.0}]}},
        ["disturbance.pushes.0.impulse", "projectile"],
    ),
    (
        {"disturbance": {"pushes": [{"time": 2.0, "impulse": 1.0}, {"time": 1.0, "impulse": 1.0}]}},
        ["time order"],
    ),
    ({"disturbance": {"noise": 0.1}}, ["unknown key 'noise'", "[disturbance]"]),
    ({"sweep": {"controller.N3": [1, 2]}}, ["sweep 'controller.N3'", "unknown key 'N3'"]),
    (
        {"sweep": {"contoller.N2": [1, 2]}},
        ["sweep 'contoller.N2'", "unknown section", "did you mean 'controller'"],
    ),
    ({"sweep": {"controller.N2": 100}}, ["sweep 'controller.N2'", "list of values or a range"]),
    ({"sweep": {"controller.N2": []}}, ["sweep 'controller.N2'", "no values"]),
    (
        {"sweep": {"controller.N2": [100, 0]}},
        ["controller.N2", "got 0", "sweep point controller.N2=0"],
    ),
    (
        {"sweep": {"controller.N2": {"start": 100, "stop": 200}}},
        ["sweep 'controller.N2'", "step or num"],
    ),
    (
        {"sweep": {"controller.N2": {"start": 100, "stop": 200, "step": -10}}},
        ["sweep 'controller.N2'", "step"],
    ),
    ({"sweep": {"controller.N2": {"start": 1, "stop": 2, "stride": 1}}}, ["unknown key 'stride'"]),
    ({"sweep": {"scenario.name": ["a", "b"]}}, ["scenario.name", "not allowed"]),
    ({"sweep": {"disturbance.pushes.3.impulse": [1.0]}}, ["disturbance.pushes", "no item '3'"]),
    (
        {
            "scenario": {"sweep_mode": "zip"},
            "sweep": {"plant.zc": [0.4, 0.38], "controller.N2": [100]},
        },
        ["sweep_mode='zip'", "equal length"],
    ),
]


def _merge(d, change):
    out = copy.deepcopy(d)
    for sec, val in change.items():
        if isinstance(val, dict) and isinstance(out.get(sec), dict):
            out[sec].update(val)
        else:
            out[sec] = val
    return out


@pytest.mark.parametrize(("change", "words"), BAD, ids=[str(i) for i in range(len(BAD))])
def test_each_bad_key_or_value_gives_an_error_naming_it(change, words):
    with pytest.raises(ScenarioError) as err:
        S.parse_scenario(_merge(base(), change), source="bad.toml", levels=LEVELS)
    msg = str(err.value)
    assert msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    assert isinstance(err.value, ValueError)


def test_level_checks_name_the_key():
    phys = base(scenario={"level": "physics"})
    for change, word in [
        ({"controller": {"parameterization": "blocking"}}, "controller.parameterization"),
        ({"plant": {"mass_scale": 1.2}}, "plant.mass_scale"),
        ({"disturbance": {"measurement_noise": 0.01}}, "measurement_noise"),
        ({"robot": {"name": "talos"}}, "robot.name"),
    ]:
        with pytest.raises(ScenarioError, match=word.replace(".", r"\.")):
            S.parse_scenario(_merge(phys, change), levels=LEVELS)
    with pytest.raises(ScenarioError, match="robot.mass and gait.step_width"):
        S.parse_scenario(base(robot={"name": "talos"}), levels=LEVELS)


def test_missing_name_and_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="scenario.name is required"):
        S.parse_scenario({"scenario": {}}, schema=SCHEMA)
    with pytest.raises(ScenarioError, match="no such scenario file"):
        S.load_scenario(tmp_path / "nope.toml")
    f = tmp_path / "x.toml"
    f.write_text("[scenario\nname = 1")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        S.load_scenario(f)


def test_defaults_are_filled_and_the_input_is_not_changed():
    d = base()
    before = copy.deepcopy(d)
    sc = S.parse_scenario(d, levels=LEVELS)
    assert d == before
    assert sc.config["controller"]["N2"] == 400 and sc.config["controller"]["base"] is None
    assert sc.config["disturbance"]["pushes"] == []
    assert set(sc.config) == {"scenario", *L.SECTIONS}
    assert sc.config["scenario"]["level"] == "cart-table"  # the walking schema's default


# ---------------------------------------------------------------------------- sweeps


def test_sweep_product_zip_ranges_and_nested_tables():
    sc = S.parse_scenario(
        base(
            sweep={
                "plant.zc": [0.41, 0.38],
                "controller": {"N2": {"start": 100, "stop": 300, "step": 100}},
            }
        ),
        schema=SCHEMA,
    )
    runs = sc.runs()
    assert len(runs) == 6
    assert [r.params for r in runs[:3]] == [
        {"plant.zc": 0.41, "controller.N2": n} for n in (100, 200, 300)
    ]
    assert runs[0].run_id == "t[plant.zc=0.41,controller.N2=100]"
    assert runs[-1].config["controller"]["N2"] == 300 and runs[-1].config["plant"]["zc"] == 0.38
    z = S.parse_scenario(
        base(
            scenario={"sweep_mode": "zip"},
            sweep={"plant.zc": [0.41, 0.38], "scenario.seed": [1, 2]},
        ),
        schema=SCHEMA,
    ).runs()
    assert [(r.config["plant"]["zc"], r.seed) for r in z] == [(0.41, 1), (0.38, 2)]
    lin = S.parse_scenario(
        base(sweep={"plant.zc": {"start": 0.36, "stop": 0.42, "num": 4}}), schema=SCHEMA
    ).runs()
    assert [r.config["plant"]["zc"] for r in lin] == pytest.approx([0.36, 0.38, 0.40, 0.42])
    push = S.parse_scenario(
        base(
            disturbance={"pushes": [{"time": 0.5, "impulse": 0.0}]},
            sweep={"disturbance.pushes.0.impulse": {"start": 0.0, "stop": 1.0, "step": 0.5}},
        ),
        schema=SCHEMA,
    )
    assert [r.config["disturbance"]["pushes"][0]["impulse"] for r in push.runs()] == [0.0, 0.5, 1.0]


def test_every_shipped_scenario_validates():
    from robust_mpc.commands.bench import shipped

    files = shipped()
    assert {
        "paper_epsac_unconstrained",
        "paper_robust_constrained",
        "best_feedforward",
        "preview",
        "physics_paper_push",
        "physics_push_sweep",
        "physics_push_sweep_impulse",
    } <= set(files)
    names = set()
    for path in files.values():
        sc = S.load_scenario(path, levels=LEVELS)
        assert sc.name not in names
        names.add(sc.name)
        assert sc.runs()
    # the push sweeps: impulses x directions x adaptation, with their threshold summaries
    sweeps = {
        stem: S.load_scenario(files[stem], levels=LEVELS)
        for stem in ("physics_push_sweep", "physics_push_sweep_impulse", "cart_table_push_sweep")
    }
    ball = sweeps["physics_push_sweep"]
    runs = ball.runs()
    assert ball.level == "physics" and len(runs) == 6 * 4 * 2
    assert ball.summary == {
        "threshold_of": "push_impulse_Ns",
        "ok": "survived",
        "by": ["disturbance.pushes.0.direction_deg", "simulation.step_adaptation"],
    }
    pushes = {tuple(r.config["disturbance"]["pushes"][0]["direction"]) for r in runs}
    assert pushes == {(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)}
    assert {r.config["disturbance"]["pushes"][0]["kind"] for r in runs} == {"projectile"}
    imp = sweeps["physics_push_sweep_impulse"]
    assert len(imp.runs()) == 2 * 2 * 7
    assert imp.summary is not None
    assert imp.summary["by"] == ["controller.type", "simulation.step_adaptation"]
    assert {r.config["controller"]["type"] for r in imp.runs()} == {"robust-epsac", "epsac"}
    assert sweeps["cart_table_push_sweep"].summary is not None
    # the paper's six configurations are all there, nominal and mismatched
    assert {n for n in names if n.startswith("paper/")} == {
        "paper/epsac/unconstrained",
        "paper/epsac/constrained",
        "paper/robust/unconstrained",
        "paper/robust/constrained",
        "paper/epsac/constrained/soft-0.03",
        "paper/robust/constrained/soft-0.03",
    }


def test_a_push_direction_in_degrees_becomes_the_unit_vector():
    def push(**kw):
        d = base(disturbance={"pushes": [{"time": 1.0, "impulse": 2.0, **kw}]})
        return S.parse_scenario(d, levels=LEVELS).config["disturbance"]["pushes"][0]

    assert push()["direction"] == [1.0, 0.0]
    assert push(direction=[0.0, -2.0])["direction"] == [0.0, -2.0]
    assert push(direction_deg=90.0)["direction"] == [0.0, 1.0]
    assert push(direction_deg=225.0)["direction"] == pytest.approx([-(0.5**0.5), -(0.5**0.5)])
    # the angle is not left in the configuration: the run is the one of the vector
    assert "direction_deg" not in push(direction_deg=90.0)
    with pytest.raises(ScenarioError, match="direction or direction_deg, not both"):
        push(direction=[1.0, 0.0], direction_deg=90.0)
    with pytest.raises(ScenarioError, match=r"direction_deg must be >= -360 and <= 360"):
        push(direction_deg=400.0)
    sw = base(
        disturbance={"pushes": [{"time": 1.0, "impulse": 2.0}]},
        sweep={"disturbance.pushes.0.direction_deg": [0.0, 180.0]},
    )
    runs = S.parse_scenario(sw, levels=LEVELS).runs()
    assert [r.run_id for r in runs] == [
        "t[disturbance.pushes.0.direction_deg=0]",
        "t[disturbance.pushes.0.direction_deg=180]",
    ]
    assert runs[1].config["disturbance"]["pushes"][0]["direction"] == [-1.0, 0.0]


# ---------------------------------------------------------------------------- the levels


def test_cart_table_level_equals_the_study_runs():
    from robust_mpc.problems import cart_table as ct

    p = ct.with_params(n_steps=2)
    sc = S.parse_scenario(
        base(
            scenario={"name": "combo/feedforward+bounds+eq16"},
            plant={"zc": 0.38},
            controller={"base": "preview", "zmp_bounds": "support", "saturation": "eq16"},
        ),
        levels=LEVELS,
    )
    m = L.run_cart_table(sc.config)
    _, ref, _ = ct.run_configuration(
        ct.configuration("combo/feedforward+bounds+eq16"), "mismatch", p
    )
    assert m["tracking_rms_mm"] == pytest.approx(1e3 * ref["zmp_rms_m"], rel=1e-12)
    assert m["support_violation_max_mm"] == pytest.approx(
        1e3 * ref["support_violation_max_m"], abs=1e-12
    )
    assert m["samples"] == ref["samples"] and m["plant"] == "mismatch"
    pv = L.run_cart_table(
        S.parse_scenario(base(controller={"type": "preview"}), levels=LEVELS).config
    )
    _, pref = ct.run_preview("nominal", p)
    assert pv["tracking_rms_mm"] == pytest.approx(1e3 * pref["zmp_rms_m"], rel=1e-9)


def test_a_push_changes_the_run_and_a_zero_push_does_not():
    def cfg(imp):
        d = base(
            controller={"type": "preview"}, disturbance={"pushes": [{"time": 1.0, "impulse": imp}]}
        )
        return S.parse_scenario(d, levels=LEVELS).config

    m0 = L.run_cart_table(
        S.parse_scenario(base(controller={"type": "preview"}), levels=LEVELS).config
    )
    z = L.run_cart_table(cfg(0.0))
    assert z["tracking_rms_mm"] == m0["tracking_rms_mm"]
    small, huge = L.run_cart_table(cfg(5.0)), L.run_cart_table(cfg(200.0))
    assert small["tracking_rms_mm"] > m0["tracking_rms_mm"] and small["survived"]
    assert not huge["survived"] and huge["diverged_at_s"] is not None
    assert huge["push_impulse_Ns"] == 200.0


# ---------------------------------------------------------------------------- runners

TWO = [
    base(
        scenario={"name": "a/preview", "seed": 3},
        controller={"type": "preview"},
        disturbance={"measurement_noise": 0.001},
        sweep={"plant.zc": [0.41, 0.38]},
    ),
    base(
        scenario={"name": "b/epsac"},
        gait={"n_steps": 2},
        controller={"N2": 200},
        sweep={"controller.parameterization": ["epsac", "blocking"]},
    ),
]


def _two():
    return [S.parse_scenario(d, source=f"s{i}.toml", levels=LEVELS) for i, d in enumerate(TWO)]


def test_a_two_scenario_sweep_gives_the_same_rows_serially_on_the_pool_and_on_dask():
    pytest.importorskip("distributed")
    serial = S.run_benchmark(_two(), LEVELS, backend="serial")
    pool = S.run_benchmark(_two(), LEVELS, backend="process", workers=2)
    dask = S.run_benchmark(_two(), LEVELS, scheduler="local", workers=2)
    assert dask.meta["backend"] == "dask" and pool.meta["backend"] == "process"
    rows = S.deterministic_rows(serial.rows)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows), rows
    assert [r["run_id"] for r in rows] == [
        "a/preview[plant.zc=0.41]",
        "a/preview[plant.zc=0.38]",
        "b/epsac[controller.parameterization=epsac]",
        "b/epsac[controller.parameterization=blocking]",
    ]
    assert S.deterministic_rows(pool.rows) == rows
    assert S.deterministic_rows(dask.rows) == rows
    # the pool's runs ran in worker processes, not in this one
    here = f":{os.getpid()}"
    assert all(not r["worker"].endswith(here) for r in pool.rows), [r["worker"] for r in pool.rows]
    assert all(r["worker"].endswith(here) for r in serial.rows)
    # a different seed changes the noisy run, the same seed does not
    d = copy.deepcopy(TWO[0])
    d["scenario"]["seed"] = 4
    other = S.run_benchmark([S.parse_scenario(d, levels=LEVELS)], LEVELS, backend="serial")
    assert other.rows[0]["tracking_rms_mm"] != serial.rows[0]["tracking_rms_mm"]


def _boom(cfg):
    raise RuntimeError("level exploded")


def test_a_failing_run_is_a_row_and_duplicate_names_are_refused():
    sc = S.parse_scenario(base(scenario={"level": "boom"}), schema=SCHEMA)
    res = S.run_benchmark([sc], {"boom": _boom}, backend="serial")
    assert res.rows[0]["status"] == "error" and "level exploded" in res.rows[0]["error"]
    with pytest.raises(ValueError, match="appears twice"):
        S.run_benchmark([sc, sc], {"boom": _boom}, backend="serial")
    with pytest.raises(ValueError, match="scenario.level"):
        S.run_benchmark([sc], LEVELS, backend="serial")
    with pytest.raises(ValueError, match="backend"):
        S.run_benchmark([sc], {"boom": _boom}, backend="threads")
    with pytest.raises(ValueError, match="scheduler"):
        S.run_benchmark([sc], {"boom": _boom}, scheduler="localhost")


def test_results_round_trip_report_and_compare(tmp_path):
    res = S.run_benchmark(_two()[:1], LEVELS, backend="serial")
    csv_path, json_path = S.write_results(tmp_path / "a", res)
    back = S.read_results(tmp_path / "a")
    assert S.deterministic_rows(back.rows) == json.loads(json.dumps(S.deterministic_rows(res.rows)))
    header = csv_path.read_text().splitlines()[0].split(",")
    for col in (
        "run_id",
        "tracking_rms_mm",
        "time_step_median_ms",
        "time_step_p99_ms",
        "git_revision",
        "machine",
        "version.robust_mpc",
        "version.casadi",
    ):
        assert col in header
    assert back.meta["git_revision"] and back.meta["machine"]
    # B: same runs, one metric changed
    rows = [dict(r) for r in back.rows]
    rows[0]["tracking_rms_mm"] = 2 * rows[0]["tracking_rms_mm"]
    S.write_results(tmp_path / "b", S.ResultSet(rows=tuple(rows), meta=back.meta))
    cmp = S.compare_results(back, S.read_results(tmp_path / "b"))
    changed = [r for r in cmp["rows"] if r[1] == "tracking_rms_mm"]
    assert changed[0][5] == "+100.0 %" and changed[1][5] == "+0.0 %"
    paths = S.render_report(tmp_path / "b", baseline=tmp_path / "a")
    md = paths["markdown"].read_text()
    assert "ZMP/CoP RMS [mm]" in md and "Against the baseline" in md and "+100.0 %" in md
    assert (tmp_path / "b" / "figures" / "tracking.png").stat().st_size > 1000
    assert "<table>" in paths["html"].read_text()
    with pytest.raises(S.ResultsError, match="no results.json"):
        S.read_results(tmp_path / "nothing")


@pytest.mark.physics
def test_the_physics_level_takes_the_push_sweep_with_its_direction_and_kind():
    """Two short episodes of the shipped ball sweep, the ball from behind and from the
    right: the push reaches the robot along the direction given in degrees."""
    pytest.importorskip("mujoco")
    from robust_mpc.commands.bench import shipped

    overrides = [
        ("gait.n_steps", 2),
        ("simulation.duration", 1.2),
        ("simulation.step_adaptation", True),
        ("disturbance.pushes.0.time", 0.5),
        ("disturbance.pushes.0.speed", 11.0),
    ]
    sc = S.load_scenario(shipped()["physics_push_sweep"], levels=LEVELS, overrides=overrides)
    runs = [r for r in sc.runs() if r.params["disturbance.pushes.0.direction_deg"] in (0, 90)]
    assert [r.config["disturbance"]["pushes"][0]["direction"] for r in runs] == [
        [1.0, 0.0],
        [0.0, 1.0],
    ]
    res = S.run_benchmark(runs, LEVELS, backend="serial")
    rows = res.rows
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert all(r["push_impulse_Ns"] == pytest.approx(5.5) for r in rows)
    assert rows[0]["tracking_rms_mm"] != rows[1]["tracking_rms_mm"]
    header, table = S.threshold_table(rows, {"scenario": sc.name, **(sc.summary or {})})
    assert header[0] == "disturbance.pushes.0.direction_deg" and len(table) == 2
