r"""The calibrated robot as a URDF: the input file with the chain's joint origins moved, plus a sidecar.

:func:`export_urdf` writes the input URDF again with only two kinds of change: the ``<origin>``
of every chain joint and that of the fixed joint just above the tool link. Every other byte
(links, visuals, collisions, inertias, limits, materials, comments, other joints) is copied as
it was, so ``diff nominal.urdf calibrated.urdf`` shows exactly the calibration. Each new joint
frame is the one nearest the original (:meth:`PoeModel.calibrated_joint_frames`: the smallest
rotation that carries the old axis onto the new one, the old origin projected onto the new
axis line), so visuals and inertias stay where they were.

lxml reads the structure (which link each joint hangs from, the mesh file names). yourdfpy's
writer is not used: it re-serialises every origin through Euler angles, drops comments and
rewrites ``package://`` mesh paths to absolute ones; nor is its reader (importing it, with
trimesh and networkx, takes a second): the written files are checked by reloading them in
Pinocchio, whose URDF reader is the one that built the calibrated model.

The parts of the export live in their own modules: :mod:`pincal.output.urdf_text` edits the URDF's
text and formats its numbers (``rpy_from_matrix``, ``matrix_from_rpy``);
:mod:`pincal.kinematics.nearest_urdf` computes what a URDF cannot hold (joint gains and pitches:
``JointResidue``, ``nearest_urdf_model``, ``apply_residues``) and :mod:`pincal.output.sidecar`
writes and reads it (the sidecar JSON, ``load_calibrated``, ``default_sidecar_path``);
:mod:`pincal.files` writes the files whole or not at all (``write_files_atomically``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError, PincalError
from pincal.files import write_files_atomically
from pincal.identification.metrics import ErrorStats
from pincal.kinematics.compliance import with_compliance
from pincal.kinematics.nearest_urdf import JointResidue, apply_residues, nearest_urdf_model
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.robots import load_urdf
from pincal.output.models import ExportError, check_outputs, model_deviation, models_of, urdf_model_of
from pincal.output.sidecar import (
    ROUND_TRIP_TOL,
    SIDECAR_FORMAT,
    SIDECAR_SUFFIX,
    SIDECAR_VERSION,
    default_sidecar_path,
    load_calibrated,
    load_checked_sidecar,
    sidecar_dict,
)
from pincal.output.urdf_text import matrix_from_rpy, read_urdf_text, rpy_from_matrix

__all__ = [
    "ROUND_TRIP_TOL",
    "SIDECAR_FORMAT",
    "SIDECAR_SUFFIX",
    "SIDECAR_VERSION",
    "ExportError",
    "ExportReport",
    "JointResidue",
    "apply_residues",
    "default_sidecar_path",
    "export_urdf",
    "load_calibrated",
    "matrix_from_rpy",
    "model_deviation",
    "models_of",
    "nearest_urdf_model",
    "rpy_from_matrix",
    "write_files_atomically",
]

#: A new origin closer than this [m, rad] to the old one keeps the old text.
_UNCHANGED_TOL = 1e-14


# ---------------------------------------------------------------------- the export
@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_urdf` wrote and how close the URDF alone comes to the calibrated model.

    Attributes:
        urdf: the URDF written.
        sidecar: the sidecar JSON written beside it (joint gains and pitches).
        error_model: ``"poe42"``, ``"revolute"`` or None (a bare PoeModel was exported).
        changed_joints: URDF joints whose ``<origin>`` changed (chain joints, the tool's fixed joint).
        urdf_only: tool pose deviation of the URDF alone (gains and pitches dropped) from the
            calibrated model on random configurations inside the joint limits: ``acpe_mm`` is
            the mean, ``max_mm`` the max position error [mm], ``max_deg`` the max angle [deg].
        urdf_exact: the URDF alone reproduces the model within :data:`ROUND_TRIP_TOL`.
        round_trip_position_m: max tool position error of the written files reloaded in
            Pinocchio (with the sidecar applied) against the calibrated model [m].
        round_trip_angle_rad: the same for the tool orientation [rad].
        max_gain_deviation: largest :math:`|g_i - 1|` of the chain.
        max_pitch_m_per_rad: largest :math:`|h_i|` of the revolute joints [m/rad].
        relative_mesh_paths: mesh file names of the input that are relative to its folder, when
            the output is in another folder (they are copied unchanged, so they no longer
            resolve there: copy the meshes or write the URDF beside the input).
        compliant_joints: joints with a compliance (:mod:`pincal.kinematics.compliance`), which only the
            sidecar holds; ``urdf_only`` then includes the deflection the URDF leaves out.
        compliance_reload_m: max tool position difference of the reloaded model's deflection,
            whose torques use the calibrated URDF's geometry, from the calibrated model's,
            computed on the nominal geometry [m] (0 without compliance).
        urdf_fit: when the URDF holds the calibration's best URDF-exact fit (the calibrated model
            is not a URDF), that fit's name; the sidecar then keeps the whole calibrated model
            (format version 3). None when the URDF holds the calibrated model's nearest URDF.
    """

    urdf: Path
    sidecar: Path
    error_model: str | None
    changed_joints: tuple[str, ...]
    urdf_only: ErrorStats
    urdf_exact: bool
    round_trip_position_m: float
    round_trip_angle_rad: float
    max_gain_deviation: float
    max_pitch_m_per_rad: float
    relative_mesh_paths: tuple[str, ...] = ()
    compliant_joints: tuple[str, ...] = ()
    compliance_reload_m: float = 0.0
    urdf_fit: str | None = None

    def summary(self) -> str:
        """A few labelled lines for the terminal."""
        u = self.urdf_only
        held = (
            "joint gains and pitches; pincal.load_calibrated applies them"
            if self.urdf_fit is None
            else f"the calibrated model whole; the URDF holds the best URDF-exact fit ({self.urdf_fit}); "
            "pincal.load_calibrated restores the calibrated model"
        )
        lines = [
            f"wrote {self.urdf} (origins changed: {', '.join(self.changed_joints)})",
            f"wrote {self.sidecar} ({held})",
            f"URDF alone vs the calibrated model, {u.n} random configurations inside the joint limits: "
            f"mean {u.acpe_mm:.4f} mm, max {u.max_mm:.4f} mm, max {u.max_deg:.5f} deg",
        ]
        if self.urdf_exact:
            lines[-1] += " (exact: the URDF needs no sidecar)"
        elif self.compliant_joints:
            lines.append(
                f"  the URDF cannot hold the compliance of {', '.join(self.compliant_joints)} (deflection under "
                "gravity): the sidecar keeps it and pincal.load_calibrated restores it (its torques then on the "
                f"calibrated geometry: {self.compliance_reload_m * 1e3:.2g} mm at most from the calibrated model)"
            )
        kinematic = max(self.max_gain_deviation, self.max_pitch_m_per_rad) > ROUND_TRIP_TOL
        if not self.urdf_exact and (kinematic or not self.compliant_joints):
            lines.append(
                f"  the URDF cannot hold joint gains (up to {self.max_gain_deviation:.2e} from 1) and pitches "
                f"(up to {self.max_pitch_m_per_rad * 1e3:.3g} mm/rad): use the sidecar for the exact model"
            )
        lines.append(
            f"round trip, reloaded in Pinocchio{'' if self.urdf_exact else ' with the sidecar'}: "
            f"max {self.round_trip_position_m:.2e} m, {self.round_trip_angle_rad:.2e} rad"
        )
        if self.relative_mesh_paths:
            lines.append(
                f"note: {len(self.relative_mesh_paths)} mesh paths (e.g. {self.relative_mesh_paths[0]!r}) are relative "
                "to the input URDF's folder and were copied unchanged: copy the meshes beside the output"
            )
        return "\n".join(lines)


