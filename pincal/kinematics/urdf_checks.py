"""Checks of a URDF before and after Pinocchio parses it.

Before the parse (:func:`check_urdf_text`, on the file's text):

- UTF-8 text (Pinocchio keeps other bytes in its names, which Python cannot decode);
- its size and number of ``<joint`` elements (:data:`pincal.limits.URDF_BYTES`,
  :data:`pincal.limits.URDF_JOINTS`): Pinocchio's recursive parser overflows its stack and
  crashes (SIGSEGV, no message) near 4000 joints;
- XML entity references other than XML's five (``&amp;``, ``&lt;``, ...): urdfdom, Pinocchio's
  parser, does not expand them while other readers (yourdfpy, lxml) do, so the two would read
  different robots (a joint named ``&j;`` in one, ``joint_1`` in the other).

After the parse (:func:`check_urdf_model`): every joint and frame placement finite and within
:data:`MAX_ORIGIN_M`, every joint's lower limit at or below its upper limit and both within
:data:`MAX_JOINT_LIMIT`, every link mass
from 0 to :data:`MAX_LINK_MASS_KG`, so that no number downstream overflows.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError
from pincal.limits import URDF_BYTES, URDF_JOINTS

#: Joint origins and frame placements farther than this from their parent are refused [m]
#: (the same bound as measured positions).
MAX_ORIGIN_M = 1e6
#: Link masses above this are refused [kg] (the heaviest industrial arms weigh a few tonnes).
MAX_LINK_MASS_KG = 1e5
#: Joint limits beyond this are refused [rad or m] (multi-turn joints reach tens of radians).
MAX_JOINT_LIMIT = 1e4

_COMMENT = re.compile(r"<!--.*?-->", re.S)
_JOINT = re.compile(r"<joint\b")
_ENTITY = re.compile(r"&(?!(?:amp|lt|gt|quot|apos|#[0-9]+|#x[0-9a-fA-F]+);)([A-Za-z_:][\w.:-]*);")


def check_urdf_text(path: Path, text: str | None = None) -> None:
    """Check a URDF's size, joint count and entity references before it is parsed.

    Args:
        path: the URDF file (or the xacro file ``text`` is the expansion of).
        text: the URDF text when it is not the file's (a xacro expansion), else None.

    Raises:
        InputError: naming the file (and the line of an entity) and what to change.
    """
    if text is None:
        URDF_BYTES.check(path.stat().st_size, str(path))
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:  # Pinocchio would keep the bytes in its names, which Python cannot read
            raise InputError(f"{path}: not a URDF Pinocchio can read (not UTF-8 at byte {exc.start})") from None
    else:
        URDF_BYTES.check(len(text.encode("utf-8")), f"{path} (expanded)")
    text = _COMMENT.sub(lambda m: "\n" * m.group().count("\n"), text)
    URDF_JOINTS.check(len(_JOINT.findall(text)), str(path))
    entity = _ENTITY.search(text)
    if entity is not None:
        line = text.count("\n", 0, entity.start()) + 1
        raise InputError(
            f"{path}: not a URDF Pinocchio can read (line {line}: the XML entity {entity.group()} is not expanded by "
            "Pinocchio's parser, urdfdom, though other tools expand it; write its value instead)"
        )


def check_urdf_model(model: pin.Model, path: Path) -> pin.Model:
    """Check the numbers of a parsed URDF: placements, limits, masses; return the model.

    Raises:
        InputError: naming the file, the joint or frame, and the value.
    """
    for j in range(1, model.njoints):
        _check_placement(model.jointPlacements[j], path, f"joint {model.names[j]!r}")
        mass = float(model.inertias[j].mass)
        lever = np.abs(model.inertias[j].lever)
        if not (0 <= mass <= MAX_LINK_MASS_KG) or not np.all(lever <= MAX_ORIGIN_M):  # NaN fails too
            raise InputError(
                f"{path}: the link of joint {model.names[j]!r}: mass {mass:g} kg or centre of mass not finite, "
                f"negative or too large (at most {MAX_LINK_MASS_KG:g} kg and {MAX_ORIGIN_M:g} m)"
            )
        joint = model.joints[j]
        if joint.nq == 1 and joint.nv == 1:  # revolute, prismatic (continuous joints have no limits)
            lower, upper = float(model.lowerPositionLimit[joint.idx_q]), float(model.upperPositionLimit[joint.idx_q])
            if not (-MAX_JOINT_LIMIT <= lower <= upper <= MAX_JOINT_LIMIT):  # NaN fails too
                what = (
                    f"lower limit {lower:g} above the upper limit {upper:g}"
                    if lower > upper
                    else f"limits [{lower:g}, {upper:g}] not within +-{MAX_JOINT_LIMIT:g}"
                )
                raise InputError(f"{path}: joint {model.names[j]!r}: {what} (URDF <limit lower upper>, rad or m)")
    for frame in model.frames:
        _check_placement(frame.placement, path, f"frame {frame.name!r}")
    return model


def _check_placement(placement: pin.SE3, path: Path, what: str) -> None:
    values = np.concatenate([placement.translation, placement.rotation.ravel()])
    if not np.all(np.isfinite(values)) or np.abs(placement.translation).max() > MAX_ORIGIN_M:
        shown = ", ".join(f"{v:.6g}" for v in placement.translation)
        raise InputError(
            f"{path}: {what}: origin ({shown}) m is not finite or beyond {MAX_ORIGIN_M:g} m from its parent"
        )
