r"""The calibrated robot as a URDF: the input file with the chain's joint origins moved, plus a sidecar.

:func:`export_urdf` writes the input URDF again with only two kinds of change: the ``<origin>``
of every chain joint and that of the fixed joint just above the tool link. Every other byte
(links, visuals, collisions, inertias, limits, materials, comments, other joints) is copied as
it was, so ``diff nominal.urdf calibrated.urdf`` shows exactly the calibration. Each new joint
frame is the one nearest the original (:meth:`PoeModel.calibrated_joint_frames`: the smallest
rotation that carries the old axis onto the new one, the old origin projected onto the new
axis line), so visuals and inertias stay where they were.

A URDF joint is a pure revolute (unit axis, zero pitch) or prismatic joint; the paper's
42-parameter model has per-joint gains :math:`|\omega_i| \ne 1` and pitches
:math:`h_i = \hat\omega_i\cdot v_i / |\omega_i| \ne 0` that it cannot hold. The URDF then gets
the nearest joint, the same screw-axis line with unit speed and no pitch,

.. math:: \xi_i = (v_i, \omega_i) \;\mapsto\; \xi_i' = \big(v_i/g_i - h_i\hat\omega_i,\ \hat\omega_i\big),
          \qquad g_i = |\omega_i|,\ \hat\omega_i = \omega_i / g_i,

and the sidecar JSON keeps :math:`g_i` and :math:`h_i`, from which
:math:`\xi_i = g_i(v_i' + h_i\hat\omega_i', \hat\omega_i')` exactly (:func:`load_calibrated`).
For a prismatic joint, :math:`g_i = |v_i|` and the sidecar keeps the rotation per unit travel
:math:`\omega_i / g_i` in the joint frame. The sidecar format is described in the README
("The calibrated robot out").

yourdfpy reads the structure (which link each joint hangs from) and checks that the output
parses. Its writer is not used: it re-serialises every origin through Euler angles, drops
comments and rewrites ``package://`` mesh paths to absolute ones.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import stat
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import lie
from .exceptions import InputError, PincalError
from .lie import Array
from .metrics import ErrorStats, error_stats
from .poe import PRISMATIC, PoeModel
from .robots import load_urdf

#: ``"format"`` and ``"format_version"`` of the sidecar JSON this version writes and reads.
SIDECAR_FORMAT = "pincal-calibration-sidecar"
SIDECAR_VERSION = 1
#: The sidecar of ``robot.urdf`` is ``robot.calibration.json`` unless named otherwise.
SIDECAR_SUFFIX = ".calibration.json"
#: Reloaded files must reproduce the model within this [m and rad] (the export checks itself).
ROUND_TRIP_TOL = 1e-9
#: A new origin closer than this [m, rad] to the old one keeps the old text.
_UNCHANGED_TOL = 1e-14


class ExportError(PincalError):
    """The written URDF does not reproduce the model it was made from (a bug: please report it)."""


# ---------------------------------------------------------------------- models of a result
def models_of(result: Any) -> tuple[PoeModel, PoeModel, str | None]:
    """``(calibrated, nominal, error model name)`` of a result.

    Args:
        result: an :class:`~pincal.identification.IdentificationResult`, a
            :class:`~pincal.result_files.LoadedCalibration` (both have ``model``,
            ``nominal`` and ``error_model``) or a calibrated :class:`PoeModel`, whose nominal
            is rebuilt from its source Pinocchio model and whose error model is unknown (None).
    """
    if isinstance(result, PoeModel):
        nominal = PoeModel.from_pinocchio(result.model, result.tool_frame, result.base_frame, locked=result.locked_q)
        return result, nominal, None
    calibrated, source = getattr(result, "model", None), getattr(result, "nominal", None)
    if not isinstance(calibrated, PoeModel) or not isinstance(source, PoeModel):
        raise InputError(
            f"expected an IdentificationResult, a LoadedCalibration or a PoeModel, got {type(result).__name__}"
        )
    error_model = getattr(result, "error_model", None)
    return calibrated, source, getattr(error_model, "name", None)


# ---------------------------------------------------------------------- what a URDF can hold
@dataclass(frozen=True)
class JointResidue:
    r"""The part of a calibrated joint twist that a URDF joint cannot hold (one sidecar entry).

    Attributes:
        name: the joint.
        kind: ``"revolute"`` or ``"prismatic"``.
        gain: :math:`|\omega|` (revolute) or :math:`|v|` (prismatic): the joint moves by
            ``gain * q`` for a joint value ``q``; 1 in a URDF.
        pitch_m_per_rad: revolute: :math:`\hat\omega\cdot v / |\omega|` [m/rad]; 0 in a URDF.
        rotation_rad_per_m: prismatic: :math:`\omega / |v|` in the joint frame [rad/m]
            (zeros for a revolute joint).
    """

    name: str
    kind: str
    gain: float
    pitch_m_per_rad: float
    rotation_rad_per_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


def nearest_urdf_model(poe: PoeModel) -> tuple[PoeModel, tuple[JointResidue, ...]]:
    r"""The nearest model a URDF can hold, and per joint what it leaves out.

    Revolute joint: :math:`\xi' = (v/g - h\hat\omega, \hat\omega)` with :math:`g = |\omega|`,
    :math:`h = \hat\omega\cdot v/g` (same screw-axis line, unit speed, no pitch). Prismatic
    joint: :math:`\xi' = (v/g, 0)` with :math:`g = |v|`. The tool :math:`g_{SH}` is kept, so
    the zero configuration is exact. :func:`apply_residues` inverts this.
    """
    twists = np.empty_like(poe.twists)
    raw = []
    for k, (v, w) in enumerate(zip(poe.twists[:, :3], poe.twists[:, 3:], strict=True)):
        if poe.joint_kinds[k] == PRISMATIC:
            gain = float(np.linalg.norm(v))
            twists[k] = np.concatenate([v / gain, np.zeros(3)])
            raw.append((gain, 0.0, w / gain))
        else:
            gain = float(np.linalg.norm(w))
            axis = w / gain
            pitch = float(axis @ v) / gain
            twists[k] = np.concatenate([v / gain - pitch * axis, axis])
            raw.append((gain, pitch, np.zeros(3)))
    urdf_poe = poe.replace_kinematics(twists, poe.tool)
    frames = urdf_poe.calibrated_joint_frames()
    residues = tuple(
        JointResidue(
            name=poe.joint_names[k],
            kind=poe.joint_kinds[k],
            gain=gain,
            pitch_m_per_rad=pitch,
            rotation_rad_per_m=tuple(float(x) for x in frames[k, :3, :3].T @ rotation),  # type: ignore[arg-type]
        )
        for k, (gain, pitch, rotation) in enumerate(raw)
    )
    return urdf_poe, residues


def apply_residues(urdf_poe: PoeModel, residues: tuple[JointResidue, ...]) -> PoeModel:
    r"""The exact model from a URDF's model and its residues: :math:`\xi = g(v' + h\hat\omega', \hat\omega')`.

    A prismatic joint becomes :math:`g(\hat d', R\rho)` with :math:`R` its joint frame's
    rotation in {S} (``urdf_poe.joint_frames``) and :math:`\rho` the stored rotation per metre.
    """
    twists = np.empty_like(urdf_poe.twists)
    for k, r in enumerate(residues):
        v, w = urdf_poe.twists[k, :3], urdf_poe.twists[k, 3:]
        if r.kind == PRISMATIC:
            rotation = urdf_poe.joint_frames[k, :3, :3] @ np.asarray(r.rotation_rad_per_m)
            twists[k] = r.gain * np.concatenate([v, rotation])
        else:
            twists[k] = r.gain * np.concatenate([v + r.pitch_m_per_rad * w, w])
    return urdf_poe.replace_kinematics(twists, urdf_poe.tool)


def model_deviation(a: PoeModel, b: PoeModel, n_samples: int = 1000, seed: int = 0) -> ErrorStats:
    """Tool pose differences of two models of one chain on random configurations inside ``a``'s limits."""
    Q = a.random_configurations(n_samples, rng=seed)
    Ta, Tb = a.forward(Q), b.forward(Q)
    dphi = lie.log3(Ta[:, :3, :3] @ np.swapaxes(Tb[:, :3, :3], -1, -2))
    return error_stats(Ta[:, :3, 3] - Tb[:, :3, 3], dphi)


# ---------------------------------------------------------------------- URDF numbers
def rpy_from_matrix(R: Array) -> Array:
    r"""URDF roll, pitch, yaw of a rotation, :math:`R = R_z(y) R_y(p) R_x(r)`, accurate at gimbal lock.

    Pitch is :math:`\mathrm{atan2}(-R_{20}, \sqrt{R_{00}^2 + R_{10}^2})` (exact near
    :math:`\pm\pi/2`, where an arcsine is not), yaw :math:`\mathrm{atan2}(R_{10}, R_{00})`, and roll
    is read from :math:`R_y(p)^T R_z(y)^T R`, which makes up for whatever yaw the ill-conditioned
    first column gave: the three angles rebuild ``R`` to a few ulps for every pitch.
    """
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    yaw = math.atan2(R[1, 0], R[0, 0])
    M = _rot("y", pitch).T @ _rot("z", yaw).T @ R
    roll = math.atan2(M[2, 1], M[1, 1])
    return np.array([roll, pitch, yaw])


def matrix_from_rpy(rpy: ArrayLike) -> Array:
    """:math:`R_z(y) R_y(p) R_x(r)`, the URDF convention (as Pinocchio's ``rpy.rpyToMatrix``)."""
    r, p, y = (float(a) for a in np.asarray(rpy, dtype=float).reshape(3))
    return _rot("z", y) @ _rot("y", p) @ _rot("x", r)


def _rot(axis: str, angle: float) -> Array:
    c, s = math.cos(angle), math.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _number(x: float) -> str:
    """Shortest text that reads back to the same double (``repr``), without a negative zero."""
    return repr(float(x) + 0.0)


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

    def summary(self) -> str:
        """A few labelled lines for the terminal."""
        u = self.urdf_only
        lines = [
            f"wrote {self.urdf} (origins changed: {', '.join(self.changed_joints)})",
            f"wrote {self.sidecar} (joint gains and pitches; pincal.load_calibrated applies them)",
            f"URDF alone vs the calibrated model, {u.n} random configurations inside the joint limits: "
            f"mean {u.acpe_mm:.4f} mm, max {u.max_mm:.4f} mm, max {u.max_deg:.5f} deg",
        ]
        if self.urdf_exact:
            lines[-1] += " (exact: the URDF needs no sidecar)"
        else:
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
    files, reloaded in Pinocchio and checked against the model (within :data:`ROUND_TRIP_TOL`),
    parsed by yourdfpy, then renamed into place; the input is never modified.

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
    urdf_in, urdf_out = Path(urdf_in), Path(urdf_out)
    sidecar_path = Path(sidecar) if sidecar is not None else default_sidecar_path(urdf_out)
    _check_outputs([urdf_out, sidecar_path], [urdf_in], overwrite)

    model_in = load_urdf(urdf_in)
    poe_in = _same_chain(calibrated, model_in, urdf_in)
    urdf_poe, residues = nearest_urdf_model(calibrated)
    target = poe_in.replace_kinematics(urdf_poe.twists, urdf_poe.tool)
    structure = _urdf_structure(urdf_in)
    origins = _new_origins(target, model_in, structure)
    moved_away = urdf_out.resolve().parent != urdf_in.resolve().parent

    text = _read_text(urdf_in)
    changed = [name for name, M in origins.items() if not _same_origin(text.origins.get(name), M)]
    moved = f"the origins of {', '.join(changed)} changed" if changed else "no joint origin changed"
    note = f"calibrated by pincal (error model {em_name or 'unknown'}): {moved}; joint gains and pitches in "
    note += sidecar_path.name
    urdf_bytes = text.with_origins({name: origins[name] for name in changed}, note).encode("utf-8")

    urdf_only = model_deviation(calibrated, urdf_poe, n_samples, seed)
    exact = urdf_only.max_mm * 1e-3 <= ROUND_TRIP_TOL and math.radians(urdf_only.max_deg or 0.0) <= ROUND_TRIP_TOL
    gains = np.array([r.gain for r in residues])
    pitches = np.array([r.pitch_m_per_rad for r in residues])
    sidecar_data = _sidecar_dict(urdf_out.name, calibrated, em_name, residues, urdf_poe, urdf_only)
    sidecar_bytes = (json.dumps(sidecar_data, indent=1, allow_nan=False) + "\n").encode("utf-8")

    def check(staged: Mapping[Path, Path]) -> tuple[float, float]:
        restored = _load_checked(staged[urdf_out], json.loads(staged[sidecar_path].read_bytes()), str(sidecar_path))
        deviation = model_deviation(calibrated, restored, n_samples, seed)
        position, angle = deviation.max_mm * 1e-3, math.radians(deviation.max_deg or 0.0)
        if max(position, angle) > ROUND_TRIP_TOL:
            raise ExportError(f"the written URDF misses the model by {position:.3g} m, {angle:.3g} rad; please report")
        _yourdfpy_load(staged[urdf_out])
        return position, angle

    position, angle = write_files_atomically({urdf_out: urdf_bytes, sidecar_path: sidecar_bytes}, check)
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
    )