def export_urdf(
    result: Any,
    urdf_in: str | os.PathLike[str],
    urdf_out: str | os.PathLike[str],
    *,
    sidecar: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    n_samples: int = 1000,
    seed: int = 0,
) -> ExportReport:
    """Write the calibrated robot as a URDF (and the sidecar of its gains and pitches).

    Only the ``<origin>`` of the chain's joints and of the fixed joint just above the tool link
    change; each new origin is the calibrated joint frame expressed in the joint's parent link,
    computed through Pinocchio's frame placements, so that fixed joints and links between chain
    joints keep theirs. Numbers are written at full round-trip precision (``repr``); angles as
    URDF roll-pitch-yaw (:func:`rpy_from_matrix`). Both files are first written to temporary
    files, reloaded in Pinocchio (the URDF with its sidecar) and checked against the model
    (within :data:`ROUND_TRIP_TOL`), then renamed into place; the input is never modified.

    Args:
        result: an ``IdentificationResult``, a ``LoadedCalibration`` or a calibrated ``PoeModel``.
        urdf_in: the URDF of the nominal robot the calibration started from.
        urdf_out: the URDF to write.
        sidecar: the sidecar JSON to write; default ``urdf_out`` with suffix ``.calibration.json``.
        overwrite: replace existing output files (otherwise an existing one is an error).
        n_samples: random configurations for the URDF-only deviation and the checks.
        seed: seed of those configurations.

    Returns:
        What was written and the figures (:class:`ExportReport`).

    Raises:
        InputError: ``urdf_in`` unreadable or not the calibrated chain's URDF, the tool frame is
            not attached by a fixed joint, an output exists (without ``overwrite``) or would
            replace the input.
        ExportError: the written URDF does not reproduce the model (a bug).
    """
    calibrated, _, em_name = models_of(result)
    companion = urdf_model_of(result)
    urdf_in, urdf_out = Path(urdf_in), Path(urdf_out)
    sidecar_path = Path(sidecar) if sidecar is not None else default_sidecar_path(urdf_out)
    check_outputs([urdf_out, sidecar_path], [urdf_in], overwrite)

    model_in = load_urdf(urdf_in)
    poe_in = _same_chain(calibrated, model_in, urdf_in)
    nearest, residues = nearest_urdf_model(calibrated)
    # The URDF holds the calibrated model's nearest URDF, or the URDF-exact fit the calibration
    # made for export (a poe42 or compliant model's; the sidecar then keeps the whole model).
    urdf_poe = nearest if companion is None else with_compliance(companion, None)
    target = poe_in.replace_kinematics(urdf_poe.twists, urdf_poe.tool)
    structure = _urdf_structure(urdf_in)
    origins = _new_origins(target, model_in, structure)
    moved_away = urdf_out.resolve().parent != urdf_in.resolve().parent

    text = read_urdf_text(urdf_in)
    changed = [name for name, M in origins.items() if not _same_origin(text.origins.get(name), M)]
    moved = f"the origins of {', '.join(changed)} changed" if changed else "no joint origin changed"
    if companion is None:
        note = f"calibrated by pincal (error model {em_name or 'unknown'}): {moved}; joint gains and pitches in "
    else:
        note = f"calibrated by pincal: the best URDF-exact fit, {moved}; the calibrated {em_name} model in "
    note += sidecar_path.name
    if calibrated.compliance is not None:
        note += " (and the joint compliance, which a URDF cannot hold)"
    urdf_bytes = text.with_origins({name: origins[name] for name in changed}, note).encode("utf-8")

    urdf_only = model_deviation(calibrated, with_compliance(urdf_poe, None), n_samples, seed)
    exact = urdf_only.max_mm * 1e-3 <= ROUND_TRIP_TOL and math.radians(urdf_only.max_deg or 0.0) <= ROUND_TRIP_TOL
    gains = np.array([r.gain for r in residues])
    pitches = np.array([r.pitch_m_per_rad for r in residues])
    sidecar_data = sidecar_dict(
        urdf_out.name, calibrated, em_name, None if companion is not None else residues, urdf_poe, urdf_only
    )
    sidecar_bytes = (json.dumps(sidecar_data, indent=1, allow_nan=False) + "\n").encode("utf-8")

    def check(staged: Mapping[Path, Path]) -> tuple[float, float, float]:
        written = json.loads(staged[sidecar_path].read_bytes())
        restored = load_checked_sidecar(staged[urdf_out], written, str(sidecar_path))
        if (restored.compliance is None) != (calibrated.compliance is None):
            raise ExportError("the written sidecar does not restore the compliance; please report")
        rigid = with_compliance(restored, None)
        deviation = model_deviation(with_compliance(calibrated, None), rigid, n_samples, seed)
        position, angle = deviation.max_mm * 1e-3, math.radians(deviation.max_deg or 0.0)
        if max(position, angle) > ROUND_TRIP_TOL:
            raise ExportError(f"the written URDF misses the model by {position:.3g} m, {angle:.3g} rad; please report")
        reload = 0.0 if calibrated.compliance is None else model_deviation(calibrated, restored, n_samples, seed).max_mm
        return position, angle, reload * 1e-3

    position, angle, reload_m = write_files_atomically({urdf_out: urdf_bytes, sidecar_path: sidecar_bytes}, check)
    return ExportReport(
        urdf=urdf_out,
        sidecar=sidecar_path,
        error_model=em_name,
        changed_joints=tuple(changed),
        relative_mesh_paths=structure.relative_mesh_paths if moved_away else (),
        urdf_only=urdf_only,
        urdf_exact=exact,
        round_trip_position_m=position,
        round_trip_angle_rad=angle,
        max_gain_deviation=float(np.abs(gains - 1).max()),
        max_pitch_m_per_rad=float(np.abs(pitches).max()),
        compliant_joints=() if calibrated.compliance is None else calibrated.compliance.compliant_joints,
        compliance_reload_m=reload_m,
        urdf_fit=None if companion is None else _urdf_fit_name(result),
    )


