"""Arguments and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.kinematics.robots import RobotFrames, default_frames, likely_tool_frames, load_robot, load_urdf


def info(args: argparse.Namespace, message: str) -> None:
    """Print a progress or status line on stderr unless ``--quiet``."""
    if not args.quiet:
        print(message, file=sys.stderr)


def add_robot_arguments(parser: argparse.ArgumentParser, default_robot: str | None = "tx60") -> None:
    """``ROBOT | --urdf U``, ``--tool-frame``, ``--base-frame``: how every command names a chain."""
    parser.add_argument(
        "robot",
        nargs="?",
        default=None,
        help=f"robot name: 'tx60' (packaged) or an example-robot-data name (default: {default_robot})",
    )
    parser.add_argument("--urdf", help="URDF file of the robot, or a .xacro file (instead of a robot name)")
    add_xacro_argument(parser)
    parser.add_argument("--tool-frame", help="tool frame {H} (default: the robot's usual tool frame)")
    parser.add_argument("--base-frame", help="base frame {S} (default: the robot's usual base, else the root)")
    parser.set_defaults(default_robot=default_robot)


def add_xacro_argument(parser: argparse.ArgumentParser) -> None:
    """``--xacro-arg name:=value`` (repeatable): the arguments of a ``--urdf`` xacro file."""
    parser.add_argument(
        "--xacro-arg",
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="argument of a .xacro --urdf, as on xacro's command line (repeatable; default: the file's defaults)",
    )


def xacro_arguments(args: argparse.Namespace) -> dict[str, str]:
    """The ``--xacro-arg`` values as ``{name: value}``; an error without a xacro ``--urdf``."""
    from pincal.kinematics.xacro_files import is_xacro, parse_xacro_arguments

    given = parse_xacro_arguments(getattr(args, "xacro_arg", None))
    urdf = getattr(args, "urdf", None)
    if given and not (urdf and is_xacro(urdf)):
        raise InputError("--xacro-arg needs --urdf FILE.xacro (a xacro robot description)")
    return given


def model_from_arguments(args: argparse.Namespace) -> tuple[pin.Model, str, RobotFrames | None]:
    """The Pinocchio model the robot arguments name, a label for reports and its default frames (or None)."""
    robot = getattr(args, "robot", None)
    if args.urdf and robot:
        raise InputError("give a robot name or --urdf, not both")
    xacro_arguments(args)  # --xacro-arg without a xacro file is an error
    if args.urdf:
        return load_urdf(args.urdf, xacro_arguments(args)), str(args.urdf), None
    name = robot or args.default_robot
    if name is None:
        raise InputError("name a robot or give --urdf")
    return load_robot(name), name, default_frames(name)


def poe_from_arguments(args: argparse.Namespace) -> tuple[PoeModel, str]:
    """Build the POE model the robot arguments name; returns it and a label for reports."""
    model, label, frames = model_from_arguments(args)
    tool = args.tool_frame or (frames.tool if frames else None)
    if tool is None:
        likely = likely_tool_frames(model)
        listing = f"pincal info {'--urdf ' if args.urdf else ''}{label} --frames"
        raise InputError(
            f"{label}: give --tool-frame (no default tool frame is known for it); likely tool frames: "
            f"{', '.join(likely) if likely else 'none found'} (every frame: {listing})"
        )
    base = args.base_frame or (frames.base if frames and not args.tool_frame else None)
    return PoeModel.from_pinocchio(model, tool, base), label


def note_ignored_columns(path: object, ignored: Sequence[str], quiet: bool = False) -> None:
    """Say on stderr which columns of a configurations or targets file were read past (none: nothing)."""
    if ignored and not quiet:
        print(f"{path}: columns not used here: {', '.join(ignored)}", file=sys.stderr)


def joints_value(text: str, poe: PoeModel, option: str) -> np.ndarray:
    """``Q1,...,QN`` of an option: one value per chain joint, deg (mm for prismatic joints) -> ``(n,)`` [rad or m]."""
    units = ["mm" if kind == PRISMATIC else "deg" for kind in poe.joint_kinds]
    expected = f"{poe.n_joints} comma-separated values, one per joint ({', '.join(units)})"
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise InputError(f"{option} {text}: expected {expected}") from None
    if values.shape != (poe.n_joints,) or not np.all(np.isfinite(values)):
        raise InputError(f"{option} {text}: expected {expected}")
    return np.where([kind == PRISMATIC for kind in poe.joint_kinds], values * 1e-3, np.radians(values))


def add_workspace_arguments(parser: argparse.ArgumentParser) -> None:
    """``--z-min`` and ``--box``: where the tool origin may go, in the base frame [mm]."""
    parser.add_argument(
        "--z-min",
        type=_height_value,
        metavar="MM|none",
        help="lowest tool-origin height in the base frame [mm], e.g. the floor or table; 'none': no limit "
        "(default for random poses, without --box: the robot's floor, the xy plane of its root frame; "
        "simulate's TX60: the embedded data's box)",
    )
    parser.add_argument(
        "--box",
        type=float,
        nargs=6,
        metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
        help="box the tool origin must stay in, lower then upper corner in the base frame [mm] (default: none)",
    )


def _height_value(text: str) -> float:
    """A ``--z-min``: a finite height [mm], or ``none`` (no limit: minus infinity)."""
    if text.strip().lower() == "none":
        return -np.inf
    return _number(text, float, np.isfinite, "expected a finite height [mm] or 'none'")


def workspace_from_arguments(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray] | None:
    """The ``(lower, upper)`` box [m] that ``--box`` and ``--z-min`` give, or None when neither is (or ``none``)."""
    if args.box is None and (args.z_min is None or args.z_min == -np.inf):
        return None
    lower, upper = np.full(3, -np.inf), np.full(3, np.inf)
    if args.box is not None:
        corners = np.asarray(args.box, dtype=float) * 1e-3
        lower, upper = corners[:3], corners[3:]
        if not np.all(np.isfinite(corners)) or np.any(lower >= upper):
            raise InputError(f"--box {' '.join(f'{v:g}' for v in args.box)}: expected X0 Y0 Z0 below X1 Y1 Z1 [mm]")
    if args.z_min is not None:
        lower[2] = max(lower[2], args.z_min * 1e-3)
        if lower[2] >= upper[2]:
            raise InputError(f"--z-min {args.z_min:g} mm: at or above the top of --box ({upper[2] * 1e3:g} mm)")
    return lower, upper


def random_workspace(args: argparse.Namespace, poe: PoeModel) -> tuple[tuple[np.ndarray, np.ndarray] | None, str]:
    """The workspace of random poses: ``--box``/``--z-min``, else the robot's floor; and a line saying which.

    Without either option the tool origin stays above the robot's floor
    (:func:`pincal.measurements.simulation.floor_box`), and the line says so and how to change it.
    """
    from pincal.measurements.simulation import floor_box

    given = workspace_from_arguments(args)
    if given is not None or args.box is not None or args.z_min is not None:
        return given, "" if given is None else describe_workspace(given)
    floor = floor_box(poe)
    if floor is None:
        return None, (
            f"no default floor: the base frame {poe.base_frame!r} is tilted from the root frame (give --z-min or --box)"
        )
    return floor, (
        f"{describe_workspace(floor)}, above the robot's floor (the xy plane of its root frame; "
        "the default: --z-min MM or --box to change it, --z-min none for no limit)"
    )


def describe_workspace(box: tuple[np.ndarray, np.ndarray]) -> str:
    """``tool origin z >= -300 mm`` or the box's corners, in mm (base frame)."""
    lower, upper = box
    if np.all(np.isinf(lower[:2])) and np.all(np.isinf(upper)):
        return f"tool origin z >= {lower[2] * 1e3 + 0.0:g} mm (base frame)"
    lo = ", ".join(f"{v * 1e3:g}" for v in lower)
    hi = ", ".join(f"{v * 1e3:g}" for v in upper)
    return f"tool origin in the box ({lo})..({hi}) mm (base frame)"