def default_sidecar_path(urdf: str | os.PathLike[str]) -> Path:
    """``robot.urdf`` -> ``robot.calibration.json`` in the same folder."""
    urdf = Path(urdf)
    return urdf.with_name(urdf.stem + SIDECAR_SUFFIX)


def _check_outputs(outputs: list[Path], inputs: list[Path], overwrite: bool) -> None:
    if len({out.resolve() for out in outputs}) < len(outputs):
        raise InputError(f"the outputs {', '.join(map(str, outputs))} must be different files")
    for out in outputs:
        for source in inputs:
            if out.resolve() == source.resolve():
                raise InputError(f"{out}: the output would replace the input {source}; choose another file")
        if out.exists() and not overwrite:
            raise InputError(f"{out} exists; remove it or allow overwriting (--force)")
        if not out.parent.is_dir():
            raise InputError(f"{out}: cannot write, the folder {str(out.parent)!r} does not exist")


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
    """Parent link and type of each URDF joint, and the joint each link hangs from (from yourdfpy)."""

    parent_link: dict[str, str]
    joint_type: dict[str, str]
    joint_of_child: dict[str, str]
    mesh_paths: tuple[str, ...]

    @property
    def relative_mesh_paths(self) -> tuple[str, ...]:
        """Mesh file names relative to the URDF's folder (not ``package://``, ``file://`` or absolute)."""
        return tuple(m for m in self.mesh_paths if "://" not in m and not Path(m).is_absolute())


