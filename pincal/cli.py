"""The ``pincal`` command line.

Each subcommand lives in a module of :mod:`pincal.commands` with a ``register(subparsers)``
function; :data:`COMMAND_MODULES` lists them in the order ``pincal --help`` shows. :func:`main`
turns a :class:`PincalError` (bad input) into one line on stderr and exit code 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable, Sequence

from . import __version__
from .exceptions import PincalError

Command = Callable[[argparse.Namespace], int]

#: Modules of pincal.commands, each adding one or more subcommands.
COMMAND_MODULES = ("calibrate", "view", "info", "export", "select_poses")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pincal",
        description="Kinematic calibration of serial robots for Pinocchio (POE model, IGWO + LM).",
    )
    parser.add_argument("--version", action="version", version=f"pincal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"pincal.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pincal`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Command | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return func(args)
    except PincalError as exc:
        print(f"pincal {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pincal {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `pincal demo | head`: the reader left; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
