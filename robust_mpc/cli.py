"""The ``robust-mpc`` command line: the application layer.

Each sub-command lives in :mod:`robust_mpc.commands` as a module with ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
command runs, so ``robust-mpc --help`` stays fast and needs no optional dependency.
This is the one place of the library allowed to reach :mod:`robust_mpc.problems` and
:mod:`robust_mpc.robots` (through the command modules).

Errors are reported here, once: a mistake in the arguments, an error raised on purpose by
robust-mpc (:class:`~robust_mpc.exceptions.RobustMPCError`, or a ``ValueError`` raised in
robust-mpc's own code) and an ``OSError`` (a path that does not exist, cannot be written,
is a folder...) print one line ``robust-mpc: error: <message>`` on stderr and exit with
status 2, without a traceback; ``robust-mpc --debug COMMAND ...`` shows the traceback
instead. Ctrl-C exits with status 130. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from types import TracebackType
from typing import NoReturn

from ._version import __version__
from .exceptions import RobustMPCError

PROG = "robust-mpc"

#: exit status of a usage or input error (the one of argparse)
EXIT_ERROR = 2
#: exit status after Ctrl-C (128 + SIGINT)
EXIT_INTERRUPTED = 130

#: sub-command name -> module in robust_mpc.commands
COMMANDS: dict[str, str] = {}


class ArgumentParser(argparse.ArgumentParser):
    """An ``argparse`` parser whose errors are one line (no usage block) on stderr."""

    def error(self, message: str) -> NoReturn:
        if message.startswith("unrecognized arguments:"):
            argv = getattr(self, "invoked_argv", None)
            message += _closest_option(self, message.split(":", 1)[1].split(), argv)
        self.exit(EXIT_ERROR, f"{self.prog}: error: {_one_line(message)}\n")


def _option_strings(parser: argparse.ArgumentParser) -> list[str]:
    """Every ``--option`` of ``parser`` and of its sub-commands."""
    out: list[str] = []
    for action in parser._actions:
        out += [o for o in action.option_strings if o.startswith("--")]
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                out += _option_strings(sub)
    return out


def _invoked(parser: argparse.ArgumentParser, argv: Sequence[str]) -> argparse.ArgumentParser:
    """The (sub-)parser of the sub-command named first in ``argv`` (``parser`` itself when
    none is), followed down nested sub-commands."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for i, word in enumerate(argv):
                if word in action.choices:
                    return _invoked(action.choices[word], argv[i + 1 :])
    return parser


def _closest_option(
    parser: argparse.ArgumentParser, given: list[str], argv: Sequence[str] | None = None
) -> str:
    """``"; did you mean '--x'?"`` for the first unknown ``--option`` (or ``""``): the
    closest option of the sub-command given in ``argv`` (default ``sys.argv``), never the
    unknown option itself (an option of another sub-command is no suggestion)."""
    import difflib

    unknown = [g.split("=", 1)[0] for g in given if g.startswith("--")]
    if not unknown:
        return ""
    sub = _invoked(parser, sys.argv[1:] if argv is None else argv)
    options = [o for o in _option_strings(sub) if o != unknown[0]]
    close = difflib.get_close_matches(unknown[0], options, n=1, cutoff=0.7)
    return f"; did you mean {close[0]!r}?" if close else ""


def _discover() -> dict[str, str]:
    import pkgutil

    from . import commands

    found = {}
    for info in pkgutil.iter_modules(commands.__path__):
        if not info.name.startswith("_"):
            found[info.name.replace("_", "-")] = f"robust_mpc.commands.{info.name}"
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog=PROG,
        description=(
            "EPSAC and Robust EPSAC model predictive control, cart-table ZMP walking of "
            "the COMAN humanoid, benchmarks and Meshcat replay."
        ),
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="on an error, show the Python traceback instead of the one-line message "
        "(give it before the command: robust-mpc --debug walk ...)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    COMMANDS.update(_discover())
    for name, modname in sorted(COMMANDS.items()):
        mod = importlib.import_module(modname)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _one_line(message: str) -> str:
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    return "; ".join(lines)


def _raised_by_robust_mpc(tb: TracebackType | None) -> bool:
    """Whether the innermost frame of ``tb`` is robust-mpc's code (library, problems,
    robots, commands) rather than a third-party library's."""
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    if last is None:
        return False
    name = last.tb_frame.f_globals.get("__name__", "")
    return name == "robust_mpc" or name.startswith("robust_mpc.")


def error_message(exc: BaseException) -> str | None:
    """The one-line message of an error the command line reports without a traceback, or
    ``None`` for an error that is a bug (it keeps its traceback)."""
    if isinstance(exc, OSError):
        names = [str(f) for f in (exc.filename, exc.filename2) if f is not None]
        if exc.strerror and names:
            return _one_line(f"{exc.strerror}: " + " -> ".join(repr(n) for n in names))
        return _one_line(str(exc) or type(exc).__name__)
    if isinstance(exc, RobustMPCError) or (
        isinstance(exc, ValueError) and _raised_by_robust_mpc(exc.__traceback__)
    ):
        return _one_line(str(exc) or type(exc).__name__)
    return None


def _close_progress_bars() -> None:
    """Close the tqdm bars left open by the error, so that the message gets its own line."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", ())):
        bar.close()


def _report(message: str) -> None:
    _close_progress_bars()
    print(f"{PROG}: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    debug = "--debug" in (sys.argv[1:] if argv is None else list(argv))
    try:
        parser = build_parser()
        parser.invoked_argv = sys.argv[1:] if argv is None else list(argv)  # type: ignore[attr-defined]
        args = parser.parse_args(argv)
        debug = bool(args.debug)
        if getattr(args, "_run", None) is None:
            parser.print_help()
            return 0
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        _report("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of our output went away (robust-mpc bench list | head): not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except (RobustMPCError, OSError, ValueError) as exc:
        message = None if debug else error_message(exc)
        if message is None:
            raise
        _report(f"error: {message}")
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