def _urdf_structure(path: Path) -> _UrdfStructure:
    robot = _yourdfpy_load(path).robot
    shapes = [s for link in robot.links for s in link.visuals + link.collisions]
    meshes = [s.geometry.mesh.filename for s in shapes if s.geometry is not None and s.geometry.mesh is not None]
    return _UrdfStructure(
        parent_link={j.name: j.parent for j in robot.joints},
        joint_type={j.name: j.type for j in robot.joints},
        joint_of_child={j.child: j.name for j in robot.joints},
        mesh_paths=tuple(dict.fromkeys(meshes)),
    )


def _yourdfpy_load(path: Path) -> Any:
    import yourdfpy

    try:
        return yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # yourdfpy raises whatever its parser meets
        raise InputError(f"{path}: yourdfpy cannot read it ({type(exc).__name__}: {exc})") from exc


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


# ---------------------------------------------------------------------- editing the URDF text
_HIDDEN = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>", re.S)
_START_TAG = re.compile(
    r"""<(?P<name>joint|origin)(?P<attrs>(?:\s+[\w:.-]+\s*=\s*(?:"[^"]*"|'[^']*'))*)(?P<space>\s*)(?P<end>/?>)"""
)


@dataclass(frozen=True)
class _UrdfText:
    """A URDF's text with the position of every top-level joint's ``<origin>`` start tag.

    Attributes:
        text: the file as read.
        origin_tags: joint name -> ``(start, end)`` of its ``<origin ...>`` tag, or of the
            joint's own start tag when it has no origin (an identity origin).
        has_origin: joint name -> whether it has an ``<origin>`` element.
        origins: joint name -> the origin as written.
    """

    text: str
    origin_tags: dict[str, tuple[int, int]]
    has_origin: dict[str, bool]
    origins: dict[str, pin.SE3]

    def with_origins(self, origins: Mapping[str, pin.SE3], note: str) -> str:
        """The text with these joints' origins rewritten and ``note`` as a comment after the XML declaration."""
        edits = []
        for name, M in origins.items():
            start, end = self.origin_tags[name]
            values = {"xyz": _numbers(M.translation), "rpy": _numbers(rpy_from_matrix(M.rotation))}
            tag = self.text[start:end]
            if self.has_origin[name]:
                edits.append((start, end, _set_attributes(tag, values)))
            else:
                edits.append((end, end, f'<origin xyz="{values["xyz"]}" rpy="{values["rpy"]}"/>'))
        text = self.text
        for start, end, new in sorted(edits, reverse=True):
            text = text[:start] + new + text[end:]
        declaration = re.match(r"\s*<\?xml[^>]*\?>[ \t]*\r?\n?", text)
        cut = declaration.end() if declaration else 0
        newline = "\r\n" if "\r\n" in text else "\n"
        return text[:cut] + f"<!-- {note.replace('--', '- -')} -->" + newline + text[cut:]


