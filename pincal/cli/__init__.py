"""The ``pincal`` command line.

Each subcommand lives in a module of :mod:`pincal.cli` with a ``register(subparsers)``
function; :data:`COMMAND_MODULES` lists them in the order ``pincal --help`` shows. :func:`main`
turns a :class:`PincalError` (bad input) into one line on stderr and exit code 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from pincal._version import __version__
from pincal.exceptions import PincalError

Command = Callable[[argparse.Namespace], int]

#: Modules of pincal.cli, each adding one or more subcommands.
COMMAND_MODULES = ("calibrate", "simulate", "view", "info", "export", "select_poses")


class OneLineParser(argparse.ArgumentParser):
    """argparse's parser whose errors are one line (no usage block), exit 2, like every other bad input."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (see PROG --help)`` on stderr and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = OneLineParser(
        prog="pincal",
        description="Kinematic calibration of serial robots for Pinocchio (POE model, IGWO + LM).",
    )
    parser.add_argument("--version", action="version", version=f"pincal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"pincal.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pincal`` command; returns the exit code (a bad option: 2 and one line, never SystemExit).

    Ctrl-C anywhere (even in a dependency that catches it) exits 130 with one line and leaves
    no partial or replaced output: the SIGINT handler sets :data:`pincal.files.INTERRUPTED`,
    which every writer checks before its final rename.
    """
    from pincal.files import INTERRUPTED
    from pincal.output.folders import release_all

    INTERRUPTED.clear()
    previous = _install_interrupt_handler(INTERRUPTED)
    command = "COMMAND"
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # a bad option (one line, see OneLineParser), --help, --version
            return 0 if exc.code is None else exc.code if isinstance(exc.code, int) else 2
        command = args.command or command
        func: Command | None = getattr(args, "func", None)
        if func is None:
            parser.print_help()
            return 2
        return func(args)
    except PincalError as exc:
        print(f"pincal {command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pincal {command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `pincal demo | head`: the reader left; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    finally:
        release_all()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _install_interrupt_handler(flag: threading.Event) -> Any:
    """Make SIGINT set ``flag`` and raise ``KeyboardInterrupt``; returns the previous handler.

    Returns None (and changes nothing) off the main thread, where Python allows no handler.
    """

    def handler(signum: int, frame: Any) -> None:
        flag.set()
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, handler)
