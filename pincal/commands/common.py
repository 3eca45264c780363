"""Arguments and helpers shared by the subcommands."""

from __future__ import annotations

import argparse

from ..exceptions import InputError
from ..poe import PoeModel
from ..robots import default_frames, load_robot, load_urdf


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
    robot = getattr(args, "robot", None)
    if args.urdf and robot:
        raise InputError("give a robot name or --urdf, not both")
    if args.urdf:
        model, label, frames = load_urdf(args.urdf), str(args.urdf), None
    else:
        name = robot or args.default_robot
        if name is None:
            raise InputError("name a robot or give --urdf")
        model, label, frames = load_robot(name), name, default_frames(name)
    tool = args.tool_frame or (frames.tool if frames else None)
    if tool is None:
        raise InputError(f"{label}: give --tool-frame (no default tool frame is known for it)")
    base = args.base_frame or (frames.base if frames and not args.tool_frame else None)
    return PoeModel.from_pinocchio(model, tool, base), label


# ---------------------------------------------------------------------- argument types
def seed_value(text: str) -> int:
    """A ``--seed``: an integer from 0 to 2**63 - 1 (numpy's generators take no negative seed)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"{text}: a seed is an integer from 0 to 2**63 - 1")
    return value


def port_value(text: str) -> int:
    """A ``--port``: a TCP port from 1 to 65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text}: a port is an integer from 1 to 65535")
    return value


def seconds_value(text: str) -> float:
    """A ``--duration``: a finite number of seconds, zero or more."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 <= value < 1e9:
        raise argparse.ArgumentTypeError(f"{text}: a duration is a finite number of seconds, zero or more")
    return value


def positive_value(text: str) -> float:
    """A finite positive number (``--factor``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < 1e12:
        raise argparse.ArgumentTypeError(f"{text}: expected a finite positive number")
    return value