def _numbers(values: Array) -> str:
    return " ".join(_number(x) for x in values)


def _set_attributes(tag: str, values: Mapping[str, str]) -> str:
    """``tag`` with the values of its ``xyz``/``rpy`` attributes replaced (added when missing)."""
    for name, value in values.items():
        pattern = re.compile(rf"""(\s{name}\s*=\s*)(["'])[^"']*\2""")
        match = pattern.search(tag)
        if match:
            tag = tag[: match.start()] + f"{match[1]}{match[2]}{value}{match[2]}" + tag[match.end() :]
        else:
            tag = tag.replace("<origin", f'<origin {name}="{value}"', 1)
    return tag


def _read_text(path: Path) -> _UrdfText:
    """Read a URDF and locate each top-level joint's ``<origin>`` in its text (lxml finds the elements)."""
    from lxml import etree

    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
        root = etree.fromstring(raw, etree.XMLParser(resolve_entities=False, no_network=True))
    except (UnicodeDecodeError, etree.XMLSyntaxError) as exc:
        raise InputError(f"{path}: not a UTF-8 XML file ({exc})") from exc
    masked = _HIDDEN.sub(lambda m: re.sub(r"[^\n]", " ", m[0]), text)
    tags = list(_START_TAG.finditer(masked))
    elements = list(root.iter("joint", "origin"))
    lines = [masked.count("\n", 0, m.end()) + 1 for m in tags]
    if [m["name"] for m in tags] != [e.tag for e in elements] or lines != [e.sourceline for e in elements]:
        raise InputError(f"{path}: cannot match the <joint> and <origin> tags of the text to its XML elements")
    span = {id(e): (m.start(), m.end()) for e, m in zip(elements, tags, strict=True)}
    origin_tags, has_origin, origins = {}, {}, {}
    for joint in root.findall("joint"):
        name = joint.get("name")
        origin = joint.find("origin")
        has_origin[name] = origin is not None
        origin_tags[name] = span[id(origin if origin is not None else joint)]
        if origin is None:
            origins[name] = pin.SE3.Identity()
            continue
        xyz = [float(x) for x in origin.get("xyz", "0 0 0").split()]
        rpy = [float(x) for x in origin.get("rpy", "0 0 0").split()]
        origins[name] = pin.SE3(matrix_from_rpy(rpy), np.array(xyz))
    return _UrdfText(text, origin_tags, has_origin, origins)