def _urdf_fit_name(result: Any) -> str:
    """The name of the URDF-exact fit a result exports (``"revolute, prior 1 mm / 1 mrad"``)."""
    urdf = getattr(result, "urdf", None)
    if urdf is not None and hasattr(urdf, "candidate"):
        return str(urdf.candidate)
    entry = getattr(result, "report", {}).get("urdf") or {}
    return str(entry.get("candidate", "URDF-exact fit"))


def _same_chain(calibrated: PoeModel, model_in: pin.Model, urdf_in: Path) -> PoeModel:
    """The chain of ``urdf_in``, checked to be the nominal chain of the calibrated model."""
    try:
        poe_in = PoeModel.from_pinocchio(model_in, calibrated.tool_frame, calibrated.base_frame, calibrated.locked_q)
    except PincalError as exc:
        raise InputError(f"{urdf_in}: not the URDF of the calibrated robot ({exc})") from exc
    if poe_in.joint_names != calibrated.joint_names:
        raise InputError(
            f"{urdf_in}: its chain {', '.join(poe_in.joint_names)} is not the calibrated one "
            f"{', '.join(calibrated.joint_names)}"
        )
    gap = float(np.abs(poe_in.joint_frames - calibrated.joint_frames).max())
    if gap > ROUND_TRIP_TOL:
        raise InputError(
            f"{urdf_in}: its joint frames differ by {gap:.3g} from those of the robot the calibration started from; "
            "give the nominal URDF"
        )
    return poe_in


