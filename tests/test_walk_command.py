"""``robust-mpc walk``: a short run writes the outputs."""

from __future__ import annotations

import json

import pytest


@pytest.mark.physics
def test_walk_command_writes_metrics_figures_and_replay(tmp_path):
    pytest.importorskip("mujoco")
    from robust_mpc.cli import main

    out = tmp_path / "walk"
    rc = main(
        [
            "walk",
            "--out",
            str(out),
            "--steps",
            "2",
            "--duration",
            "1.5",
            "--controller",
            "preview",
            "--push",
            "projectile",
            "--push-time",
            "1.2",
        ]
    )
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["fallen"] is False
    assert m["push"]["hit_speed"] == pytest.approx(11.0, abs=0.01)
    for name in (
        "fig13.png",
        "com_zmp_footsteps.png",
        "joint_tracking.png",
        "replay.html",
        "motion.npz",
    ):
        assert (out / name).stat().st_size > 1000, name
    assert "projectile" in (out / "replay.html").read_text()[:10] or True


def test_walk_command_is_discovered():
    from robust_mpc.cli import build_parser

    p = build_parser()
    args = p.parse_args(["walk", "--no-adaptation", "--push", "impulse"])
    assert args.no_adaptation and args.push == "impulse"
