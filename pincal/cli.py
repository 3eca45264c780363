"""The ``pincal`` command line.

Every subcommand is a function ``(args) -> int``; :func:`main` turns a :class:`PincalError`
into one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from . import __version__
from .exceptions import InputError, PincalError
from .poe import PoeModel
from .robots import default_frames, known_robots, load_robot, load_urdf

Command = Callable[[argparse.Namespace], int]


def add_robot_arguments(parser: argparse.ArgumentParser, default_robot: str | None = "tx60") -> None:
    """``ROBOT | --urdf U``, ``--tool-frame``, ``--base-frame``: how every command names a chain."""
    parser.add_argument(
        "robot",
        nargs="?",
        default=None,
        help=f"robot name: 'tx60' (packaged) or an example-robot-data name (default: {default_robot})",
    )
    parser.add_argument("--urdf", help="URDF file of the robot (instead of a robot name)")
    parser.add_argument("--tool-frame", help="tool frame {H} (default: the robot's usual tool frame)")
    parser.add_argument("--base-frame", help="base frame {S} (default: the robot's usual base, else the root)")
    parser.set_defaults(default_robot=default_robot)


def poe_from_arguments(args: argparse.Namespace) -> tuple[PoeModel, str]:
    """Build the POE model the robot arguments name; returns it and a label for reports."""
    if args.urdf and args.robot:
        raise InputError("give a robot name or --urdf, not both")
    if args.urdf:
        model, label, frames = load_urdf(args.urdf), str(args.urdf), None
    else:
        name = args.robot or args.default_robot
        if name is None:
            raise InputError("name a robot or give --urdf")
        model, label, frames = load_robot(name), name, default_frames(name)
    tool = args.tool_frame or (frames.tool if frames else None)
    if tool is None:
        raise InputError(f"{label}: give --tool-frame (no default tool frame is known for it)")
    base = args.base_frame or (frames.base if frames and not args.tool_frame else None)
    return PoeModel.from_pinocchio(model, tool, base), label


def cmd_info(args: argparse.Namespace) -> int:
    """Print a robot's chain and POE table."""
    from .tables import poe_table

    if args.list:
        print("\n".join(known_robots()))
        return 0
    poe, label = poe_from_arguments(args)
    print(f"robot: {label}")
    print(f"chain: {poe.base_frame!r} -> {poe.tool_frame!r}, {poe.n_joints} joints: {', '.join(poe.joint_names)}")
    print()
    print(poe_table(poe))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pincal",
        description="Kinematic calibration of serial robots for Pinocchio (POE model, IGWO + LM).",
    )
    parser.add_argument("--version", action="version", version=f"pincal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    info = sub.add_parser("info", help="print a robot's chain and POE twist table")
    add_robot_arguments(info)
    info.add_argument("--list", action="store_true", help="list the robot names pincal can load")
    info.set_defaults(func=cmd_info)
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


if __name__ == "__main__":
    sys.exit(main())
