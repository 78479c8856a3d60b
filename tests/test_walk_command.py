"""``robust-mpc walk``: a short run writes the outputs; the flags are the walk spec's."""

from __future__ import annotations

import json

import numpy as np
import pytest


@pytest.mark.physics
def test_walk_command_writes_metrics_figures_and_replay(tmp_path):
    pytest.importorskip("mujoco")
    from robust_mpc.cli import main
    from robust_mpc.kinematics.motion import Motion

    out = tmp_path / "walk"
    rc = main(
        [
            "walk",
            "--out",
            str(out),
            "--gait.n_steps",
            "2",
            "--plant.duration",
            "1.5",
            "--generator.kind",
            "preview",
            "--push.kind",
            "projectile",
            "--push.time",
            "1.2",
        ]
    )
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["fallen"] is False
    assert m["push"]["hit_speed"] == pytest.approx(11.0, abs=0.01)
    assert m["spec"]["generator"]["kind"] == "preview" and m["spec"]["gait"]["n_steps"] == 2
    for name in (
        "fig13.png",
        "com_zmp_footsteps.png",
        "joint_tracking.png",
        "dcm.png",
        "replay.html",
        "motion.npz",
    ):
        assert (out / name).stat().st_size > 1000, name
    # the replay carries the projectile's flight
    motion = Motion.load(out / "motion.npz")
    ball = [b for b in motion.bodies if b.name == "projectile"]
    assert len(ball) == 1 and np.isfinite(ball[0].positions).any()


def test_walk_flags_are_the_spec_fields_and_a_spec_file_is_their_base(tmp_path, capsys):
    from robust_mpc.cli import build_parser, main
    from robust_mpc.commands.walk import spec_from_args
    from robust_mpc.walking.spec import WalkSpec

    path = tmp_path / "walk.toml"
    path.write_text('[gait]\nn_steps = 6\n[push]\nkind = "impulse"\nimpulse = 3.0\n')
    args = build_parser().parse_args(
        ["walk", "--spec", str(path), "--adaptation.enabled", "false", "--push.impulse", "4"]
    )
    spec = spec_from_args(args)
    assert spec.gait.n_steps == 6 and spec.push.kind == "impulse"
    assert spec.push.impulse == 4.0 and spec.adaptation.enabled is False
    assert main(["walk", "--spec", str(path), "--print-spec"]) == 0
    printed = capsys.readouterr().out
    (tmp_path / "printed.toml").write_text(printed)
    assert WalkSpec.from_toml(tmp_path / "printed.toml") == WalkSpec.from_toml(path)