# ---------------------------------------------------------------------- sidecar
def _sidecar_dict(
    urdf_name: str,
    calibrated: PoeModel,
    em_name: str | None,
    residues: tuple[JointResidue, ...],
    urdf_poe: PoeModel,
    urdf_only: ErrorStats,
) -> dict[str, Any]:
    from . import __version__

    joints = []
    for k, r in enumerate(residues):
        entry: dict[str, Any] = {"name": r.name, "type": r.kind, "gain": r.gain}
        if r.kind == PRISMATIC:
            entry["rotation_rad_per_m"] = list(r.rotation_rad_per_m)
        else:
            entry["pitch_m_per_rad"] = r.pitch_m_per_rad
        entry["urdf_twist"] = [float(x) for x in urdf_poe.twists[k]]
        joints.append(entry)
    return {
        "format": SIDECAR_FORMAT,
        "format_version": SIDECAR_VERSION,
        "written_by": f"pincal {__version__}",
        "about": (
            "What the URDF cannot hold of a calibrated POE model. pincal.load_calibrated(urdf, sidecar) applies it: "
            "revolute joint twist = gain * (v + pitch_m_per_rad * w, w), prismatic joint twist = gain * (v, R rho), "
            "with (v, w) the joint's unit twist in the URDF (base frame, zero configuration), R its joint frame "
            "and rho = rotation_rad_per_m; the joint moves by gain * q for a joint value q."
        ),
        "urdf": urdf_name,
        "error_model": em_name,
        "base_frame": calibrated.base_frame,
        "tool_frame": calibrated.tool_frame,
        "units": {
            "gain": "1 (joint motion per unit joint value)",
            "pitch_m_per_rad": "m/rad",
            "rotation_rad_per_m": "rad/m, in the joint frame",
            "urdf_twist": "(v, w) in Pinocchio order, base frame, SI; checked against the URDF to 1e-9",
            "urdf_only_deviation": "mm and deg",
        },
        "joints": joints,
        "urdf_only_deviation": urdf_only.to_dict(),
    }