def add_sensor_pose_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--sensor-pose X Y Z ROLL PITCH YAW`` or ``X Y Z QX QY QZ QW``: a sensor's mounting on the tool."""
    parser.add_argument(
        "--sensor-pose",
        type=float,
        nargs="+",
        metavar="V",
        help=f"{what}: the sensor frame in the tool frame, X Y Z [mm] then either ROLL PITCH YAW [deg] (URDF rpy: "
        "about the tool's x, y, z axes in that order) or a unit quaternion QX QY QZ QW "
        "(docs/guide/tracker-free.md)",
    )


def sensor_pose_from_arguments(args: argparse.Namespace) -> np.ndarray | None:
    """The tool-from-sensor transform (4x4, SI) that ``--sensor-pose`` gives, or None without it.

    Raises:
        InputError: not 6 or 7 finite numbers, or a quaternion whose norm is not 1 (within 1e-6).
    """
    values = getattr(args, "sensor_pose", None)
    if values is None:
        return None
    v = np.asarray(values, dtype=float)
    given = " ".join(f"{x:g}" for x in values)
    if len(v) not in (6, 7) or not np.all(np.isfinite(v)):
        raise InputError(
            f"--sensor-pose {given}: expected X Y Z [mm] and ROLL PITCH YAW [deg] (6 numbers) "
            "or X Y Z [mm] and a quaternion QX QY QZ QW (7 numbers)"
        )
    if len(v) == 6:
        rotation = pin.rpy.rpyToMatrix(*np.radians(v[3:]))
    else:
        if abs(np.linalg.norm(v[3:]) - 1.0) > 1e-6:
            raise InputError(f"--sensor-pose {given}: the quaternion QX QY QZ QW must have norm 1 (within 1e-6)")
        rotation = pin.Quaternion(v[6], v[3], v[4], v[5]).toRotationMatrix()
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, v[:3] * 1e-3
    return pose


# ---------------------------------------------------------------------- argument types
def _number(text: str, kind: type, ok: Callable[[float], bool], expected: str) -> Any:
    """``text`` as an ``int`` or ``float`` for which ``ok`` holds, else an argparse error saying what was expected."""
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"{text}: {expected}")
    return value


def seed_value(text: str) -> int:
    """A ``--seed``: an integer from 0 to 2**63 - 1 (numpy's generators take no negative seed)."""
    return _number(text, int, lambda v: 0 <= v < 2**63, "a seed is an integer from 0 to 2**63 - 1")


def port_value(text: str) -> int:
    """A ``--port``: a TCP port from 1 to 65535."""
    return _number(text, int, lambda v: 1 <= v <= 65535, "a port is an integer from 1 to 65535")


def seconds_value(text: str) -> float:
    """A ``--duration``: a finite number of seconds, zero or more."""
    return _number(text, float, lambda v: 0 <= v < 1e9, "a duration is a finite number of seconds, zero or more")


def positive_value(text: str) -> float:
    """A finite positive number (``--factor``)."""
    return _number(text, float, lambda v: 0 < v < 1e12, "expected a finite positive number")


def bounded_value(low: float, high: float, unit: str) -> Callable[[str], float]:
    """An argument type: a number from ``low`` to ``high`` in ``unit`` (NaN and infinities refused)."""

    def parse(text: str) -> float:
        return _number(text, float, lambda v: low <= v <= high, f"expected a number from {low:g} to {high:g} {unit}")

    parse.__name__ = f"number [{unit}]"  # argparse's name of the type in its own errors
    return parse
