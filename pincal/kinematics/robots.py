"""Robot descriptions: the packaged TX60 and the robots of example-robot-data."""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import pinocchio as pin

from pincal.exceptions import InputError, RobotNotFound
from pincal.kinematics.urdf_checks import check_urdf_model, check_urdf_text


@dataclass(frozen=True)
class RobotFrames:
    """Default calibration frames of a known robot (``base=None``: the model's root frame)."""

    tool: str
    base: str | None = None


#: Robots whose URDF ships inside pincal (``urdf/`` in the source tree).
PACKAGED_URDFS = {"tx60": "tx60.urdf"}

#: Default base and tool frames per robot name, used by :func:`default_frames`.
DEFAULT_FRAMES = {
    "tx60": RobotFrames(tool="flange", base="shoulder"),
    "ur3": RobotFrames(tool="tool0"),
    "ur5": RobotFrames(tool="tool0"),
    "ur10": RobotFrames(tool="tool0"),
    "panda": RobotFrames(tool="panda_hand_tcp"),
    "kinova": RobotFrames(tool="j2s6s200_end_effector"),
    "xarm7": RobotFrames(tool="link_eef"),
    "z1": RobotFrames(tool="gripperStator"),
    # a mobile manipulator: the prismatic torso and the 7-joint arm, measured from the mobile base
    "tiago": RobotFrames(tool="arm_tool_link", base="base_link"),
}


def urdf_dir() -> Path:
    """Folder holding the packaged robot descriptions.

    Installed, they live in ``pincal/urdf`` (the wheel maps the source tree's
    top-level ``urdf/`` there); from a source checkout they are read in place.
    """
    installed = Path(str(resources.files("pincal"))) / "urdf"
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parents[2] / "urdf"


def _erd_names() -> list[str]:
    import example_robot_data as erd

    return sorted(erd.robots_loader.ROBOTS)


def known_robots() -> list[str]:
    """Names :func:`load_robot` accepts: pincal's own, then example-robot-data's."""
    return sorted(PACKAGED_URDFS) + [n for n in _erd_names() if n not in PACKAGED_URDFS]


def _erd_files(name: str) -> tuple[Path, Path | None] | None:
    """The URDF (and SRDF) of an example-robot-data name, found without building the robot.

    Building it (``example_robot_data.load``) also loads every visual and collision mesh, which
    takes 0.5-1.2 s per robot; pincal needs the kinematic model only. None where the loader
    class builds its robot its own way (an SDF file, or its own ``__init__``).

    Raises:
        RobotNotFound: the name is unknown.
    """
    import example_robot_data as erd

    loaders = erd.robots_loader
    if name not in loaders.ROBOTS:
        raise RobotNotFound(name, known_robots())
    cls = loaders.ROBOTS[name]
    own_init = any("__init__" in vars(c) for c in cls.__mro__ if c not in (loaders.RobotLoader, object))
    if not cls.urdf_filename or cls.sdf_filename or own_init:
        return None
    relative = os.path.join(cls.path, cls.urdf_subpath, cls.urdf_filename)
    model_path = cls.model_path or loaders.getModelPath(relative)
    srdf = Path(model_path, cls.path, cls.srdf_subpath, cls.srdf_filename) if cls.srdf_filename else None
    return Path(model_path, relative), srdf


def robot_urdf_path(name: str) -> Path:
    """Path of the URDF behind a robot name (packaged or from example-robot-data)."""
    if name in PACKAGED_URDFS:
        return urdf_dir() / PACKAGED_URDFS[name]
    files = _erd_files(name)
    if files is not None:
        return files[0]
    import example_robot_data as erd

    return Path(erd.robots_loader.ROBOTS[name]().df_path)