def _residues_from(data: Any, where: str, poe: PoeModel) -> tuple[JointResidue, ...]:
    """Parse and check the sidecar's joints against the URDF's chain."""
    try:
        entries = list(data["joints"])
        if [e["name"] for e in entries] != list(poe.joint_names):
            raise InputError(
                f"{where}: its joints {[e['name'] for e in entries]} are not the URDF chain's {list(poe.joint_names)}"
            )
        residues = []
        for k, e in enumerate(entries):
            prismatic = e["type"] == PRISMATIC
            rotation = tuple(float(x) for x in e["rotation_rad_per_m"]) if prismatic else (0.0, 0.0, 0.0)
            residue = JointResidue(
                name=e["name"],
                kind=e["type"],
                gain=float(e["gain"]),
                pitch_m_per_rad=0.0 if prismatic else float(e["pitch_m_per_rad"]),
                rotation_rad_per_m=rotation,  # type: ignore[arg-type]
            )
            if residue.kind != poe.joint_kinds[k] or len(rotation) != 3 or not math.isfinite(residue.gain):
                raise InputError(f"{where}: joint {residue.name!r}: type or values do not fit the URDF's joint")
            gap = float(np.abs(np.asarray(e["urdf_twist"], dtype=float) - poe.twists[k]).max())
            if gap > ROUND_TRIP_TOL:
                raise InputError(
                    f"{where}: joint {residue.name!r} of the URDF differs by {gap:.3g} from the one this sidecar "
                    "was written for; export the URDF and sidecar again"
                )
            residues.append(residue)
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"{where}: not a pincal sidecar ({type(exc).__name__}: {exc})") from exc
    return tuple(residues)


