"""``pincal info``: a robot's chain and POE table."""

from __future__ import annotations

import argparse

from ..robots import known_robots
from .common import add_robot_arguments, poe_from_arguments


def cmd_info(args: argparse.Namespace) -> int:
    """Print a robot's chain and POE table."""
    from ..tables import poe_table

    if args.list:
        print("\n".join(known_robots()))
        return 0
    poe, label = poe_from_arguments(args)
    print(f"robot: {label}")
    print(f"chain: {poe.base_frame!r} -> {poe.tool_frame!r}, {poe.n_joints} joints: {', '.join(poe.joint_names)}")
    print()
    print(poe_table(poe))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``info``."""
    info = sub.add_parser("info", help="print a robot's chain and POE twist table")
    add_robot_arguments(info)
    info.add_argument("--list", action="store_true", help="list the robot names pincal can load")
    info.set_defaults(func=cmd_info)
