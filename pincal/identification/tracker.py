r"""Data in the tracker's frame: a closed-form first registration and the base-frame gauge.

A laser tracker measures in its own frame {T}. The tracker-from-base transform :math:`T_{TB}`
is unknown and estimated with the kinematic parameters (a block of
:class:`~pincal.identification.residuals.CalibrationProblem`). Its start value comes from
:func:`initial_registration`: the rigid transform that best maps the nominal model's predicted
points onto the measured ones (Kabsch/Umeyama, weighted least squares, closed form),
alternated with a linear least-squares estimate of the reflector points in the tool frame when
those are unknown: a few rounds bring a start from any tracker placement with reflector points
known only to centimetres.

Where the robot's base frame is cannot be told from tracker data (any rigid change of base is
absorbed by :math:`T_{TB}`). :func:`align_to_nominal` picks, among the equivalent solutions,
the one whose joint axes and tool frame lie closest to the nominal ones (a Kabsch fit of
points on the axes), so that the calibrated model stays expressed in the robot's own base.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.measurements.sets import MeasurementSet


def kabsch(source: ArrayLike, target: ArrayLike, weights: ArrayLike | None = None) -> Array:
    """Rigid transform ``X`` (4x4) minimising ``sum_j w_j |target_j - X source_j|^2`` (no scaling).

    Raises:
        InputError: fewer than 3 points or all points on a line (the rotation is undetermined).
    """
    A = np.asarray(source, dtype=float)
    B = np.asarray(target, dtype=float)
    w = np.ones(len(A)) if weights is None else np.asarray(weights, dtype=float)
    if len(A) < 3:
        raise InputError(f"registration needs 3 or more points, got {len(A)}")
    w = w / w.sum()
    ca, cb = w @ A, w @ B
    H = (A - ca).T @ ((B - cb) * w[:, None])
    U, s, Vt = np.linalg.svd(H)
    if s[1] < 1e-12 * max(s[0], 1e-300):
        raise InputError("registration: the points lie on a line; the tracker rotation is undetermined")
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, cb - R @ ca
    return X


def point_estimates(
    nominal: PoeModel,
    measurements: MeasurementSet,
    tracker: ArrayLike | None = None,
    labels: tuple[str, ...] | None = None,
) -> Array:
    r"""Linear least-squares reflector points in the tool frame, one per label.

    With the model's tool poses :math:`(R_j, p_j)` held fixed and the tracker-from-base
    transform :math:`X` (identity for base-frame rows), :math:`y_j = R_X (R_j t + p_j) + t_X`
    is linear in the point :math:`t`, and its least-squares solution is the mean of
    :math:`R_j^T (R_X^T (y_j - t_X) - p_j)` over the rows of that reflector.

    Returns:
        ``(K, 3)`` points [m] in the order of ``labels`` (default ``measurements.used_labels``; a
        label no row measures gets the tool origin).
    """
    labels = measurements.used_labels if labels is None else tuple(labels)
    X = np.eye(4) if tracker is None else np.asarray(tracker, dtype=float)
    T = nominal.forward(measurements.joints)
    R, p = T[:, :3, :3], T[:, :3, 3]
    local = np.einsum("nji,nj->ni", R, (measurements.readings - X[:3, 3]) @ X[:3, :3] - p)
    index = measurements.target_index(labels)
    return np.array([local[index == k].mean(axis=0) if np.any(index == k) else np.zeros(3) for k in range(len(labels))])


def initial_registration(
    nominal: PoeModel,
    measurements: MeasurementSet,
    tool_points: ArrayLike | None = None,
    estimate_points: bool = True,
    rounds: int = 5,
    labels: tuple[str, ...] | None = None,
) -> tuple[Array, Array]:
    """First estimate of the tracker-from-base transform (and of the reflector points).

    Args:
        nominal: the nominal model.
        measurements: rows in the tracker's frame.
        tool_points: ``(K, 3)`` first guess of the target points in the tool frame [m], in the
            order of ``measurements.used_labels`` (default the tool origin).
        estimate_points: refine the points by linear least squares between registrations.
        rounds: registration / point-estimation rounds.
        labels: the targets the points belong to (default ``measurements.used_labels``).

    Returns:
        ``(T_TB, points)``: 4x4 transform and ``(K, 3)`` points [m].
    """
    labels = measurements.used_labels if labels is None else tuple(labels)
    index = measurements.target_index(labels)
    points = np.zeros((len(labels), 3)) if tool_points is None else np.array(tool_points, dtype=float)
    T = nominal.forward(measurements.joints)
    y, w = measurements.readings, measurements.weights
    X = np.eye(4)
    for _ in range(rounds if estimate_points else 1):
        X = kabsch(lie.act(T, points[index]), y, w)
        if not estimate_points:
            break
        points = point_estimates(nominal, measurements, X, labels)
    return X, points


def axis_points(poe: PoeModel, frames: Array, reach: float) -> Array:
    """Points that pin down the joint axes and the tool frame (for aligning two models)."""
    pts = []
    for k in range(poe.n_joints):
        axis = poe.local_axes[k, :3] if poe.joint_kinds[k] == PRISMATIC else poe.local_axes[k, 3:]
        axis = frames[k, :3, :3] @ (axis / np.linalg.norm(axis))
        o = frames[k, :3, 3]
        pts += [o, o + reach * axis]
    tool = poe.tool_matrix
    pts += [tool[:3, 3] + reach * tool[:3, a] for a in range(3)] + [tool[:3, 3]]
    return np.array(pts)


def align_to_nominal(calibrated: PoeModel, nominal: PoeModel, reach: float = 0.1) -> Array:
    """Rigid change of base ``X`` bringing the calibrated chain closest to the nominal one.

    The calibrated model re-expressed as ``Ad(X) xi_i``, ``X g_SH`` (and the tracker transform
    as ``T_TB X^-1``) predicts the same tracker measurements; ``X`` minimises the distance of
    points on its joint axes (origin and ``reach`` metres along each axis) and tool axes to the
    nominal ones.
    """
    src = axis_points(calibrated, calibrated.calibrated_joint_frames(), reach)
    dst = axis_points(nominal, nominal.joint_frames, reach)
    return kabsch(src, dst)


def rebase(poe: PoeModel, X: ArrayLike) -> PoeModel:
    """The same robot seen from another base frame: twists ``Ad(X) xi``, tool ``X g_SH``."""
    X = np.asarray(X, dtype=float)
    return poe.replace_kinematics(poe.twists @ lie.adjoint(X).T, X @ poe.tool_matrix)
