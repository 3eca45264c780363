r"""A sensor on the hand: closed-form start values of its mounting and of the fixed targets it sees.

Row j holds the tool pose :math:`T_j = (R_j, p_j)` of the nominal model and the reading
:math:`y_j` of target :math:`k_j` in the sensor's frame (optionally the target's orientation
:math:`R^s_j` in that frame). The sensor's mounting :math:`M = (R_M, t_M)` (tool-from-sensor) and
the targets' positions :math:`P_k` (and orientations :math:`R_k`) in the base frame are unknown;
without errors,

.. math:: R_j (R_M y_j + t_M) + p_j = P_{k_j}, \qquad R_j R_M R^s_j = R_{k_j}.

- :func:`target_means`: with the mounting given, the targets' least-squares positions are the
  weighted means of :math:`T_j M y_j`, their orientations the rotation means of :math:`R_j R_M R^s_j`;
- :func:`hand_eye_start`: a mounting from the data alone. With orientation readings, two rows
  of one target give :math:`A X = X B` with :math:`A = R_i^T R_j`, :math:`B = R^s_i (R^s_j)^T` and
  :math:`X = R_M`, so that the rotation vectors obey :math:`\log A = R_M \log B`: an orthogonal
  Procrustes fit of the pairs' rotation vectors (Park and Martin, "Robot sensor calibration:
  solving AX = XB on the Euclidean group", IEEE Trans. Robotics and Automation 10(5), 1994).
  From positions alone the first equation is linear in the nine entries of :math:`R_M` taken as a
  general matrix, :math:`t_M` and the :math:`P_k`; its least-squares solution is projected onto the
  rotations (nearest rotation by SVD). Then :math:`t_M` and the :math:`P_k` by linear least squares.

The rotation of the mounting is seen from positions alone only through the spread of the readings
in the sensor's frame (a sensor that always reads the same point cannot tell it; the calibration's
identifiability scan then fixes it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pincal.kinematics import lie
from pincal.kinematics.lie import Array

#: Pairs of rows per row in the Procrustes fit of the mounting's rotation (rows i and i + 1..this).
PAIR_SHIFTS = 8
#: Pairs whose relative rotation is below this [rad] carry no direction; near pi their log is unstable.
PAIR_ANGLE_RANGE_RAD = (1e-3, np.pi - 0.1)


def nearest_rotation(H: ArrayLike) -> Array:
    """The rotation closest to ``H`` (3x3) in the Frobenius norm (SVD, the determinant forced to +1)."""
    U, _, Vt = np.linalg.svd(np.asarray(H, dtype=float))
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def rotation_mean(R: ArrayLike, weights: ArrayLike | None = None, rounds: int = 5) -> Array:
    r"""The weighted geodesic (Karcher) mean of ``(N, 3, 3)`` rotations.

    Started from the nearest rotation to their weighted sum (the chordal mean), then
    :math:`\bar R \leftarrow \exp(\sum_j w_j \log(R_j \bar R^T) / \sum_j w_j)\,\bar R`: the
    minimiser of :math:`\sum_j w_j |\log(R_j \bar R^T)|^2`, the attitude part of the residual.
    """
    R = np.asarray(R, dtype=float)
    w = np.ones(len(R)) if weights is None else np.asarray(weights, dtype=float)
    mean = nearest_rotation(np.einsum("n,nij->ij", w, R))
    for _ in range(rounds):
        step = w @ lie.log3(R @ mean.T) / w.sum()
        mean = lie.exp3(step) @ mean
        if np.linalg.norm(step) < 1e-14:
            break
    return mean


def target_means(
    T: Array,
    mount: Array,
    readings: Array,
    index: np.ndarray,
    n_targets: int,
    weights: ArrayLike | None = None,
    orientations: Array | None = None,
) -> tuple[Array, Array | None]:
    """Least-squares target positions ``(K, 3)`` [m] (and orientations ``(K, 3, 3)``) in the base frame.

    Args:
        T: ``(N, 4, 4)`` tool poses.
        mount: ``(4, 4)`` tool-from-sensor transform.
        readings: ``(N, 3)`` target positions in the sensor's frame [m].
        index: ``(N,)`` target of each row, in ``0..n_targets-1``.
        n_targets: number of targets (a target no row sees stays at the origin, identity).
        weights: ``(N,)`` row weights (the means weigh rows by their square, as the residuals do).
        orientations: ``(N, 3, 3)`` target orientations in the sensor's frame, or None.
    """
    S = T @ mount
    x = lie.act(S, readings)
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float) ** 2
    positions = np.zeros((n_targets, 3))
    rotations = None if orientations is None else np.tile(np.eye(3), (n_targets, 1, 1))
    for k in range(n_targets):
        rows = index == k
        if not np.any(rows):
            continue
        positions[k] = w[rows] @ x[rows] / w[rows].sum()
        if rotations is not None and orientations is not None:
            rotations[k] = rotation_mean(S[rows, :3, :3] @ orientations[rows], w[rows])
    return positions, rotations


def hand_eye_start(
    T: Array,
    readings: Array,
    index: np.ndarray,
    n_targets: int,
    weights: ArrayLike | None = None,
    orientations: Array | None = None,
) -> Array:
    """A tool-from-sensor transform ``(4, 4)`` from the rows alone (module docstring).

    Args:
        T: ``(N, 4, 4)`` tool poses of the nominal model.
        readings: ``(N, 3)`` target positions in the sensor's frame [m].
        index: ``(N,)`` target of each row.
        n_targets: number of targets.
        weights: ``(N,)`` row weights, or None.
        orientations: ``(N, 3, 3)`` target orientations in the sensor's frame, or None.
    """
    w = np.ones(len(T)) if weights is None else np.asarray(weights, dtype=float)
    R, p = T[:, :3, :3], T[:, :3, 3]
    if orientations is not None:
        R_M = _rotation_from_pairs(R, orientations, index, n_targets)
    else:
        # R_j R_M y_j + R_j t_M - P_k = -p_j, linear in vec(R_M) (row-major), t_M and P_k.
        A = np.zeros((len(T), 3, 12 + 3 * n_targets))
        A[:, :, :9] = np.einsum("nia,nb->niab", R, readings).reshape(len(T), 3, 9)
        A[:, :, 9:12] = R
        for k in range(n_targets):
            A[index == k, :, 12 + 3 * k : 15 + 3 * k] = -np.eye(3)
        x = np.linalg.lstsq((w[:, None, None] * A).reshape(-1, A.shape[2]), -(w[:, None] * p).ravel(), rcond=None)[0]
        R_M = nearest_rotation(x[:9].reshape(3, 3))
    # Given R_M: R_j t_M - P_k = -p_j - R_j R_M y_j, linear in t_M and P_k.
    A = np.zeros((len(T), 3, 3 + 3 * n_targets))
    A[:, :, :3] = R
    for k in range(n_targets):
        A[index == k, :, 3 + 3 * k : 6 + 3 * k] = -np.eye(3)
    b = -p - np.einsum("nij,jk,nk->ni", R, R_M, readings)
    x = np.linalg.lstsq((w[:, None, None] * A).reshape(-1, A.shape[2]), (w[:, None] * b).ravel(), rcond=None)[0]
    mount = np.eye(4)
    mount[:3, :3], mount[:3, 3] = R_M, x[:3]
    return mount


def _rotation_from_pairs(R: Array, orientations: Array, index: np.ndarray, n_targets: int) -> Array:
    """``R_M`` from ``log A = R_M log B`` over pairs of rows of one target (Park and Martin 1994)."""
    alphas, betas = [], []
    for k in range(n_targets):
        rows = np.flatnonzero(index == k)
        for shift in range(1, min(PAIR_SHIFTS, len(rows) - 1) + 1):
            i, j = rows, np.roll(rows, -shift)
            alphas.append(lie.log3(np.swapaxes(R[i], 1, 2) @ R[j]))
            betas.append(lie.log3(orientations[i] @ np.swapaxes(orientations[j], 1, 2)))
    if not alphas:
        return np.eye(3)
    alpha, beta = np.concatenate(alphas), np.concatenate(betas)
    angle = np.linalg.norm(alpha, axis=1)
    keep = (angle > PAIR_ANGLE_RANGE_RAD[0]) & (angle < PAIR_ANGLE_RANGE_RAD[1])
    if np.count_nonzero(keep) < 2:
        return np.eye(3)
    return nearest_rotation(alpha[keep].T @ beta[keep])
