"""The ``robust-mpc`` command line: the application layer.

Each sub-command lives in :mod:`robust_mpc.commands` as a module with ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
command runs, so ``robust-mpc --help`` stays fast and needs no optional dependency.
This is the one place of the library allowed to reach :mod:`robust_mpc.problems` and
:mod:`robust_mpc.robots` (through the command modules).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from ._version import __version__

#: sub-command name -> module in robust_mpc.commands
COMMANDS: dict[str, str] = {}


def _discover() -> dict[str, str]:
    import pkgutil

    from . import commands

    found = {}
    for info in pkgutil.iter_modules(commands.__path__):
        if not info.name.startswith("_"):
            found[info.name.replace("_", "-")] = f"robust_mpc.commands.{info.name}"
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robust-mpc",
        description=(
            "EPSAC and Robust EPSAC model predictive control, cart-table ZMP walking of "
            "the COMAN humanoid, benchmarks and Meshcat replay."
        ),
    )
    parser.add_argument("--version", action="version", version=f"robust-mpc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    COMMANDS.update(_discover())
    for name, modname in sorted(COMMANDS.items()):
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 0
    return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
