"""``pincal info``: a robot's chain and POE table, its frames, or the robot names pincal knows."""

from __future__ import annotations

import argparse

import pinocchio as pin

from pincal.cli.common import add_robot_arguments, model_from_arguments, poe_from_arguments
from pincal.exceptions import InputError
from pincal.kinematics.robots import known_robots


def frames_table(model: pin.Model, likely: list[str]) -> str:
    """One line per frame of a Pinocchio model: index, name, type, parent joint; likely tool frames marked."""
    from pincal.kinematics.tables import format_table

    rows = []
    for k, f in enumerate(model.frames):
        kind = str(f.type).rsplit(".", 1)[-1]
        joint = model.names[f.parentJoint]
        rows.append([k, f.name, kind, joint, "likely tool frame" if f.name in likely else ""])
    return format_table(["frame", "name", "type", "parent joint", ""], rows)


def cmd_info(args: argparse.Namespace) -> int:
    """Print a robot's chain and POE table, its frames (``--frames``) or the known robot names (``--list``)."""
    from pincal.kinematics.robots import likely_tool_frames
    from pincal.kinematics.tables import poe_table

    if args.list:
        if args.urdf or args.robot:
            raise InputError("--list lists the robot names pincal can load; for a robot's frames give --frames")
        print("\n".join(known_robots()))
        return 0
    if args.frames or (args.urdf and not args.tool_frame):
        model, label, _ = model_from_arguments(args)
        likely = likely_tool_frames(model)
        print(f"robot: {label}, {model.nframes} frames; likely tool frames: {', '.join(likely) or 'none found'}")
        print()
        print(frames_table(model, likely))
        if not args.frames:
            print()
            print("give --tool-frame (and --base-frame) for the chain and its POE table")
        return 0
    poe, label = poe_from_arguments(args)
    print(f"robot: {label}")
    print(f"chain: {poe.base_frame!r} -> {poe.tool_frame!r}, {poe.n_joints} joints: {', '.join(poe.joint_names)}")
    print()
    print(poe_table(poe))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``info``."""
    info = sub.add_parser("info", help="print a robot's chain and POE twist table, or its frames")
    add_robot_arguments(info)
    what = info.add_mutually_exclusive_group()
    what.add_argument("--list", action="store_true", help="list the robot names pincal can load")
    what.add_argument(
        "--frames", action="store_true", help="list the robot's frames, likely tool frames marked (no chain needed)"
    )
    info.set_defaults(func=cmd_info)
