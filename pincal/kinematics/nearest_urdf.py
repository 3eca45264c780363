"""The nearest model a URDF can hold, and per joint what it leaves out (gain, pitch).

A calibrated POE model may give a revolute joint a gain (``|omega| != 1``) and a pitch (a
translation along the axis per radian); a URDF holds neither. :func:`nearest_urdf_model` drops
them (same screw-axis line, unit speed, no pitch) and returns them as :class:`JointResidue`;
:func:`apply_residues` puts them back. The sidecar file (:mod:`pincal.output.sidecar`) stores
the residues beside an exported URDF.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pincal.kinematics.poe import PRISMATIC, PoeModel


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