def _load_checked(urdf: Path, data: Any, where: str) -> PoeModel:
    """The exact model of a URDF and its parsed sidecar ``data``."""
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
        raise InputError(f'{where}: not a pincal sidecar (no "format": {SIDECAR_FORMAT!r})')
    version = data.get("format_version")
    if version != SIDECAR_VERSION:
        raise InputError(f"{where}: sidecar format version {version!r}; this pincal reads version {SIDECAR_VERSION}")
    try:
        tool, base = str(data["tool_frame"]), data["base_frame"]
    except KeyError as exc:
        raise InputError(f"{where}: the sidecar lacks {exc}") from exc
    poe = PoeModel.from_pinocchio(load_urdf(urdf), tool, None if base is None else str(base))
    return apply_residues(poe, _residues_from(data, where, poe))


def load_calibrated(
    urdf: str | os.PathLike[str],
    sidecar: str | os.PathLike[str] | None = None,
    *,
    tool_frame: str | None = None,
    base_frame: str | None = None,
) -> PoeModel:
    """The calibrated model of an exported URDF, with its sidecar's gains and pitches applied.

    Args:
        urdf: a URDF written by :func:`export_urdf` (or any URDF).
        sidecar: its sidecar JSON; default ``<urdf stem>.calibration.json`` beside it, if that
            exists. Without a sidecar the URDF's own chain is returned.
        tool_frame: tool frame {H}; required without a sidecar (the sidecar names it).
        base_frame: base frame {S} without a sidecar (default the root frame).

    Returns:
        The exact calibrated model (its ``model`` is the URDF's Pinocchio model).

    Raises:
        InputError: a missing file, a sidecar that is not pincal's or belongs to another URDF
            (its recorded URDF twists differ by more than 1e-9), frames that contradict the sidecar.
    """
    urdf = Path(urdf)
    path = Path(sidecar) if sidecar is not None else default_sidecar_path(urdf)
    if sidecar is None and not path.is_file():
        if tool_frame is None:
            raise InputError(f"{urdf}: no sidecar {path.name} beside it; give tool_frame to load the URDF alone")
        return PoeModel.from_pinocchio(load_urdf(urdf), tool_frame, base_frame)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such sidecar file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON sidecar ({exc})") from exc
    for given, key in ((tool_frame, "tool_frame"), (base_frame, "base_frame")):
        if given is not None and isinstance(data, dict) and given != data.get(key):
            raise InputError(f"{path}: the sidecar's {key} is {data.get(key)!r}, not {given!r}")
    return _load_checked(urdf, data, str(path))


# ---------------------------------------------------------------------- writing files
def write_files_atomically(files: Mapping[Path, bytes], check: Callable[[dict[Path, Path]], Any] | None = None) -> Any:
    """Write several files whole or not at all: temporary files in their folders, ``check``, then renames.

    Args:
        files: path -> content.
        check: optional ``check({path: temporary path}) -> value`` run before anything is
            renamed (e.g. reload and verify); an exception there leaves no file behind.

    Returns:
        What ``check`` returned (None without one).

    Raises:
        InputError: a file cannot be written.
    """
    staged: dict[Path, Path] = {}
    try:
        for path, content in files.items():
            try:
                mode = stat.S_IMODE(path.stat().st_mode)
            except OSError:
                umask = os.umask(0)
                os.umask(umask)
                mode = 0o666 & ~umask
            fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            staged[path] = Path(name)
            with os.fdopen(fd, "wb") as f:
                f.write(content)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(name, mode)
        value = check(staged) if check is not None else None
        for path, tmp in staged.items():
            os.replace(tmp, path)
        return value
    except OSError as exc:
        raise InputError(f"cannot write {', '.join(map(str, files))}: {exc.strerror or exc}") from exc
    finally:
        for tmp in staged.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
