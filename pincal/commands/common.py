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
