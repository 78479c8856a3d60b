"""scripts/random_push_study.py: the cases it draws and the configs it reads (no walk)."""

from __future__ import annotations

import argparse

import pytest


@pytest.fixture(scope="module")
def study(load_script):
    return load_script("random_push_study")


def test_a_seed_draws_the_same_cases_and_another_seed_other_ones(study):
    a = study.draw_cases(2027, 8, (9.0, 13.0))
    assert a == study.draw_cases(2027, 8, (9.0, 13.0))
    assert a != study.draw_cases(2028, 8, (9.0, 13.0))
    # the first case of the seed the docs use (docs/stepping.md)
    assert a[0] == (
        0,
        {
            "push.direction_deg": 333.7,
            "push.phase": "double-support",
            "push.step": 5,
            "push.speed": 11.62,
            "push.height": 0.75,
        },
    )
    for gait, values in a:
        assert {k: values[k] for k in study.GAITS[gait]} == study.GAITS[gait]
        assert 0.0 <= values["push.direction_deg"] <= 360.0
        assert 9.0 <= values["push.speed"] <= 13.0
        assert 5 <= values["push.step"] <= 11


def test_every_drawn_case_is_a_valid_walk_spec(study):
    from robust_mpc.walking.spec import WalkSpec

    for _, values in study.draw_cases(7, 16, (12.0, 17.0)):
        WalkSpec().with_values(values)


def test_a_config_reads_json_values_and_refuses_what_it_cannot_read(study):
    assert study.parse_config("default") == ("default", {})
    assert study.parse_config("wait:gait.touchdown_wait=0.05,ik.swing_roll_gain=1") == (
        "wait",
        {"gait.touchdown_wait": 0.05, "ik.swing_roll_gain": 1},
    )
    assert study.parse_config("x:adaptation.timing=false") == ("x", {"adaptation.timing": False})
    assert study.parse_config("x:generator.kind=preview") == ("x", {"generator.kind": "preview"})
    with pytest.raises(argparse.ArgumentTypeError, match="label"):
        study.parse_config(":a.b=1")
    with pytest.raises(argparse.ArgumentTypeError, match="key=value"):
        study.parse_config("x:adaptation.timing")
