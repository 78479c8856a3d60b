"""The walking spec: every field validated, one name in Python, TOML and on the command line."""

from __future__ import annotations

import argparse

import pytest

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.walking import spec as ws


def test_an_option_without_its_switch_is_refused():
    with pytest.raises(ProblemDefinitionError, match="blocking_growth acts only with"):
        ws.GeneratorSpec(blocking_growth=2.0)
    with pytest.raises(ProblemDefinitionError, match="bound_margin acts only with"):
        ws.GeneratorSpec(bound_margin=0.05)
    with pytest.raises(ProblemDefinitionError, match="terminal_rows acts only with"):
        ws.GeneratorSpec(terminal_rows=5)
    with pytest.raises(ProblemDefinitionError, match="bound_rows acts only with"):
        ws.GeneratorSpec(zmp_bounds="none", bound_rows=10)
    with pytest.raises(ProblemDefinitionError, match="baseline_rate acts only with"):
        ws.AdaptationSpec(baseline_rate=0.5)
    assert ws.GeneratorSpec(zmp_bounds="reference", bound_margin=0.05).bound_margin == 0.05
    assert ws.enabling_values("generator.blocking_growth") == {
        "generator.parameterization": "blocking",
        "generator.kind": "epsac",
    }
    assert ws.enabling_values("push.impulse") == {"push.kind": "impulse"}
    assert ws.enabling_values("gait.n_steps") == {}


def _all_fields():
    for section, fields in ws.schema().items():
        for f in fields:
            yield section, f


def _ids():
    return [f"{s}.{f.name}" for s, f in _all_fields()]


def _non_default(f: ws.SpecField):
    """A valid value different from the default."""
    if f.kind == "bool":
        return not f.default
    if f.info.choices is not None:
        return (
            next(c for c in f.info.choices if c != f.default) if len(f.info.choices) > 1 else None
        )
    if f.kind.startswith("vec"):
        return (0.6, 0.8)
    if f.kind.startswith("rows"):
        return ((0.0, 0.1, 0.0, 0.0),) if f.kind == "rows4" else ((0.5, 0.0, 90.0),)
    lo = f.info.low if f.info.low is not None else -10.0
    hi = f.info.high if f.info.high is not None else 10.0
    if f.default is None:
        value = lo + 0.01 * (hi - lo)
        return int(round(value)) if f.kind == "int" else value
    base = f.default
    cand = base + 0.05 * (hi - base) if base < hi else base - 0.05 * (base - lo)
    if f.kind == "int":
        cand = int(round(cand))
        if cand == f.default:
            cand = f.default + 1 if f.default + 1 <= hi else f.default - 1
    return cand


def test_the_defaults_are_the_papers_walk():
    s = ws.WalkSpec()
    assert (s.gait.step_length, s.gait.step_cycle, s.gait.n_steps) == (0.25, 0.6, 16)
    assert (s.generator.kind, s.generator.N2, s.generator.Nu, s.generator.Ts) == (
        "robust-epsac",
        400,
        10,
        0.005,
    )
    assert (s.push.kind, s.push.speed, s.push.mass) == ("projectile", 11.0, 0.5)


@pytest.mark.parametrize(("section", "f"), list(_all_fields()), ids=_ids())
def test_every_field_rejects_a_wrong_value_with_its_name(section, f):
    cls = ws.WalkSpec.sections[section]
    bad: list = ["not-a-number"] if f.kind != "str" else [3]
    if f.info.choices is not None:
        bad = [f.info.choices[0][:-1] + "x"]
    if f.kind == "bool":
        bad = [1]
    if f.info.low is not None:
        bad.append(f.info.low - 1.0)
    if f.info.high is not None:
        bad.append(f.info.high + 1.0)
    if f.kind.startswith("vec"):
        bad = [(1.0,), "ab"]
    if f.kind.startswith("rows"):
        bad = [((1.0,),), "ab", [[float("nan")] * int(f.kind[4:])]]
    for value in bad:
        with pytest.raises(ProblemDefinitionError, match=rf"{section}\.{f.name} must"):
            cls(**{f.name: value})


@pytest.mark.parametrize(("section", "f"), list(_all_fields()), ids=_ids())
def test_every_field_has_one_name_in_python_toml_and_cli(section, f):
    value = _non_default(f)
    if value is None:
        pytest.skip("a single allowed value")
    # a push field of the impulse push is set with that kind
    context = ws.enabling_values(f"{section}.{f.name}")
    # Python and TOML: the dotted name
    spec = ws.WalkSpec().with_values({**context, f"{section}.{f.name}": value})
    got = getattr(getattr(spec, section), f.name)
    assert got == (tuple(value) if isinstance(value, tuple) else value)
    assert ws.WalkSpec.from_dict(spec.to_dict()) == spec
    # the command line: --section.key
    parser = argparse.ArgumentParser()
    ws.add_arguments(parser)
    text = (
        [str(v) for v in (value[0] if f.kind.startswith("rows") else value)]
        if isinstance(value, tuple)
        else [str(value).lower() if isinstance(value, bool) else str(value)]
    )
    flags = [f"--{k}={v}" for k, v in context.items()]
    args = parser.parse_args([*flags, f"--{section}.{f.name}", *text])
    assert ws.from_arguments(args) == spec
    assert f"`{section}.{f.name}`" in ws.markdown_table()