@dataclass(frozen=True)
class _UrdfStructure:
    """Parent link and type of each URDF joint, and the joint each link hangs from."""

    parent_link: dict[str, str]
    joint_type: dict[str, str]
    joint_of_child: dict[str, str]
    mesh_paths: tuple[str, ...]

    @property
    def relative_mesh_paths(self) -> tuple[str, ...]:
        """Mesh file names relative to the URDF's folder (not ``package://``, ``file://`` or absolute)."""
        return tuple(m for m in self.mesh_paths if "://" not in m and not Path(m).is_absolute())


def _urdf_structure(path: Path) -> _UrdfStructure:
    """The joints' parent and child links and types, and the mesh file names (per link: visuals, collisions)."""
    from lxml import etree

    try:
        robot = etree.fromstring(path.read_bytes(), etree.XMLParser(resolve_entities=False, no_network=True))
    except (OSError, etree.XMLSyntaxError) as exc:
        raise InputError(f"{path}: not a readable XML file ({exc})") from exc
    joints = robot.findall("joint")

    def link(joint: Any, tag: str) -> str:
        element = joint.find(tag)
        return "" if element is None else str(element.get("link", ""))

    meshes = [
        mesh.get("filename", "")
        for link in robot.findall("link")
        for shape in link.findall("visual") + link.findall("collision")
        for mesh in shape.findall("geometry/mesh")
    ]
    return _UrdfStructure(
        parent_link={j.get("name", ""): link(j, "parent") for j in joints},
        joint_type={j.get("name", ""): j.get("type", "") for j in joints},
        joint_of_child={link(j, "child"): j.get("name", "") for j in joints},
        mesh_paths=tuple(dict.fromkeys(meshes)),
    )


