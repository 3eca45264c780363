r"""The UR calibration file: a calibrated UR arm as the ``kinematics`` YAML that ur_description reads.

Universal Robots' ROS description (Universal_Robots_ROS2_Description, ``urdf/ur_macro.xacro``)
takes the six joint origins of the arm from a YAML file (``kinematics_params:=file``, default
``config/<ur_type>/default_kinematics.yaml``): under ``kinematics:``, one entry per joint,
``shoulder``, ``upper_arm``, ``forearm``, ``wrist_1``, ``wrist_2``, ``wrist_3``, each with
``x y z`` [m] and ``roll pitch yaw`` [rad], the ``<origin>`` of ``shoulder_pan_joint`` ...
``wrist_3_joint`` in its parent link (URDF convention, :math:`R = R_z(y) R_y(p) R_x(r)`), and a
``hash`` string that the driver compares with the robot's own calibration. Everything else of the
description (base_link -> base_link_inertia, wrist_3_link -> flange -> tool0, the axes) is fixed.

What six joint origins hold of a calibrated model. Each origin is a full pose, but the joint's
rotation about its own axis and its travel along it commute with the joint, so joint k's frame
:math:`M_k` (zero configuration) is free only up to a rotation and a shift along its axis
(absorbed by origin k+1): the origins hold every joint axis line (4 numbers each) and the joint
zero offsets, i.e. all the twists of the nearest URDF model. The tool frame hangs from
wrist_3_link by fixed joints the file does not touch, :math:`g_{SH} = M_6 T_{6H}`, and
:math:`M_6` is fixed by axis 6 up to the same two freedoms: of the tool's 6 numbers the file
holds 2 (its turn about axis 6 and its place along it) and not the other 4 (its tilt against
axis 6 and its offset across it). The deviation is then the constant tool-side transform

.. math:: C = (M_6 T_{6H})^{-1} g_{SH}, \qquad g(\theta) = g_{\text{file}}(\theta)\, C,

with :math:`M_6` chosen to make :math:`C` smallest: the twist part (about axis 6) of the rotation
:math:`M_6^{0\,-1} g_{SH} T_{6H}^{-1}` (swing-twist decomposition), the shift that brings the
tool origin nearest. :func:`ur_kinematics` returns :math:`C` (``tool_correction``, e.g. for the
TCP of the tool mounted on tool0) and the deviation from the calibrated model, which adds joint
gains, pitches and compliance (dropped, as in the URDF export).
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError
from pincal.files import write_files_atomically
from pincal.identification.metrics import ErrorStats
from pincal.kinematics import lie
from pincal.kinematics.compliance import with_compliance
from pincal.kinematics.nearest_urdf import nearest_urdf_model
from pincal.kinematics.poe import REVOLUTE, PoeModel
from pincal.output.models import ExportError, check_outputs, model_deviation, models_of
from pincal.output.sidecar import ROUND_TRIP_TOL
from pincal.output.urdf_text import rpy_from_matrix

#: ur_description's joints, base to tool, and the ``kinematics`` key of each joint's origin.
UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
UR_KEYS = ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")
#: The six numbers of each origin, in the file's order.
ORIGIN_FIELDS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True, eq=False)
class UrKinematics:
    """A calibrated UR arm as ur_description's six joint origins, and what they leave out.

    Attributes:
        origins: ``{"shoulder": pin.SE3, ...}``: each joint's ``<origin>`` in its parent link.
        joint_names: the chain's joints (ur_description's names, with their common prefix).
        tool_correction: :math:`C`, constant: the calibrated tool frame is the file's tool
            frame times :math:`C` (identity when the file holds the tool exactly).
        model: the description with the six origins put in (the model the file gives).
        deviation: tool pose deviation of ``model`` from the calibrated model on random
            configurations inside the joint limits (tool side, gains, pitches, compliance).
        tool_side_only: ``deviation`` without gains, pitches and compliance (only :math:`C`).
        max_gain_deviation: largest :math:`|g_i - 1|`; ``max_pitch_m_per_rad``: largest pitch.
        compliant_joints: joints with a compliance, which the file cannot hold.
        error_model: the calibration's error model (None for a bare PoeModel).
    """

    origins: dict[str, pin.SE3]
    joint_names: tuple[str, ...]
    tool_correction: pin.SE3
    model: PoeModel
    deviation: ErrorStats
    tool_side_only: ErrorStats
    max_gain_deviation: float
    max_pitch_m_per_rad: float
    compliant_joints: tuple[str, ...]
    error_model: str | None

    @property
    def exact(self) -> bool:
        """The file reproduces the calibrated model within 1e-9 m and rad."""
        return self.deviation.max_mm * 1e-3 <= ROUND_TRIP_TOL and math.radians(self.deviation.max_deg or 0.0) <= 1e-9

    def losses(self) -> list[str]:
        """What the file cannot hold, one line each, with its size (empty when exact)."""
        lines = []
        C = self.tool_correction
        offset, angle = float(np.linalg.norm(C.translation)), float(np.linalg.norm(pin.log3(C.rotation)))
        if max(offset, angle) > ROUND_TRIP_TOL:
            lines.append(
                f"the tool side: {offset * 1e3:.4f} mm, {math.degrees(angle):.5f} deg (tool0 of the file times "
                f"xyz {_numbers(C.translation)} m, rpy {_numbers(rpy_from_matrix(C.rotation))} rad is the calibrated "
                "tool frame: put it into the tool's TCP)"
            )
        if max(self.max_gain_deviation, self.max_pitch_m_per_rad) > ROUND_TRIP_TOL:
            lines.append(
                f"joint gains (up to {self.max_gain_deviation:.2e} from 1) and pitches (up to "
                f"{self.max_pitch_m_per_rad * 1e3:.3g} mm/rad)"
            )
        if self.compliant_joints:
            lines.append(f"the compliance of {', '.join(self.compliant_joints)} (deflection under gravity)")
        return lines

    def summary(self, path: Path | None = None) -> str:
        """A few labelled lines for the terminal."""
        d = self.deviation
        lines = [f"wrote {path} (ur_description kinematics: {', '.join(UR_KEYS)})"] if path else []
        lines.append(
            f"the file vs the calibrated model, {d.n} random configurations inside the joint limits: mean "
            f"{d.acpe_mm:.4f} mm, {d.acae_deg or 0.0:.5f} deg; max {d.max_mm:.4f} mm, {d.max_deg or 0.0:.5f} deg"
            + (" (exact)" if self.exact else "")
        )
        lines += [f"  it cannot hold {loss}" for loss in self.losses()]
        return "\n".join(lines)


def ur_kinematics(result: Any, n_samples: int = 1000, seed: int = 0) -> UrKinematics:
    """The six joint origins of ur_description for a calibrated UR arm (module docstring: the geometry).

    Args:
        result: an ``IdentificationResult``, a ``LoadedCalibration`` or a calibrated ``PoeModel``
            of a chain with ur_description's six revolute joints (any common name prefix).
        n_samples: random configurations for the deviations.
        seed: their seed.

    Raises:
        InputError: the chain is not a UR arm's (the message names the joints expected).
    """
    calibrated, nominal, em_name = models_of(result)
    _check_ur_chain(nominal)
    urdf_poe, residues = nearest_urdf_model(calibrated)
    model = nominal.model
    frames = urdf_poe.calibrated_joint_frames()
    tool_id = model.getFrameId(nominal.tool_frame)
    tool_in_last = model.frames[tool_id].placement  # fixed joints wrist_3_link -> tool0: the file keeps them
    frames[-1] = _last_joint_frame(frames[-1], nominal.local_axes[-1, 3:], urdf_poe.tool, tool_in_last)
    origins = dict(zip(UR_KEYS, _origins(nominal, frames), strict=True))
    described = _substituted(nominal, origins)
    correction = (pin.SE3(frames[-1]) * tool_in_last).inverse() * urdf_poe.tool
    gains = np.array([r.gain for r in residues])
    pitches = np.array([r.pitch_m_per_rad for r in residues])
    return UrKinematics(
        origins=origins,
        joint_names=nominal.joint_names,
        tool_correction=correction,
        model=described,
        deviation=model_deviation(calibrated, described, n_samples, seed),
        tool_side_only=model_deviation(with_compliance(urdf_poe, None), described, n_samples, seed),
        max_gain_deviation=float(np.abs(gains - 1).max()),
        max_pitch_m_per_rad=float(np.abs(pitches).max()),
        compliant_joints=() if calibrated.compliance is None else calibrated.compliance.compliant_joints,
        error_model=em_name,
    )


def write_ur_kinematics(
    result: Any,
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    n_samples: int = 1000,
    seed: int = 0,
    source: str = "",
) -> UrKinematics:
    """Write ur_description's kinematics YAML for a calibrated UR arm (whole or not at all).

    The file is read back (PyYAML, as xacro's ``load_yaml`` reads it), its origins put into the
    description and checked against :attr:`UrKinematics.model` within 1e-9 before it is renamed
    into place. Numbers are written at full precision (``repr``, always with a decimal point, so
    that YAML reads them as floats).

    Args:
        result: as :func:`ur_kinematics`.
        path: the YAML file to write.
        overwrite: replace an existing file.
        n_samples: random configurations for the deviations.
        seed: their seed.
        source: where the calibration came from, for the file's header comment.

    Returns:
        The :class:`UrKinematics` written.
    """
    path = Path(path)
    check_outputs([path], [], overwrite)
    ur = ur_kinematics(result, n_samples, seed)
    text = _yaml_text(ur, source)

    def check(staged: dict[Path, Path]) -> None:
        origins = read_ur_kinematics(staged[path])
        reloaded = _substituted(ur.model, origins)
        gap = model_deviation(with_compliance(ur.model, None), reloaded, 50, seed)
        if max(gap.max_mm * 1e-3, math.radians(gap.max_deg or 0.0)) > ROUND_TRIP_TOL:
            raise ExportError(f"{path}: the written file misses its model by {gap.max_mm:.3g} mm; please report")

    write_files_atomically({path: text.encode("utf-8")}, check)
    return ur


def read_ur_kinematics(path: str | os.PathLike[str]) -> dict[str, pin.SE3]:
    """The six origins of a ur_description kinematics YAML, ``{"shoulder": pin.SE3, ...}``.

    Raises:
        InputError: not YAML, or an entry or number is missing (named).
    """
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: not a readable YAML file ({type(exc).__name__}: {exc})") from exc
    section = data.get("kinematics") if isinstance(data, dict) else None
    if not isinstance(section, dict):
        raise InputError(f"{path}: no 'kinematics:' section (expected ur_description's kinematics file)")
    origins = {}
    for key in UR_KEYS:
        entry = section.get(key)
        if not isinstance(entry, dict) or any(not isinstance(entry.get(f), int | float) for f in ORIGIN_FIELDS):
            raise InputError(f"{path}: kinematics.{key} must hold the numbers {', '.join(ORIGIN_FIELDS)}")
        x, y, z, roll, pitch, yaw = (float(entry[f]) for f in ORIGIN_FIELDS)
        origins[key] = pin.SE3(pin.rpy.rpyToMatrix(roll, pitch, yaw), np.array([x, y, z]))
    return origins


def yaml_number(x: float) -> str:
    """``repr`` of a float with a decimal point (``1.0e-05``, not ``1e-05``, which YAML 1.1 reads as text)."""
    text = repr(float(x) + 0.0)
    if "e" in text and "." not in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


# ---------------------------------------------------------------------- the geometry
def _check_ur_chain(poe: PoeModel) -> None:
    names = poe.joint_names
    prefix = names[-1][: -len(UR_JOINTS[-1])] if names and names[-1].endswith(UR_JOINTS[-1]) else ""
    expected = tuple(prefix + name for name in UR_JOINTS)
    if names != expected or any(kind != REVOLUTE for kind in poe.joint_kinds):
        raise InputError(
            f"ur-kinematics needs a UR arm: the chain {poe.base_frame!r} -> {poe.tool_frame!r} has the joints "
            f"{', '.join(names)}; expected the six revolute joints {', '.join(expected)} (ur_description's names, "
            "with any common prefix)"
        )


def _last_joint_frame(frame: np.ndarray, axis: np.ndarray, tool: pin.SE3, tool_in_last: pin.SE3) -> np.ndarray:
    r"""The last joint's frame, turned about and moved along its axis to bring the fixed tool nearest ``tool``."""
    axis = axis / np.linalg.norm(axis)
    F = pin.SE3(frame).inverse() * tool * tool_in_last.inverse()  # the desired frame, in the valid one
    w, v = _quaternion(F.rotation)
    twist = 2.0 * math.atan2(float(v @ axis), w)  # swing-twist: the rotation about the axis nearest F's
    u = F.rotation @ tool_in_last.translation + F.translation  # the tool origin, in the valid frame
    shift = float(axis @ (u - tool_in_last.translation))
    move = np.eye(4)
    move[:3, :3], move[:3, 3] = lie.exp3(axis * twist), axis * shift
    return frame @ move


def _quaternion(R: np.ndarray) -> tuple[float, np.ndarray]:
    q = pin.Quaternion(R).normalized()
    return float(q.w), np.array([q.x, q.y, q.z])


def _origins(nominal: PoeModel, frames: np.ndarray) -> list[pin.SE3]:
    r"""Each chain joint's ``<origin>`` in its parent link for joint frames ``frames`` in {S}.

    The parent link L of joint k sits in joint k-1 at its (unchanged) BODY frame placement
    :math:`{}^{k-1}M_L`; the origin is :math:`({}^{S}M_{k-1}\,{}^{k-1}M_L)^{-1}\,{}^{S}M_k`, with
    :math:`{}^{S}M_0` the base frame's parent joint seen from {S}.
    """
    model = nominal.model
    base = model.frames[model.getFrameId(nominal.base_frame)]
    previous = base.placement.inverse()
    out = []
    for k, j in enumerate(nominal.joint_ids):
        link = _parent_link_placement(model, j)
        out.append((previous * link).inverse() * pin.SE3(frames[k]))
        previous = pin.SE3(frames[k])
    return out


def _parent_link_placement(model: pin.Model, joint: int) -> pin.SE3:
    """Placement of joint ``joint``'s URDF parent link in the parent joint (Pinocchio's BODY frame)."""
    frame = model.frames[model.getFrameId(model.names[joint], pin.FrameType.JOINT)]
    parent = model.frames[frame.parentFrame]
    if parent.parentJoint != model.parents[joint]:  # pragma: no cover - Pinocchio's URDF reader guarantees it
        raise ExportError(f"joint {model.names[joint]!r}: its parent frame does not hang from its parent joint")
    return parent.placement


def _substituted(nominal: PoeModel, origins: dict[str, pin.SE3]) -> PoeModel:
    """The description with the six origins put in (what ur_macro.xacro does with the file), as a PoeModel."""
    model = pin.Model(nominal.model)
    for key, j in zip(UR_KEYS, nominal.joint_ids, strict=True):
        model.jointPlacements[j] = _parent_link_placement(model, j) * origins[key]
    return PoeModel.from_pinocchio(model, nominal.tool_frame, nominal.base_frame, locked=nominal.locked_q)


# ---------------------------------------------------------------------- the file
def _numbers(values: np.ndarray) -> str:
    return " ".join(f"{0.0 if abs(v) < 1e-15 else v:.6g}" for v in values)


def _yaml_text(ur: UrKinematics, source: str) -> str:
    from pincal._version import __version__

    body = []
    for key in UR_KEYS:
        M = ur.origins[key]
        values = (*M.translation, *rpy_from_matrix(M.rotation))
        body.append(f"  {key}:")
        body += [f"    {name}: {yaml_number(v)}" for name, v in zip(ORIGIN_FIELDS, values, strict=True)]
    digest = hashlib.sha256("\n".join(body).encode()).hexdigest()[:16]
    d = ur.deviation
    header = [
        f"# Calibrated kinematics for ur_description, written by pincal {__version__}"
        + (f" from {source}" if source else "")
        + f" (error model {ur.error_model or 'unknown'}).",
        "# Use: xacro ur.urdf.xacro ur_type:=<type> kinematics_params:=<this file> (the driver's launch files",
        "# take the same kinematics_params). Each entry: the <origin> of a joint in its parent link,",
        "# x y z [m], roll pitch yaw [rad] (URDF rpy).",
        f"# Joints: {', '.join(ur.joint_names)}.",
        "# The hash is pincal's, not the controller's: the UR driver logs that the robot's calibration does not",
        "# match this file, which is so (it holds pincal's calibration, not the one stored in the controller).",
        f"# vs the calibrated model on {d.n} random configurations: mean {d.acpe_mm:.4f} mm, "
        f"{d.acae_deg or 0.0:.5f} deg; max {d.max_mm:.4f} mm, {d.max_deg or 0.0:.5f} deg.",
    ]
    header += [f"# Not held: {loss}." for loss in ur.losses()] or ["# Not held: nothing (exact)."]
    return "\n".join([*header, "kinematics:", *body, f"  hash: pincal_{digest}", ""])