def load_robot(name: str) -> pin.Model:
    """Load a robot's kinematic model by name.

    Args:
        name: ``"tx60"`` (pincal's packaged Staubli TX60) or any robot of
            example-robot-data (``"ur5"``, ``"ur10"``, ``"panda"``, ...).

    Returns:
        The ``pin.Model`` (fixed base; example-robot-data's free-flyer robots keep their
        free-flyer root), as ``example_robot_data.load(name).model`` builds it: its SRDF's
        reference configurations and rotor parameters included, its meshes not loaded.

    Raises:
        RobotNotFound: the name is unknown; the message lists the valid names.
    """
    if name in PACKAGED_URDFS:
        return pin.buildModelFromUrdf(str(urdf_dir() / PACKAGED_URDFS[name]))
    files = _erd_files(name)
    if files is None:
        import example_robot_data as erd

        return erd.load(name).model
    import example_robot_data as erd

    urdf, srdf = files
    cls = erd.robots_loader.ROBOTS[name]
    if cls.free_flyer:
        model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    else:
        model = pin.buildModelFromUrdf(str(urdf))
    # What RobotLoader (example-robot-data 5.0.0) does to the model beyond parsing the URDF.
    if srdf is not None:  # its readParamsFromSrdf
        if cls.has_rotor_parameters:
            pin.loadRotorParameters(model, str(srdf), False)
        model.armature = model.rotorInertia * model.rotorGearRatio**2
        pin.loadReferenceConfigurations(model, str(srdf), False)
    if cls.free_flyer:  # its addFreeFlyerJointLimits
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        lower[:7], upper[:7] = -1.0, 1.0
        model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    return model


def default_frames(name: str) -> RobotFrames | None:
    """Default ``(tool, base)`` frames for a known robot name, or ``None``."""
    return DEFAULT_FRAMES.get(name)


def load_urdf(path: str | Path, xacro_args: Mapping[str, str] | None = None) -> pin.Model:
    """Build a fixed-base ``pin.Model`` from a URDF file, or from a xacro file expanded by xacro.

    Args:
        path: a URDF file, or a xacro file (name ending in ``.xacro``, e.g. ``ur.urdf.xacro``),
            expanded by :func:`pincal.kinematics.xacro_files.expand_xacro`.
        xacro_args: the xacro arguments ``{name: value}`` (``xacro file name:=value``); only
            for a xacro file.

    Raises:
        InputError: the file is missing, xacro cannot expand it, Pinocchio cannot parse it, or it
            fails a check of :mod:`pincal.kinematics.urdf_checks` (the message names the file).
    """
    from pincal.kinematics.xacro_files import expand_xacro, is_xacro

    path = Path(path)
    xml = None
    if is_xacro(path):
        xml = expand_xacro(path, xacro_args)
    elif xacro_args:
        raise InputError(f"{path}: xacro arguments apply to a .xacro file, and this is a URDF")
    elif not path.is_file():
        raise InputError(f"{path}: no such URDF file")
    check_urdf_text(path, xml)  # sizes and entities first: Pinocchio's parser crashes on very long chains
    with _captured_stderr() as said:
        try:
            model = pin.buildModelFromUrdf(str(path)) if xml is None else pin.buildModelFromXML(xml)
        except (RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            reason = "; ".join(said())
            what = "a URDF" if xml is None else "a xacro file whose expansion"
            raise InputError(
                f"{path}: not {what} Pinocchio can read ({first}{': ' if reason else ''}{reason})"
            ) from exc
        if said():  # urdfdom skipped a malformed element and went on; yourdfpy and ROS tools would refuse it
            raise InputError(f"{path}: not a URDF Pinocchio can read in full (urdfdom skipped: {'; '.join(said())})")
    return check_urdf_model(model, path)


def error_reason(exc: BaseException) -> str:
    """The message of a C++ exception without its source locations (file, function, line), in one line.

    coal's mesh loader raises ``From file: .../assimp.cpp / in function: ... / at line: 91 /
    message: Could not load resource ...``: only what follows ``message:`` tells the user anything.
    """
    kept = []
    for line in str(exc).strip().splitlines():
        line = line.strip()
        if not line or re.match(r"(From file:|in function:|at line:?\s*\d+)", line):
            continue
        kept.append(line.removeprefix("message:").strip())
    return "; ".join(kept) if kept else type(exc).__name__


@contextlib.contextmanager
def _captured_stderr() -> Iterator[Callable[[], list[str]]]:
    """Capture what C++ code (urdfdom) prints on file descriptor 2; yields a function returning its lines.

    urdfdom prints ``Error: ...`` and ``at line N in .../model.cpp`` before raising; pincal puts
    the reason into its own one-line error instead and drops the C++ source locations. What was
    printed by a parse that succeeds is passed on to stderr (without the source locations).
    """
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no file descriptor 2: nothing to capture
        yield lambda: []
        return
    lines: list[str] = []
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 2)

        def read() -> list[str]:
            capture.seek(0)
            text = capture.read().decode("utf-8", "replace")
            lines[:] = [
                line.strip().removeprefix("Error:").strip()
                for line in text.splitlines()
                if line.strip() and not re.match(r"\s*at line \d+ in \S+\.(cpp|hpp|h|hxx)\s*$", line)
            ]
            return lines

        failed = True
        try:
            yield read
            failed = False
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if not failed and read():
                print("\n".join(lines), file=sys.stderr)


