r"""What a URDF cannot hold of a calibrated model, kept in a sidecar JSON beside it, and the model restored from both.

A URDF joint is a pure revolute (unit axis, zero pitch) or prismatic joint; the paper's
42-parameter model has per-joint gains :math:`|\omega_i| \ne 1` and pitches
:math:`h_i = \hat\omega_i\cdot v_i / |\omega_i| \ne 0` that it cannot hold. The URDF then gets
the nearest joint (:func:`~pincal.kinematics.nearest_urdf.nearest_urdf_model`), the same
screw-axis line with unit speed and no pitch,

.. math:: \xi_i = (v_i, \omega_i) \;\mapsto\; \xi_i' = \big(v_i/g_i - h_i\hat\omega_i,\ \hat\omega_i\big),
          \qquad g_i = |\omega_i|,\ \hat\omega_i = \omega_i / g_i,

and the sidecar JSON keeps :math:`g_i` and :math:`h_i` (:class:`JointResidue`), from which
:math:`\xi_i = g_i(v_i' + h_i\hat\omega_i', \hat\omega_i')` exactly (:func:`apply_residues`,
:func:`load_calibrated`). For a prismatic joint, :math:`g_i = |v_i|` and the sidecar keeps the
rotation per unit travel :math:`\omega_i / g_i` in the joint frame. The sidecar format is
described in docs/reference/sidecar.md; :func:`pincal.output.export.export_urdf` writes
it beside the URDF.

A URDF cannot hold a joint compliance either (:mod:`pincal.kinematics.compliance`): a calibrated model with
a deflection under gravity gets a ``"compliance"`` entry (format version 2), which
:func:`load_calibrated` restores; its torques are then computed on the loaded URDF's geometry.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from pincal.exceptions import InputError
from pincal.files import complete_interrupted_writes, read_json_file
from pincal.identification.metrics import ErrorStats
from pincal.kinematics import lie
from pincal.kinematics.compliance import GravityDeflection, with_compliance
from pincal.kinematics.nearest_urdf import JointResidue, apply_residues
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.kinematics.robots import load_urdf

#: ``"format"`` and ``"format_version"`` of the sidecar JSON this version writes and reads
#: (version 2: with a ``"compliance"`` entry, written only for a model that has one).
SIDECAR_FORMAT = "pincal-calibration-sidecar"
SIDECAR_VERSION = 1
SIDECAR_VERSION_COMPLIANCE = 2
#: Version 3: the whole calibrated model (twists and tool), beside a URDF that holds another fit
#: of the calibration (the best URDF-exact one: :class:`~pincal.identification.result.UrdfModel`).
SIDECAR_VERSION_WHOLE = 3
#: The sidecar of ``robot.urdf`` is ``robot.calibration.json`` unless named otherwise.
SIDECAR_SUFFIX = ".calibration.json"
#: A joint gain in a sidecar must lie in this range (a calibrated gain is within a few percent of 1).
GAIN_RANGE = (0.5, 2.0)
#: Reloaded files must reproduce the model within this [m and rad] (the export checks itself).
ROUND_TRIP_TOL = 1e-9


def default_sidecar_path(urdf: str | os.PathLike[str]) -> Path:
    """``robot.urdf`` -> ``robot.calibration.json`` in the same folder."""
    urdf = Path(urdf)
    return urdf.with_name(urdf.stem + SIDECAR_SUFFIX)


def sidecar_dict(
    urdf_name: str,
    calibrated: PoeModel,
    em_name: str | None,
    residues: tuple[JointResidue, ...] | None,
    urdf_poe: PoeModel,
    urdf_only: ErrorStats,
) -> dict[str, Any]:
    """The sidecar's JSON content: the joint residues a URDF cannot hold, or (``residues`` None) the whole model."""
    from pincal._version import __version__

    if residues is None:
        return _whole_model_dict(urdf_name, calibrated, em_name, urdf_poe, urdf_only, __version__)
    joints = []
    for k, r in enumerate(residues):
        entry: dict[str, Any] = {"name": r.name, "type": r.kind, "gain": r.gain}
        if r.kind == PRISMATIC:
            entry["rotation_rad_per_m"] = list(r.rotation_rad_per_m)
        else:
            entry["pitch_m_per_rad"] = r.pitch_m_per_rad
        entry["urdf_twist"] = [float(x) for x in urdf_poe.twists[k]]
        joints.append(entry)
    out = {
        "format": SIDECAR_FORMAT,
        "format_version": SIDECAR_VERSION if calibrated.compliance is None else SIDECAR_VERSION_COMPLIANCE,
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
    if calibrated.compliance is not None:
        out["compliance"] = calibrated.compliance.to_dict()
    return out


def _whole_model_dict(
    urdf_name: str, calibrated: PoeModel, em_name: str | None, urdf_poe: PoeModel, urdf_only: ErrorStats, version: str
) -> dict[str, Any]:
    """A sidecar of format version 3: the whole calibrated model beside a URDF that holds another fit."""
    joints = [
        {
            "name": name,
            "type": kind,
            "twist": [float(x) for x in calibrated.twists[k]],
            "urdf_twist": [float(x) for x in urdf_poe.twists[k]],
        }
        for k, (name, kind) in enumerate(zip(calibrated.joint_names, calibrated.joint_kinds, strict=True))
    ]
    out: dict[str, Any] = {
        "format": SIDECAR_FORMAT,
        "format_version": SIDECAR_VERSION_WHOLE,
        "written_by": f"pincal {version}",
        "about": (
            "The calibrated POE model whole, beside a URDF that holds the best URDF-exact fit of the same "
            "calibration (the calibrated model's joint gains, pitches or compliance have no place in a URDF). "
            "pincal.load_calibrated(urdf, sidecar) returns this model: the chain of the URDF with these joint "
            "twists and this tool transform (base frame, zero configuration)."
        ),
        "urdf": urdf_name,
        "error_model": em_name,
        "base_frame": calibrated.base_frame,
        "tool_frame": calibrated.tool_frame,
        "units": {
            "twist": "(v, w) in Pinocchio order, base frame, SI",
            "urdf_twist": "the URDF's joint twist the sidecar was written for; checked against the URDF to 1e-9",
            "tool_transform": "4x4 homogeneous, base frame at the zero configuration, m",
            "urdf_only_deviation": "mm and deg",
        },
        "joints": joints,
        "tool_transform": calibrated.tool_matrix.tolist(),
        "urdf_only_deviation": urdf_only.to_dict(),
    }
    if calibrated.compliance is not None:
        out["compliance"] = calibrated.compliance.to_dict()
    return out


def _whole_model_from(data: Any, where: str, poe: PoeModel) -> PoeModel:
    """The calibrated model of a version-3 sidecar on the URDF's chain ``poe``, checked against the URDF."""
    try:
        entries = list(data["joints"])
        if [e["name"] for e in entries] != list(poe.joint_names):
            raise InputError(
                f"{where}: its joints {[e['name'] for e in entries]} are not the URDF chain's {list(poe.joint_names)}"
            )
        twists = np.array([np.asarray(e["twist"], dtype=float) for e in entries]).reshape(len(entries), 6)
        recorded = np.array([np.asarray(e["urdf_twist"], dtype=float) for e in entries]).reshape(len(entries), 6)
        tool = np.asarray(data["tool_transform"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: not a pincal sidecar ({type(exc).__name__}: {exc})") from exc
    gap = float(np.abs(recorded - poe.twists).max()) if len(entries) else 0.0
    if not gap <= ROUND_TRIP_TOL:  # NaN fails too
        raise InputError(
            f"{where}: the URDF's joints differ by {gap:.3g} from the ones this sidecar was written for; "
            "export the URDF and sidecar again"
        )
    if not (np.all(np.isfinite(twists)) and tool.shape == (4, 4) and np.all(np.isfinite(tool))):
        raise InputError(f"{where}: twists must be finite 6-vectors and tool_transform a finite 4x4 matrix")
    lie.check_rotations(tool[None, :3, :3], f"{where}: tool_transform")
    gains = np.linalg.norm(
        np.where(np.array(poe.joint_kinds)[:, None] == PRISMATIC, twists[:, :3], twists[:, 3:]), axis=1
    )
    lo, hi = GAIN_RANGE
    if not np.all((gains >= lo) & (gains <= hi)):
        raise InputError(f"{where}: a joint twist's gain is outside [{lo:g}, {hi:g}] (a calibrated gain is near 1)")
    return poe.replace_kinematics(twists, tool)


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
            if residue.kind != poe.joint_kinds[k] or len(rotation) != 3:
                raise InputError(f"{where}: joint {residue.name!r}: type or values do not fit the URDF's joint")
            _check_residue(residue, where)
            twist = np.asarray(e["urdf_twist"], dtype=float)
            if twist.shape != (6,):
                raise InputError(
                    f"{where}: joint {residue.name!r}: urdf_twist must be 6 numbers, got shape {twist.shape}"
                )
            gap = float(np.abs(twist - poe.twists[k]).max())
            if not gap <= ROUND_TRIP_TOL:  # NaN fails too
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


def _check_residue(r: JointResidue, where: str) -> None:
    """Refuse values no calibration gives: a gain outside :data:`GAIN_RANGE`, non-finite pitches or rotations."""
    lo, hi = GAIN_RANGE
    if not lo <= r.gain <= hi:
        raise InputError(
            f"{where}: joint {r.name!r}: gain {r.gain!r} outside [{lo:g}, {hi:g}] (a calibrated gain is near 1)"
        )
    values = (r.pitch_m_per_rad, *r.rotation_rad_per_m)
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{where}: joint {r.name!r}: pitch or rotation is not a finite number")


def load_checked_sidecar(urdf: Path, data: Any, where: str) -> PoeModel:
    """The exact model of a URDF and its parsed sidecar ``data``."""
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
        raise InputError(f'{where}: not a pincal sidecar (no "format": {SIDECAR_FORMAT!r})')
    version = data.get("format_version")
    if version not in (SIDECAR_VERSION, SIDECAR_VERSION_COMPLIANCE, SIDECAR_VERSION_WHOLE):
        raise InputError(
            f"{where}: sidecar format version {version!r}; this pincal reads versions "
            f"{SIDECAR_VERSION}, {SIDECAR_VERSION_COMPLIANCE} and {SIDECAR_VERSION_WHOLE}"
        )
    try:
        tool, base = str(data["tool_frame"]), data["base_frame"]
    except KeyError as exc:
        raise InputError(f"{where}: the sidecar lacks {exc}") from exc
    poe = PoeModel.from_pinocchio(load_urdf(urdf), tool, None if base is None else str(base))
    if version == SIDECAR_VERSION_WHOLE:
        exact = _whole_model_from(data, where, poe)
    else:
        exact = apply_residues(poe, _residues_from(data, where, poe))
    if "compliance" not in data:
        return exact
    return with_compliance(exact, GravityDeflection.from_dict(data["compliance"], poe, where))


def load_calibrated(
    urdf: str | os.PathLike[str],
    sidecar: str | os.PathLike[str] | None = None,
    *,
    tool_frame: str | None = None,
    base_frame: str | None = None,
) -> PoeModel:
    """The calibrated model of an exported URDF, with its sidecar's gains, pitches and compliance applied.

    Args:
        urdf: a URDF written by :func:`export_urdf` (or any URDF).
        sidecar: its sidecar JSON; default ``<urdf stem>.calibration.json`` beside it, if that
            exists. Without a sidecar the URDF's own chain is returned.
        tool_frame: tool frame {H}; required without a sidecar (the sidecar names it).
        base_frame: base frame {S} without a sidecar (default the root frame).

    Returns:
        The exact calibrated model (its ``model`` is the URDF's Pinocchio model), with its
        ``compliance`` when the sidecar has one.

    An export killed between the renames of the URDF and the sidecar is completed first
    (:func:`pincal.files.complete_interrupted_writes`), so the pair read is the old one or the new one.

    Raises:
        InputError: a missing file, a sidecar that is not pincal's or belongs to another URDF
            (its recorded URDF twists differ by more than 1e-9), frames that contradict the sidecar.
    """
    urdf = Path(urdf)
    path = Path(sidecar) if sidecar is not None else default_sidecar_path(urdf)
    for written in (urdf, path):  # a pair whose export was killed between its renames: finish it first
        complete_interrupted_writes(written)
    if sidecar is None and not path.is_file():
        if tool_frame is None:
            raise InputError(f"{urdf}: no sidecar {path.name} beside it; give tool_frame to load the URDF alone")
        return PoeModel.from_pinocchio(load_urdf(urdf), tool_frame, base_frame)
    data = read_json_file(path, "sidecar")
    for given, key in ((tool_frame, "tool_frame"), (base_frame, "base_frame")):
        if given is not None and isinstance(data, dict) and given != data.get(key):
            raise InputError(f"{path}: the sidecar's {key} is {data.get(key)!r}, not {given!r}")
    return load_checked_sidecar(urdf, data, str(path))
