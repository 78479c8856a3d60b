"""The ``robust-mpc`` console command on mistakes: exit status 2, one line on stderr that
names the problem, no traceback (``--debug`` shows it); Ctrl-C exits 130.

Each case runs the installed console script in a subprocess, as a user would.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXE = shutil.which("robust-mpc")
pytestmark = pytest.mark.skipif(EXE is None, reason="the robust-mpc console script is missing")

#: an error line of the command line: the program (and sub-command) name, then "error:"
ERROR_LINE = re.compile(r"^robust-mpc( [a-z-]+)*: error: \S")


def robust_mpc(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [str(EXE), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def assert_one_error_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert ERROR_LINE.match(lines[0]), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    return lines[0]


def _not_a_zip(tmp: Path) -> str:
    p = tmp / "notes.npz"
    p.write_text("not an archive")
    return str(p)


def _not_a_motion(tmp: Path) -> str:
    p = tmp / "other.npz"
    np.savez(p, times=np.arange(3.0))
    return str(p)


# (id, arguments, words the error line must contain); "{tmp}" is a fresh folder
MISTAKES = [
    (
        "walk-negative-steps",
        ["walk", "--gait.n_steps", "-3", "--out", "{tmp}/w"],
        ["gait.n_steps", "-3", "1 <= n_steps <= 200"],
    ),
    (
        "walk-misspelled-controller",
        ["walk", "--generator.kind", "preveiw"],
        ["generator.kind", "preveiw", "did you mean 'preview'"],
    ),
    (
        "walk-misspelled-choice-in-a-spec-file",
        ["walk", "--spec", "{bad_spec}"],
        ["adaptation.reference", "did you mean 'relative'"],
    ),
    ("walk-spec-file-missing", ["walk", "--spec", "{tmp}/none.toml"], ["none.toml", "exist"]),
    ("walk-bad-boolean", ["walk", "--adaptation.enabled", "maybe"], ["adaptation.enabled"]),
    ("walk-out-not-creatable", ["walk", "--out", "/proc/x"], ["/proc/x"]),
    ("walk-unknown-option", ["walk", "--stesp", "3"], ["--stesp"]),
    (
        "walk-misspelled-flag",
        ["walk", "--gait.step_lenght", "0.3"],
        ["--gait.step_lenght", "did you mean '--gait.step_length'"],
    ),
    ("replay-missing-file", ["replay", "missing.npz"], ["missing.npz", "exist"]),
    ("replay-folder-as-file", ["replay", "{tmp}"], ["folder"]),
    ("replay-not-a-zip", ["replay", "{not_a_zip}"], ["notes.npz", ".npz archive"]),
    ("replay-not-a-motion", ["replay", "{not_a_motion}"], ["other.npz", "robot, times and q"]),
    ("replay-neither-file-nor-demo", ["replay"], ["FILE or --demo"]),
    ("replay-file-and-demo", ["replay", "x.npz", "--demo"], ["FILE or --demo"]),
    (
        "replay-html-folder-missing",
        ["replay", "--html", "/nonexistent/dir/x.html", "--demo"],
        ["--html", "/nonexistent/dir"],
    ),
    ("replay-html-is-a-folder", ["replay", "--demo", "--html", "{tmp}"], ["--html", "folder"]),
    (
        "replay-save-folder-missing",
        ["replay", "--demo", "--save", "/nonexistent/m.npz"],
        ["--save"],
    ),
    ("replay-bad-fps", ["replay", "--demo", "--fps", "0", "--html", "{tmp}/r.html"], ["--fps"]),
    (
        "bench-unknown-scenario",
        ["bench", "run", "no-such-scenario", "--out", "{tmp}/b"],
        ["no-such"],
    ),
    ("bench-report-missing-results", ["bench", "report", "/nonexistent"], ["/nonexistent"]),
    ("unknown-command", ["wlak"], ["wlak"]),
]

#: stricter expectations that depend on the other sub-commands' own argument checks
PENDING = [
    pytest.param(
        ["walk", "--out", "/proc/x", "--plant.duration", "1"],
        ["--out", "/proc/x"],
        id="walk-out-names-the-option",
    ),
    pytest.param(
        ["bench", "run", "no-such-scenario", "--out", "{tmp}/b"],
        ["robust-mpc: error:"],
        id="bench-errors-through-the-cli",
    ),
    pytest.param(
        ["bench", "report", "/nonexistent"],
        ["robust-mpc: error:"],
        id="bench-report-through-the-cli",
    ),
]


def _expand(args: list[str], tmp: Path) -> list[str]:
    values = {"tmp": str(tmp), "not_a_zip": "", "not_a_motion": "", "bad_spec": ""}
    if any("{bad_spec}" in a for a in args):
        (tmp / "bad.toml").write_text('[adaptation]\nreference = "relatve"\n')
        values["bad_spec"] = str(tmp / "bad.toml")
    if any("{not_a_zip}" in a for a in args):
        values["not_a_zip"] = _not_a_zip(tmp)
    if any("{not_a_motion}" in a for a in args):
        values["not_a_motion"] = _not_a_motion(tmp)
    return [a.format(**values) for a in args]


@pytest.mark.parametrize(
    ("args", "needles"), [m[1:] for m in MISTAKES], ids=[m[0] for m in MISTAKES]
)
def test_a_mistake_prints_one_line_and_exits_2(args, needles, tmp_path):
    proc = robust_mpc(*_expand(args, tmp_path), cwd=tmp_path)
    assert_one_error_line(proc, *needles)


@pytest.mark.parametrize(("args", "needles"), PENDING)
def test_a_mistake_names_the_option(args, needles, tmp_path):
    proc = robust_mpc(*_expand(args, tmp_path), cwd=tmp_path)
    assert_one_error_line(proc, *needles)


def test_debug_shows_the_traceback(tmp_path):
    proc = robust_mpc("--debug", "replay", "missing.npz", cwd=tmp_path)
    assert proc.returncode != 0
    assert "Traceback" in proc.stderr
    assert "ProblemDefinitionError: motion file must exist" in proc.stderr


def test_an_error_is_checked_before_the_slow_set_up(tmp_path):
    # the demo motion (a 16-step IK walk) is not computed when --html cannot be written:
    # nothing but the error line is printed, in particular no "demo: ... IK ticks" summary
    proc = robust_mpc("replay", "--demo", "--html", "/nonexistent/dir/x.html", cwd=tmp_path)
    assert_one_error_line(proc, "--html")
    assert proc.stdout == ""


def test_a_missing_optional_dependency_names_the_extra(tmp_path):
    # dask.distributed made unimportable in this process only: the bench extra is missing
    code = (
        "import sys\n"
        "class Refuse:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('dask', 'distributed'):\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
        "sys.meta_path.insert(0, Refuse())\n"
        "from robust_mpc.cli import main\n"
        "sys.exit(main(['bench', 'run', 'best_blocking', '--scheduler', 'local', "
        "'--no-progress', '--out', sys.argv[1]]))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "b")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert_one_error_line(proc, "robust-mpc[bench]")


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process")
def test_ctrl_c_exits_130_with_one_line(tmp_path):
    # a long walk (80 steps, about 50 s simulated), so that the interrupt arrives during it
    # even on a loaded machine
    proc = subprocess.Popen(
        [str(EXE), "walk", "--out", str(tmp_path / "w"), "--no-html", "--gait.n_steps", "80"],
        cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    seen = b""
    while seen.count(b"\r") < 2:  # the progress bar of the simulation has moved once
        byte = proc.stderr.read(1)
        assert byte, seen.decode()
        seen += byte
    proc.send_signal(signal.SIGINT)
    err = (seen + proc.stderr.read()).decode()
    assert proc.wait(timeout=120) == 130, err
    assert "Traceback" not in err
    # the progress bar may precede it; the command's own report is one line
    assert err.replace("\r", "\n").splitlines()[-1] == "robust-mpc: interrupted"


def test_an_unknown_option_is_not_suggested_from_another_sub_command(capsys):
    """``walk --no-progress``: ``--no-progress`` is an option of ``bench``, not of ``walk``;
    the message names it and suggests nothing that ``walk`` would refuse again."""
    from robust_mpc.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["walk", "--no-progress"])
    assert exc.value.code != 0
    err = capsys.readouterr().err
    assert "--no-progress" in err
    assert "did you mean '--no-progress'" not in err
    with pytest.raises(SystemExit):
        main(["walk", "--gait.step_lenght", "0.3"])
    assert "did you mean '--gait.step_length'" in capsys.readouterr().err
