"""Layering of the walking code: MuJoCo only inside robust_mpc.physics, short functions in
the walking, locomotion and physics packages."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: MuJoCo objects or the simulator's private state (Pinocchio's ``data.oMf`` is fine)
MUJOCO_USE = re.compile(
    r"\._mj\b|\.data\.(?!oMf\b)|\.model\.geom|\bimport mujoco\b|\bfrom mujoco\b|\bmujoco\.|"
    r"_proj_launched"
)


def _library_files():
    for root in ("robust_mpc", "problems"):
        for path in sorted((ROOT / root).rglob("*.py")):
            if path.is_relative_to(ROOT / "robust_mpc" / "physics"):
                continue
            yield path


def test_no_mujoco_use_outside_the_physics_package():
    hits = [
        f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
        for path in _library_files()
        for i, line in enumerate(path.read_text().splitlines(), 1)
        if MUJOCO_USE.search(line)
    ]
    assert not hits, "\n".join(hits)


def test_the_pattern_finds_what_it_must():
    for line in ("mj = sim._mj", "sim.data.xpos[3]", "m.model.geom_bodyid", "import mujoco",
                 "getattr(sim, '_proj_launched')", "mujoco.mj_step(m, d)"):  # fmt: skip
        assert MUJOCO_USE.search(line), line
    assert not MUJOCO_USE.search("self.data.oMf[frame].translation")


#: long functions of files other work is splitting (remove an entry once it is split)
KNOWN_LONG: set[str] = set()


@pytest.mark.parametrize("package", ["walking", "locomotion", "physics"])
def test_functions_are_at_most_80_lines(package):
    long = []
    for path in sorted((ROOT / "robust_mpc" / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                name = f"{path.relative_to(ROOT)} {node.name}"
                if n > 80 and name not in KNOWN_LONG:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "\n".join(long)
