"""Sub-commands of the ``robust-mpc`` command line (one module each).

A command module defines ``HELP: str``, ``add_arguments(parser)`` and ``run(args) -> int``.
Heavy imports belong inside ``run`` so that ``robust-mpc --help`` stays light, and the
arguments are checked before any slow set-up (robot loading, simulation): raise
:class:`~robust_mpc.exceptions.ProblemDefinitionError` with a message naming the option,
and :func:`robust_mpc.cli.main` prints it as one line. The helpers below check output
paths.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..exceptions import ProblemDefinitionError

__all__ = ["check_output_dir", "check_output_file"]


def _writable_dir(folder: Path, option: str, what: str) -> None:
    if not folder.exists():
        raise ProblemDefinitionError(f"{option}: {what} {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise ProblemDefinitionError(f"{option}: {what} {str(folder)!r} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ProblemDefinitionError(f"{option}: {what} {str(folder)!r} is not writable")


def check_output_file(path: str | os.PathLike[str], *, option: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` if a file can be written there: its folder
    exists and is writable, and ``path`` is not a folder.

    Raises
    ------
    ProblemDefinitionError
        naming ``option`` (e.g. ``"--html"``) and the path.
    """
    p = Path(path)
    if p.is_dir():
        raise ProblemDefinitionError(f"{option}: {str(p)!r} is a folder, not a file")
    _writable_dir(p.parent, option, "output folder")
    if p.exists() and not os.access(p, os.W_OK):
        raise ProblemDefinitionError(f"{option}: {str(p)!r} is not writable")
    return p


def check_output_dir(path: str | os.PathLike[str], *, option: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it is, or can be created as, a writable
    folder (the nearest existing parent must be a writable folder). Creates nothing.

    Raises
    ------
    ProblemDefinitionError
        naming ``option`` (e.g. ``"--out"``) and the path.
    """
    p = Path(path)
    if p.exists():
        _writable_dir(p, option, "output folder")
        return p
    parent = p.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    _writable_dir(parent, option, f"cannot create {str(p)!r}: folder")
    return p
