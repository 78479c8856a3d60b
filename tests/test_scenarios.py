"""The walking scenarios through the engine: the schema derived from the walk spec,
validation messages, the levels' scope and defaults, sweeps, runners (serial = pool =
Dask), results I/O, the shipped scenario files."""

from __future__ import annotations

import copy
import json
import os
import sys

import pytest

from robust_mpc import bench as S
from robust_mpc.bench import ScenarioError
from robust_mpc.problems import scenario_levels as L
from robust_mpc.walking import spec as ws
from robust_mpc.walking.spec import WalkSpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

LEVELS = L.levels()
SCHEMA = L.SCHEMA


def base(**sections):
    d = {"scenario": {"name": "t"}, "gait": {"n_steps": 2}, "generator": {"kind": "epsac"}}
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return d


# ---------------------------------------------------------------------------- the schema


def test_every_spec_field_is_a_scenario_key_with_the_spec_s_name_kind_and_range():
    spec_schema = ws.schema()
    assert list(L.SECTIONS) == list(spec_schema) == list(WalkSpec.sections)
    for section, fields in spec_schema.items():
        keys = L.SECTIONS[section]
        assert list(keys) == [f.name for f in fields], section
        for f in fields:
            k, i = keys[f.name], f.info
            assert k.default is None  # the level's default
            assert (k.kind, k.choices, k.low, k.high) == (f.kind, i.choices, i.low, i.high)
            assert k.high_open == i.high_open
            # the one widening: a zero projectile speed is no push
            assert k.low_open == (i.low_open and f"{section}.{f.name}" != "push.speed")
            assert i.doc in k.doc and i.unit in k.doc


def test_the_bench_key_takes_strict_upper_bounds():
    key = S.Key("float", None, "a pole", low=0.0, high=1.0, high_open=True)
    assert S.schema.check_value("s", "x.pole", key, 0.999) == 0.999
    with pytest.raises(ScenarioError, match=r"x\.pole must be >= 0 and < 1 \(got 1.0\)"):
        S.schema.check_value("s", "x.pole", key, 1.0)


# ---------------------------------------------------------------------------- validation

