"""What the view draws of a robot: its visual meshes, a capsule chain when they cannot be read, a magnified ghost.

- :func:`visual_geometry` loads a URDF's visual meshes attached to a model's joints, resolving
  ``package://`` paths in the given package folders (like ROS's package path) and the URDF's
  ancestors;
- :func:`capsule_geometry` draws the chain without meshes: one capsule per link between
  consecutive joint origins (and to the tool frame), the fallback when meshes cannot be read;
- :func:`magnified_model` is the nominal robot "as seen through a magnifier": the calibrated
  kinematics with the nominal model's deviation from them multiplied by a factor, so that a
  0.5 mm kinematic error becomes a visible departure of a ghost robot from the calibrated one.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel


def package_dirs_for(urdf: str | Path, extra: Sequence[str | Path] = ()) -> list[str]:
    """Folders where ``package://`` mesh paths of a URDF may resolve: ``extra`` first, then the file's ancestors.

    A path ``package://NAME/meshes/a.stl`` resolves to ``DIR/NAME/meshes/a.stl`` for the first
    folder ``DIR`` where that file exists (as with ROS's ``ROS_PACKAGE_PATH``).
    """
    return [str(Path(d).resolve()) for d in extra] + [str(p) for p in Path(urdf).resolve().parents]


def visual_geometry(urdf: str | Path, model: pin.Model, package_dirs: Sequence[str] | None = None) -> pin.GeometryModel:
    """The URDF's visual geometry attached to ``model``'s joints (so that it follows them).

    ``model`` may be the source model or a calibrated one from :meth:`PoeModel.to_pinocchio`
    (same joints and frames, other placements): each visual keeps its placement relative to
    its link.

    Raises:
        InputError: the URDF or one of its meshes cannot be read (the message names it).
    """
    dirs = list(package_dirs) if package_dirs is not None else package_dirs_for(urdf)
    try:
        return pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL, package_dirs=dirs)
    except (RuntimeError, ValueError) as exc:
        from pincal.kinematics.robots import error_reason

        raise InputError(f"{urdf}: cannot load the robot's visual geometry ({error_reason(exc)})") from exc


def chain_segments(poe: PoeModel, model: pin.Model) -> list[tuple[int, Array]]:
    """The links of the chain as segments: ``(parent joint id, (2, 3) end points in that joint's frame [m])``.

    One segment from the base joint to the first chain joint, one between consecutive chain
    joints, one from the last joint to the tool frame; placements are ``model``'s (the source
    model or a calibrated copy from :meth:`PoeModel.to_pinocchio`).
    """
    segments = []
    for j in poe.joint_ids:
        segments.append((int(model.parents[j]), np.array([np.zeros(3), model.jointPlacements[j].translation])))
    tool = model.frames[model.getFrameId(poe.tool_frame)]
    segments.append((int(tool.parentJoint), np.array([np.zeros(3), tool.placement.translation])))
    return segments


def capsule_geometry(poe: PoeModel, model: pin.Model, radius_scale: float = 1.0) -> pin.GeometryModel:
    """The chain drawn without meshes: a capsule per link between joint origins, a sphere at each joint.

    Args:
        poe: the chain (its joints and tool frame).
        model: the Pinocchio model the geometry follows (source or calibrated copy).
        radius_scale: factor on the capsule radius, 4 % of the chain's length (at least 5 mm).

    Returns:
        A visual geometry model attached to ``model``'s joints.
    """
    import coal

    segments = chain_segments(poe, model)
    length = float(sum(np.linalg.norm(b - a) for _, (a, b) in segments))
    radius = radius_scale * max(0.04 * length, 0.005)
    geometry = pin.GeometryModel()
    for k, (joint, (a, b)) in enumerate(segments):
        d = b - a
        n = float(np.linalg.norm(d))
        if n > 1e-6:
            rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / n).matrix()
            placement = pin.SE3(rotation, 0.5 * (a + b))  # coal.Capsule(radius, length) lies along z
            geometry.addGeometryObject(pin.GeometryObject(f"link_{k}", joint, placement, coal.Capsule(radius, n)))
    for k, j in enumerate(poe.joint_ids):
        sphere = pin.GeometryObject(f"joint_{k}", int(j), pin.SE3.Identity(), coal.Sphere(1.3 * radius))
        geometry.addGeometryObject(sphere)
    return geometry


def magnified_model(nominal: PoeModel, calibrated: PoeModel, factor: float) -> PoeModel:
    r"""The nominal model with its deviation from the calibrated one multiplied by ``factor``.

    Per joint i, with :math:`M_i^c` the calibrated joint frame (:meth:`PoeModel.calibrated_joint_frames`),
    :math:`M_i^n` the nominal one and :math:`\hat\xi_i = \mathrm{Ad}_{M_i^{-1}} \xi_i` each
    twist in its own joint frame (gain and pitch):

    .. math::
        M_i^f = M_i^c \exp\!\big(f \log((M_i^c)^{-1} M_i^n)\big), \qquad
        \xi_i^f = \mathrm{Ad}_{M_i^f}\big(\hat\xi_i^c + f (\hat\xi_i^n - \hat\xi_i^c)\big),

    and the tool :math:`g^f = g^c \exp(f \log((g^c)^{-1} g^n))`. ``factor = 0`` gives the
    calibrated model, ``1`` the nominal one; ``200`` draws a 0.5 mm kinematic error about
    100 mm large (to first order in the errors).
    """
    Mc = calibrated.calibrated_joint_frames()
    Mn = nominal.calibrated_joint_frames()
    local_c = np.einsum("kij,kj->ki", lie.adjoint(lie.inverse(Mc)), calibrated.twists)
    local_n = np.einsum("kij,kj->ki", lie.adjoint(lie.inverse(Mn)), nominal.twists)
    Mf = Mc @ lie.exp6(factor * lie.log6(lie.inverse(Mc) @ Mn))
    twists = np.einsum("kij,kj->ki", lie.adjoint(Mf), local_c + factor * (local_n - local_c))
    gc, gn = calibrated.tool_matrix, nominal.tool_matrix
    tool = gc @ lie.exp6(factor * lie.log6(lie.inverse(gc) @ gn))
    return calibrated.replace_kinematics(twists, tool)