#: Words in a frame name that suggest a tool frame (matched case-insensitively).
TOOL_FRAME_WORDS = ("tcp", "tool", "flange", "eef", "ee_", "end_effector", "effector", "hand", "gripper")


def likely_tool_frames(model: pin.Model) -> list[str]:
    """Frames a tool frame is likely to be, most likely first.

    The candidates are the ends of the kinematic tree: frames no other frame hangs from and
    that move with at least one joint. Those whose name holds a word of
    :data:`TOOL_FRAME_WORDS` come first; the rest keep the model's order.
    """
    parents = {f.parentFrame for f in model.frames}
    ends = [k for k, f in enumerate(model.frames) if k not in parents and f.parentJoint != 0]
    return [model.frames[k].name for k in sorted(ends, key=lambda k: not _tool_like(model.frames[k].name))]


def frames_tool_first(model: pin.Model) -> list[str]:
    """Every frame name of the model, :func:`likely_tool_frames` first, then the others in order."""
    likely = likely_tool_frames(model)
    return likely + [f.name for f in model.frames if f.name not in likely]


def _tool_like(name: str) -> bool:
    lowered = name.lower() + "_"
    return any(word in lowered for word in TOOL_FRAME_WORDS)


def check_tool_frame(model: pin.Model, tool_frame: str) -> None:
    """Refuse, before any fitting, a tool frame that a calibrated URDF cannot move: a joint's own frame.

    The export moves the tool frame through the ``<origin>`` of the fixed joint it hangs from; a
    joint's own frame (or its child link's, e.g. UR's ``wrist_3_link``) has only the joint's
    origin, which must keep the joint axis, so it cannot take the calibrated tool's offset.

    Raises:
        InputError: naming the frames that hang from the same joint by a fixed joint (e.g.
            ``tool0``), which differ from it by a fixed offset and can be calibrated instead.
    """
    if not model.existFrame(tool_frame):
        return  # PoeModel.from_pinocchio names the valid frames
    frame = model.frames[model.getFrameId(tool_frame)]
    if _hangs_from_fixed_joint(model, frame):
        return
    joint = frame.parentJoint
    fixed = [f.name for f in model.frames if f.parentJoint == joint and _hangs_from_fixed_joint(model, f)]
    ranked = [name for name in likely_tool_frames(model) if name in fixed] + fixed
    names = list(dict.fromkeys(n for n in ranked if model.frames[model.getFrameId(n)].type == pin.FrameType.BODY))
    instead = (
        f"calibrate one that hangs from it by a fixed joint instead: {', '.join(names)}"
        if names
        else f"add a fixed joint and a tool link below {tool_frame!r} to the URDF and calibrate that link"
    )
    raise InputError(
        f"tool frame {tool_frame!r} is the frame of joint {model.names[joint]!r} itself, which a calibrated URDF "
        f"cannot move (its origin must keep the joint axis); {instead}"
    )


def _hangs_from_fixed_joint(model: pin.Model, frame: pin.Frame) -> bool:
    """A fixed joint's frame, or a link placed by one."""
    if frame.type == pin.FrameType.FIXED_JOINT:
        return True
    if frame.type == pin.FrameType.BODY and frame.parentFrame < len(model.frames):
        parent = model.frames[frame.parentFrame]
        return parent is not frame and parent.type != pin.FrameType.JOINT and _hangs_from_fixed_joint(model, parent)
    return False