def test_a_misspelled_choice_names_the_allowed_values_and_the_closest():
    with pytest.raises(ProblemDefinitionError) as e:
        ws.AdaptationSpec(reference="relatve")
    msg = str(e.value)
    assert "'relative', 'model', 'nominal'" in msg and "did you mean 'relative'" in msg


def test_a_number_out_of_range_names_its_range():
    with pytest.raises(ProblemDefinitionError, match=r"0 <= position_gain <= 1 \(got -5\)"):
        ws.FeedbackSpec(position_gain=-5)


def test_unknown_sections_and_keys_get_a_suggestion():
    with pytest.raises(ProblemDefinitionError, match="did you mean 'gait'"):
        ws.WalkSpec.from_dict({"gate": {}})
    with pytest.raises(ProblemDefinitionError, match="did you mean 'step_length'"):
        ws.WalkSpec.from_dict({"gait": {"step_lenght": 0.3}})
    with pytest.raises(ProblemDefinitionError, match="did you mean 'impulse'"):
        ws.WalkSpec().with_values({"push.impuls": 3.0})


def test_cross_field_checks():
    with pytest.raises(ProblemDefinitionError, match="Nu <= N2"):
        ws.GeneratorSpec(N2=5, Nu=10)
    with pytest.raises(ProblemDefinitionError, match="min_step_length must be <="):
        ws.AdaptationSpec(min_step_length=0.5, max_step_length=0.4)
    assert ws.PushSpec(direction_deg=90.0).direction == (0.0, 1.0)
    assert ws.PushSpec(direction_deg=180.0).direction == (-1.0, 0.0)


def test_a_push_field_of_another_kind_is_refused():
    with pytest.raises(
        ProblemDefinitionError, match=r"push.impulse does not apply to push.kind='projectile'"
    ):
        ws.PushSpec(impulse=3.0)
    with pytest.raises(
        ProblemDefinitionError, match=r"push.speed does not apply to push.kind='impulse'"
    ):
        ws.PushSpec(kind="impulse", speed=3.0)
    with pytest.raises(
        ProblemDefinitionError, match=r"push.time does not apply to push.kind='none'"
    ):
        ws.PushSpec(kind="none", time=2.0)
    assert ws.PushSpec(kind="impulse", impulse=3.0, time=2.0).impulse == 3.0


def test_specs_are_frozen_and_sections_typed():
    s = ws.WalkSpec()
    with pytest.raises(AttributeError):
        s.gait.n_steps = 3  # type: ignore[misc]
    with pytest.raises(ProblemDefinitionError, match="gait must be a GaitSpec"):
        ws.WalkSpec(gait={"n_steps": 3})  # type: ignore[arg-type]


def test_cli_rejects_a_bad_boolean_and_takes_none_for_optional_fields():
    parser = argparse.ArgumentParser()
    ws.add_arguments(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(["--adaptation.enabled", "maybe"])
    args = parser.parse_args(["--gait.step_width", "none", "--plant.duration", "2.5"])
    spec = ws.from_arguments(args)
    assert spec.gait.step_width is None and spec.plant.duration == 2.5


def test_toml_round_trip_and_file_errors(tmp_path):
    spec = ws.WalkSpec().with_values({"push.direction_deg": 90.0, "gait.step_width": 0.2})
    path = tmp_path / "walk.toml"
    path.write_text(spec.to_toml())
    assert ws.WalkSpec.from_toml(path) == spec
    with pytest.raises(ProblemDefinitionError, match="does not exist"):
        ws.WalkSpec.from_toml(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("[gait\nn_steps = 3\n")
    with pytest.raises(ProblemDefinitionError, match="not valid TOML"):
        ws.WalkSpec.from_toml(tmp_path / "bad.toml")


def test_the_docs_page_shows_the_table_the_code_defines():
    from pathlib import Path

    page = (Path(__file__).resolve().parent.parent / "docs" / "walk_spec.md").read_text()
    start = page.index("<!-- spec-table -->\n") + len("<!-- spec-table -->\n")
    shown = page[start : page.index("<!-- /spec-table -->")]
    assert shown == ws.markdown_table(), (
        "docs/walk_spec.md is out of date: paste robust_mpc.walking.spec.markdown_table()"
    )