def _new_origins(target: PoeModel, model_in: pin.Model, urdf: _UrdfStructure) -> dict[str, pin.SE3]:
    r"""New ``<origin>`` (parent link -> joint) of each chain joint and of the tool's fixed joint.

    ``target.to_pinocchio()`` gives each chain joint's placement in its parent joint,
    :math:`{}^{p}M_j`; the joint's URDF parent link L sits in that joint at the (unchanged)
    BODY frame placement :math:`{}^{p}M_L`, so the origin is :math:`({}^{p}M_L)^{-1}\,{}^{p}M_j`.
    The tool frame's new placement in the last chain joint is turned into the origin of the
    fixed joint above it in the same way.
    """
    calibrated = target.to_pinocchio()
    origins: dict[str, pin.SE3] = {}
    for j in target.joint_ids:
        name = model_in.names[j]
        origins[name] = _link_placement(model_in, urdf.parent_link[name], model_in.parents[j]).inverse()
        origins[name] = origins[name] * calibrated.jointPlacements[j]
    tool_id = model_in.getFrameId(target.tool_frame)
    tool = model_in.frames[tool_id]
    if tool.type == pin.FrameType.FIXED_JOINT:
        joint = tool.name
    elif tool.type == pin.FrameType.BODY:
        joint = urdf.joint_of_child.get(tool.name, "")
    else:
        joint = ""
    if urdf.joint_type.get(joint) != "fixed":
        raise InputError(
            f"tool frame {tool.name!r} is not a link attached by a fixed joint, so a URDF cannot move it "
            "relative to the last joint; calibrate a tool frame that hangs from a fixed joint (e.g. 'flange', 'tool0')"
        )
    parent = _link_placement(model_in, urdf.parent_link[joint], tool.parentJoint)
    origins[joint] = parent.inverse() * calibrated.frames[tool_id].placement
    return origins


def _link_placement(model: pin.Model, link: str, joint: int) -> pin.SE3:
    """Placement of a URDF link (Pinocchio BODY frame) in the given joint's frame."""
    frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
    if frame.parentJoint != joint:  # pragma: no cover - Pinocchio's URDF reader guarantees it
        raise ExportError(f"link {link!r} does not hang from joint {model.names[joint]!r}")
    return frame.placement


def _same_origin(old: pin.SE3 | None, new: pin.SE3) -> bool:
    old = old if old is not None else pin.SE3.Identity()
    delta = pin.log6(old.inverse() * new).vector
    return bool(np.abs(delta).max() < _UNCHANGED_TOL)