BAD = [
    # (change, words the message must contain)
    ({"sectionx": {}}, ["unknown section [sectionx]"]),
    ({"controller": {"type": "epsac"}}, ["unknown section [controller]"]),
    ({"generator": {"N3": 10}}, ["unknown key 'N3'", "[generator]", "did you mean"]),
    ({"gait": {"steps": 3}}, ["unknown key 'steps'", "[gait]", "n_steps"]),
    ({"generator": {"kindd": "epsac"}}, ["unknown key 'kindd'", "did you mean 'kind'"]),
    ({"generator": {"Nu": "ten"}}, ["generator.Nu", "integer", "'ten'"]),
    ({"generator": {"Nu": 0}}, ["generator.Nu", ">= 1", "got 0"]),
    ({"generator": {"Nu": 20, "N2": 10}}, ["generator.Nu", "Nu <= N2", "Nu=20, N2=10"]),
    ({"generator": {"kind": "mpc"}}, ["generator.kind", "'epsac'", "'mpc'"]),
    ({"generator": {"kind": "robust_epsac"}}, ["generator.kind", "did you mean 'robust-epsac'"]),
    ({"generator": {"base": "held"}}, ["generator.base", "did you mean 'hold'"]),
    ({"generator": {"solver": "gurobi"}}, ["generator.solver", "'gurobi'"]),
    (
        {"generator": {"kind": "robust-epsac", "parameterization": "laguerre"}},
        ["generator.parameterization", "robust-epsac", "'laguerre'"],
    ),
    ({"generator": {"bound_rows": 500}}, ["generator.bound_rows", "<= N2"]),
    ({"generator": {"laguerre_pole": 1.0}}, ["generator.laguerre_pole", "< 1", "got 1.0"]),
    ({"cart_table": {"plant_zc": -0.4}}, ["cart_table.plant_zc", "> 0", "-0.4"]),
    ({"cart_table": {"plant_zc": "high"}}, ["cart_table.plant_zc", "number", "'high'"]),
    ({"gait": {"step_cycle": 0.0}}, ["gait.step_cycle", ">= 0.1"]),
    ({"gait": {"n_steps": 2.5}}, ["gait.n_steps", "integer", "2.5"]),
    ({"scenario": {"seed": -1}}, ["scenario.seed", ">= 0"]),
    ({"scenario": {"tags": "paper"}}, ["scenario.tags", "list of strings"]),
    ({"scenario": {"level": "fem"}}, ["scenario.level", "'cart-table'", "'fem'"]),
    ({"adaptation": {"enabled": False}}, ["adaptation.enabled is not used by the cart-table"]),
    ({"push": {"kind": "impuls"}}, ["push.kind", "did you mean 'impulse'"]),
    ({"push": {"force": 3}}, ["unknown key 'force'", "[push]"]),
    ({"push": {"impulse": 2.0}}, ["push.impulse does not apply to push.kind='none'"]),
    (
        {"push": {"kind": "impulse", "speed": 3.0}},
        ["push.speed does not apply to push.kind='impulse'", "time"],
    ),
    ({"push": {"kind": "impulse", "height": 1.0}}, ["push.height is not used by the cart-table"]),
    ({"push": {"direction_deg": 400.0}}, ["push.direction_deg", ">= -360 and <= 360"]),
    ({"push": {"kind": "projectile", "mass": 0.0}}, ["push.mass", "> 0"]),
    ({"sweep": {"generator.N3": [1, 2]}}, ["sweep 'generator.N3'", "unknown key 'N3'"]),
    (
        {"sweep": {"generatr.N2": [1, 2]}},
        ["sweep 'generatr.N2'", "unknown section", "did you mean 'generator'"],
    ),
    ({"sweep": {"generator.N2": 100}}, ["sweep 'generator.N2'", "list of values or a range"]),
    ({"sweep": {"generator.N2": []}}, ["sweep 'generator.N2'", "no values"]),
    (
        {"sweep": {"generator.N2": [100, 0]}},
        ["generator.N2", "got 0", "sweep point generator.N2=0"],
    ),
    (
        {"sweep": {"generator.Nu": [10, 200], "generator.N2": [100]}},
        ["generator.Nu", "Nu=200, N2=100", "sweep point t[generator.Nu=200"],
    ),
    (
        {"sweep": {"generator.N2": {"start": 100, "stop": 200}}},
        ["sweep 'generator.N2'", "step or num"],
    ),
    (
        {"sweep": {"generator.N2": {"start": 100, "stop": 200, "step": -10}}},
        ["sweep 'generator.N2'", "step"],
    ),
    ({"sweep": {"generator.N2": {"start": 1, "stop": 2, "stride": 1}}}, ["unknown key 'stride'"]),
    ({"sweep": {"scenario.name": ["a", "b"]}}, ["scenario.name", "not allowed"]),
    (
        {
            "scenario": {"sweep_mode": "zip"},
            "sweep": {"cart_table.plant_zc": [0.4, 0.38], "generator.N2": [100]},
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


def test_a_misspelled_key_in_a_scenario_file_gets_the_did_you_mean(tmp_path):
    f = tmp_path / "typo.toml"
    f.write_text('[scenario]\nname = "x"\n[gait]\nstep_lenght = 0.3\n')
    with pytest.raises(ScenarioError, match=r"typo\.toml: unknown key 'step_lenght' in \[gait\]"):
        S.load_scenario(f, levels=LEVELS, schema=SCHEMA)
    with pytest.raises(ScenarioError, match="did you mean 'step_length'"):
        S.load_scenario(f, levels=LEVELS, schema=SCHEMA)
    f.write_text('[scenario]\nname = "x"\n[generator]\nbase = "shiftd"\n')
    with pytest.raises(ScenarioError, match="generator.base.*did you mean 'shifted'"):
        S.load_scenario(f, levels=LEVELS, schema=SCHEMA)


# ---------------------------------------------------------------------------- level scope

EVERY = {f"{s}.{f.name}": f for s, fields in ws.schema().items() for f in fields}
#: the fields each level uses, written out independently of LEVEL_SCOPE
USED = {
    "cart-table": {
        n
        for n in EVERY
        if n.split(".")[0] in ("gait", "generator", "push", "cart_table")
        and n not in ("gait.swing_height", "gait.command", "gait.path", "push.height")
    }
    | {"plant.duration"},
    "physics": {n for n in EVERY if not n.startswith("cart_table.")},
}


def _a_value(f):
    """A value the scenario key accepts (the spec default, or a bound of an optional)."""
    if f.default is not None:
        return f.default
    return f.info.high if not f.info.high_open else f.info.low


@pytest.mark.parametrize("level", ["cart-table", "physics"])
def test_each_level_uses_its_fields_and_a_key_outside_them_is_an_error(level):
    for name, f in EVERY.items():
        section, key = name.split(".")
        d = base(scenario={"level": level}, **{section: {key: _a_value(f)}})
        try:
            S.parse_scenario(d, levels=LEVELS)
        except ScenarioError as exc:
            msg = str(exc)
        else:
            msg = ""
        outside = f"{name} is not used by the {level} level"
        assert (outside in msg) == (name not in USED[level]), (name, msg)


def test_the_level_scope_lists():
    assert L.LEVEL_SCOPE["physics"] == tuple(s for s in WalkSpec.sections if s != "cart_table")
    for level, used in USED.items():
        assert L._used(level) == used, level
    with pytest.raises(ScenarioError, match="cart_table.plant_zc is not used by the physics"):
        S.parse_scenario(
            base(scenario={"level": "physics"}, cart_table={"plant_zc": 0.4}), levels=LEVELS
        )


# ---------------------------------------------------------------------------- level defaults


def test_the_cart_table_defaults_are_the_study_s():
    from robust_mpc.problems import cart_table as ct

    d = L.level_defaults("cart-table")
    assert d.gait.n_steps == ct.PARAMS.n_steps == 10
    assert d.gait.step_width == ct.PARAMS.step_width == 0.145
    g = d.generator
    assert (g.kind, g.model_zc, g.N2, g.Nu, g.Ts) == ("epsac", 0.41, 400, 10, 0.005)
    assert (g.base, g.parameterization, g.saturation, g.zmp_bounds, g.terminal) == (
        "hold",
        "epsac",
        "none",
        "none",
        "none",
    )
    assert (g.structure, g.solver, g.alpha, g.bound_margin) == ("realigned", "qpoases", 0.0, 0.03)
    assert d.push.kind == "none" and d.cart_table == ws.CartTableSpec()
    assert L.level_defaults("physics") == WalkSpec()
    with pytest.raises(ValueError, match="did you mean 'physics'"):
        L.level_defaults("physic")


def test_defaults_are_none_the_level_s_and_the_input_is_not_changed():
    d = base()
    before = copy.deepcopy(d)
    sc = S.parse_scenario(d, levels=LEVELS)
    assert d == before
    assert set(sc.config) == {"scenario", *L.SECTIONS}
    assert sc.config["generator"]["N2"] is None and sc.config["push"]["kind"] is None
    assert sc.config["scenario"]["level"] == "cart-table"  # the walking schema's default
    assert L.scenario_values(sc.config) == {"gait.n_steps": 2, "generator.kind": "epsac"}
    spec = L.walk_spec(sc.config)
    assert spec == L.level_defaults("cart-table").with_values({"gait.n_steps": 2})


def test_the_physics_walk_spec_is_the_walk_default_with_the_scenario_s_values():
    values = {
        "gait.step_length": 0.2,
        "generator.kind": "preview",
        "adaptation.enabled": False,
        "ankle.gain": 3.0,
        "ik.iterations": 3,
        "feedback.velocity_gain": 0.1,
        "push.kind": "impulse",
        "push.impulse": 4.0,
        "push.direction_deg": 90.0,
        "plant.com_height": 0.48,
    }
    d = {"scenario": {"name": "p", "level": "physics"}}
    for name, v in values.items():
        section, key = name.split(".")
        d.setdefault(section, {})[key] = v
    sc = S.parse_scenario(d, levels=LEVELS)
    assert L.walk_spec(sc.config) == WalkSpec().with_values(values)
    assert L.walk_spec(sc.config).push.direction == (0.0, 1.0)


def test_a_zero_push_is_no_push_for_both_kinds():
    for level in ("cart-table", "physics"):
        for push in ({"kind": "projectile", "speed": 0.0}, {"kind": "impulse", "impulse": 0.0}):
            sc = S.parse_scenario(base(scenario={"level": level}, push=push), levels=LEVELS)
            assert L.walk_spec(sc.config).push == ws.PushSpec(kind="none"), (level, push)
    assert L.push_impulse(ws.PushSpec(kind="projectile", mass=0.5, speed=11.0)) == 5.5
    assert L.push_impulse(ws.PushSpec(kind="impulse", impulse=2.0)) == 2.0
    assert L.push_impulse(ws.PushSpec(kind="none")) == 0.0


# ---------------------------------------------------------------------------- sweeps


def test_sweep_product_zip_ranges_and_nested_tables():
    sc = S.parse_scenario(
        base(
            sweep={
                "cart_table.plant_zc": [0.41, 0.38],
                "generator": {"N2": {"start": 100, "stop": 300, "step": 100}},
            }
        ),
        schema=SCHEMA,
    )
    runs = sc.runs()
    assert len(runs) == 6
    assert [r.params for r in runs[:3]] == [
        {"cart_table.plant_zc": 0.41, "generator.N2": n} for n in (100, 200, 300)
    ]
    assert runs[0].run_id == "t[cart_table.plant_zc=0.41,generator.N2=100]"
    cfg = runs[-1].config
    assert cfg["generator"]["N2"] == 300 and cfg["cart_table"]["plant_zc"] == 0.38
    z = S.parse_scenario(
        base(
            scenario={"sweep_mode": "zip"},
            sweep={"cart_table.plant_zc": [0.41, 0.38], "scenario.seed": [1, 2]},
        ),
        schema=SCHEMA,
    ).runs()
    assert [(r.config["cart_table"]["plant_zc"], r.seed) for r in z] == [(0.41, 1), (0.38, 2)]
    lin = S.parse_scenario(
        base(sweep={"cart_table.plant_zc": {"start": 0.36, "stop": 0.42, "num": 4}}),
        schema=SCHEMA,
    ).runs()
    assert [r.config["cart_table"]["plant_zc"] for r in lin] == pytest.approx(
        [0.36, 0.38, 0.40, 0.42]
    )
    push = S.parse_scenario(
        base(
            push={"kind": "impulse", "time": 0.5, "impulse": 0.0},
            sweep={"push.impulse": {"start": 0.0, "stop": 1.0, "step": 0.5}},
        ),
        levels=LEVELS,
    )
    assert [r.config["push"]["impulse"] for r in push.runs()] == [0.0, 0.5, 1.0]
    assert [r.run_id for r in push.runs()][1] == "t[push.impulse=0.5]"


# ---------------------------------------------------------------------------- shipped files

#: the shipped scenarios and their numbers of runs
SHIPPED_RUNS = {
    "best_blocking": 2,
    "best_feedforward": 2,
    "best_robust_feedforward": 2,
    "cart_table_push_sweep": 5,
    "cart_table_push_sweep_preview": 5,
    "cart_table_height_mismatch_preview": 4,
    "cart_table_height_mismatch_robust": 4,
    "paper_epsac_constrained": 2,
    "paper_epsac_soft": 2,
    "paper_epsac_unconstrained": 2,
    "paper_robust_constrained": 2,
    "paper_robust_soft": 2,
    "paper_robust_unconstrained": 2,
    "physics_paper_push": 2,
    "paper_push_grid": 8 * 4,
    "paper_push_grid_shifted": 8 * 4 * 9,
    "physics_push_sweep": 6 * 4 * 2,
    "physics_push_sweep_impulse": 2 * 2 * 7,
    "preview": 2,
    "push_envelope": 8 * 4 * 3 * 2 * 8,
    "push_envelope_quick": 4 * 2 * 8,
    "push_behind_11_shifted": 4 * 9,
}


def _expected_spec(path, run):
    """The run's walk spec computed from the TOML file itself: the level's defaults with the
    file's walk-spec tables and the run's sweep point."""
    raw = tomllib.loads(path.read_text())
    values = {
        f"{section}.{key}": v
        for section, table in raw.items()
        if section in WalkSpec.sections
        for key, v in table.items()
    }
    values.update(run.params)
    kind = values.get("push.kind", L.level_defaults(run.level).push.kind)
    if values.get({"projectile": "push.speed", "impulse": "push.impulse"}.get(kind, "")) == 0.0:
        values = {k: v for k, v in values.items() if not k.startswith("push.")}
        values["push.kind"] = "none"  # a zero push is no push
    return L.level_defaults(run.level).with_values(values)


def test_every_shipped_scenario_parses_expands_and_builds_its_walk_spec():
    from robust_mpc.commands.bench import shipped

    files = shipped()
    assert set(files) == set(SHIPPED_RUNS)
    names = set()
    for stem, path in files.items():
        sc = S.load_scenario(path, levels=LEVELS)
        assert sc.name not in names
        names.add(sc.name)
        runs = sc.runs()
        assert len(runs) == SHIPPED_RUNS[stem], stem
        for r in runs:
            assert L.walk_spec(r.config) == _expected_spec(path, r), r.run_id
    # the paper's six configurations are all there, nominal and mismatched
    assert {n for n in names if n.startswith("paper/")} == {
        "paper/epsac/unconstrained",
        "paper/epsac/constrained",
        "paper/robust/unconstrained",
        "paper/robust/constrained",
        "paper/epsac/constrained/soft-0.03",
        "paper/robust/constrained/soft-0.03",
    }


def test_the_shipped_push_sweeps():
    from robust_mpc.commands.bench import shipped

    files = shipped()
    ball = S.load_scenario(files["physics_push_sweep"], levels=LEVELS)
    runs = ball.runs()
    assert ball.level == "physics"
    assert ball.summary == {
        "threshold_of": "push_impulse_Ns",
        "ok": "survived",
        "by": ["push.direction_deg", "adaptation.enabled"],
    }
    specs = [L.walk_spec(r.config) for r in runs]
    assert {s.push.direction for s in specs if s.push.kind != "none"} == {
        (1.0, 0.0),
        (0.0, 1.0),
        (-1.0, 0.0),
        (0.0, -1.0),
    }
    assert sorted({L.push_impulse(s.push) for s in specs}) == [0.0, 4.0, 5.5, 7.0, 8.5, 10.0]
    assert {s.push.kind for s in specs} == {"projectile", "none"}
    imp = S.load_scenario(files["physics_push_sweep_impulse"], levels=LEVELS)
    assert imp.summary is not None
    assert imp.summary["by"] == ["generator.kind", "adaptation.enabled"]
    assert {r.config["generator"]["kind"] for r in imp.runs()} == {"robust-epsac", "epsac"}
    ct_sweep = S.load_scenario(files["cart_table_push_sweep"], levels=LEVELS)
    assert ct_sweep.summary is not None and ct_sweep.summary["threshold_of"] == "push.impulse"
    assert [L.walk_spec(r.config).push.impulse for r in ct_sweep.runs()][1:] == [5, 10, 15, 20]


# ---------------------------------------------------------------------------- the levels


def test_cart_table_level_equals_the_study_runs():
    from robust_mpc.problems import cart_table as ct

    p = ct.with_params(n_steps=2)
    sc = S.parse_scenario(
        base(
            scenario={"name": "combo/feedforward+bounds+eq16"},
            cart_table={"plant_zc": 0.38},
            generator={"base": "preview", "zmp_bounds": "support", "saturation": "eq16"},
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
        S.parse_scenario(base(generator={"kind": "preview"}), levels=LEVELS).config
    )
    _, pref = ct.run_preview("nominal", p)
    assert pv["tracking_rms_mm"] == pytest.approx(1e3 * pref["zmp_rms_m"], rel=1e-9)


def test_a_push_changes_the_run_and_a_zero_push_does_not():
    def cfg(imp, **push):
        d = base(
            generator={"kind": "preview"},
            push={"kind": "impulse", "time": 1.0, "impulse": imp, **push},
        )
        return S.parse_scenario(d, levels=LEVELS).config

    m0 = L.run_cart_table(
        S.parse_scenario(base(generator={"kind": "preview"}), levels=LEVELS).config
    )
    z = L.run_cart_table(cfg(0.0))
    assert z["tracking_rms_mm"] == m0["tracking_rms_mm"]
    small, huge = L.run_cart_table(cfg(5.0)), L.run_cart_table(cfg(200.0))
    assert small["tracking_rms_mm"] > m0["tracking_rms_mm"] and small["survived"]
    assert not huge["survived"] and huge["diverged_at_s"] is not None
    assert huge["push_impulse_Ns"] == 200.0
    # from the right (90 deg): the lateral error grows, not the forward one as much
    side = L.run_cart_table(cfg(5.0, direction_deg=90.0))
    assert side["tracking_rms_y_mm"] > small["tracking_rms_y_mm"]
    # the kick is impulse / (robot mass x mass scale): a heavier plant is pushed less
    heavy = L.run_cart_table(
        S.parse_scenario(
            base(
                generator={"kind": "preview"},
                push={"kind": "impulse", "time": 1.0, "impulse": 5.0},
                cart_table={"mass_scale": 2.0},
            ),
            levels=LEVELS,
        ).config
    )
    assert m0["tracking_rms_mm"] < heavy["tracking_rms_mm"] < small["tracking_rms_mm"]


# ---------------------------------------------------------------------------- runners

TWO = [
    base(
        scenario={"name": "a/preview", "seed": 3},
        generator={"kind": "preview"},
        cart_table={"measurement_noise": 0.001},
        sweep={"cart_table.plant_zc": [0.41, 0.38]},
    ),
    base(
        scenario={"name": "b/epsac"},
        gait={"n_steps": 2},
        generator={"N2": 200},
        sweep={"generator.parameterization": ["epsac", "blocking"]},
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
        "a/preview[cart_table.plant_zc=0.41]",
        "a/preview[cart_table.plant_zc=0.38]",
        "b/epsac[generator.parameterization=epsac]",
        "b/epsac[generator.parameterization=blocking]",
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
        ("plant.duration", 1.2),
        ("adaptation.enabled", True),
        ("push.time", 0.5),
        ("push.speed", 11.0),
    ]
    sc = S.load_scenario(shipped()["physics_push_sweep"], levels=LEVELS, overrides=overrides)
    runs = [r for r in sc.runs() if r.params["push.direction_deg"] in (0, 90)]
    assert [L.walk_spec(r.config).push.direction for r in runs] == [(1.0, 0.0), (0.0, 1.0)]
    res = S.run_benchmark(runs, LEVELS, backend="serial")
    rows = res.rows
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert all(r["push_impulse_Ns"] == pytest.approx(5.5) for r in rows)
    assert rows[0]["tracking_rms_mm"] != rows[1]["tracking_rms_mm"]
    header, table = S.threshold_table(rows, {"scenario": sc.name, **(sc.summary or {})})
    assert header[0] == "push.direction_deg" and len(table) == 2


def test_the_scenario_page_holds_the_generated_key_table():
    from pathlib import Path

    page = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
    assert L.markdown_table() in page.read_text()
    for name in ("cart_table.plant_zc", "push.direction_deg", "adaptation.enabled"):
        section, key = name.split(".")
        assert f"| `[{section}]` | `{key}` |" in L.markdown_table()
