r"""Configurations from which a sensor on the hand sees fixed targets: the candidates of pose selection.

A scanner or camera on the tool reads a target only when the target lies within its range of
the sensor frame's origin (:math:`|S^{-1} P| \le r`, :math:`S = T M` the sensor's pose, :math:`M`
the tool-from-sensor mounting). Random configurations almost never put a sensor within
centimetres of a given point, so the candidates are planned instead: for each one a sensor
orientation :math:`R` drawn uniformly over all rotations (the target seen from every side the
arm can reach), a reading :math:`y` uniform in the ball of radius :math:`r`, the sensor pose
:math:`S = (R,\ P - R y)` and the joints by damped least-squares inverse kinematics of the tool
pose :math:`S M^{-1}` on the nominal model
(:func:`pincal.measurements.hand_simulation.inverse_kinematics`), from random starts. A
candidate counts when the solution reaches the pose, lies within the joint limits (and bounds)
and puts the tool origin inside the workspace box, if given; orientations the arm cannot reach
are drawn again, up to :data:`ATTEMPTS` times. Uniform rotations are the unbiased start: the
O1-optimal selection (:mod:`pincal.identification.pose_selection`) then picks the varied views
that identify the most. A workspace box (``--z-min``) keeps the tool, and so the views, on the
side of the target the sensor can reach (above a table, say).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.csv_format import quaternion_to_matrix
from pincal.measurements.hand_simulation import IK_TOLERANCE, inverse_kinematics, wrap_into_limits
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import configurations_in_box, tool_in_box

#: Draws of a view per candidate before it is given up (each a new orientation and start).
ATTEMPTS = 12
#: Reading range when none is given [m]: the simulated campaigns' field of view.
DEFAULT_RANGE_M = 0.02


def readings_in_range(S: Array, targets: Array, range_m: float | None) -> tuple[Array, np.ndarray]:
    """The targets in each sensor frame and which lie within range.

    Args:
        S: ``(N, 4, 4)`` sensor poses in the base frame.
        targets: ``(K, 3)`` target positions in the base frame [m].
        range_m: the largest distance from the sensor frame's origin at which it reads [m], or None (any).

    Returns:
        ``(N, K, 3)`` readings [m] and ``(N, K)`` True where the reading is within range.
    """
    local = lie.act(lie.inverse(S)[:, None], np.asarray(targets, dtype=float)[None])
    seen = np.ones(local.shape[:2], dtype=bool) if range_m is None else np.linalg.norm(local, axis=2) <= range_m
    return local, seen


def target_positions(targets: ArrayLike | None) -> Array:
    """``(K, 3)`` target positions [m], checked.

    Raises:
        InputError: none given, or not finite X Y Z triples.
    """
    P = None if targets is None else np.asarray(targets, dtype=float)
    if P is None or P.size == 0 or P.size % 3 or not np.all(np.isfinite(P)):
        raise InputError(
            "a sensor on the hand plans its poses around fixed targets: give each one's position in the base frame "
            "(select-poses --target X Y Z [mm]; targets=(K, 3) [m] in Python)"
        )
    return P.reshape(-1, 3)


def candidate_readings(
    nominal: PoeModel, Q: Array, targets: ArrayLike | None, sensor_pose: Array, range_m: float | None, orientation: bool
) -> tuple[MeasurementSet, Array, np.ndarray]:
    """Noise-free readings of the nominal model: a row per candidate and target within range (SIMULATED).

    The targets' orientations are the base frame's (an orientation reading is then the sensor's
    rotation transposed).

    Args:
        nominal: the nominal model.
        Q: ``(M, n)`` candidate configurations.
        targets: ``(K, 3)`` target positions in the base frame [m], labelled ``T1``, ``T2``, ...
        sensor_pose: ``(4, 4)`` tool-from-sensor transform [m].
        range_m: the sensor's range [m], or None (every candidate sees every target).
        orientation: the rows hold orientation readings too.

    Returns:
        The rows, the targets' ``(K, 4, 4)`` poses and ``(R,)`` the candidate of each row.

    Raises:
        InputError: no targets, or no candidate sees one.
    """
    P = target_positions(targets)
    S = nominal.forward(Q) @ sensor_pose
    local, seen = readings_in_range(S, P, range_m)
    c, k = np.nonzero(seen)
    if not len(c):
        reach = "" if range_m is None else f" within {range_m * 1e3:g} mm of the sensor"
        raise InputError(f"none of the {len(Q)} candidates puts a target{reach}")
    rows = MeasurementSet(
        Q[c],
        local[c, k],
        np.swapaxes(S[c, :3, :3], 1, 2) if orientation else None,
        targets=k,
        target_labels=tuple(f"T{j + 1}" for j in range(len(P))),
        joint_names=nominal.joint_names,
        source="simulated: noise-free readings of the nominal model at candidate configurations",
    )
    poses = np.tile(np.eye(4), (len(P), 1, 1))
    poses[:, :3, 3] = P
    return rows, poses, c


def plan_sensor_views(
    nominal: PoeModel,
    targets: ArrayLike | None,
    sensor_pose: Array,
    n: int,
    rng: np.random.Generator,
    range_m: float | None = None,
    workspace: tuple[Array, Array] | None = None,
    joint_bounds: tuple[Array, Array] | None = None,
) -> Array:
    """Up to ``n`` configurations from which the sensor sees a target, spread over the targets in turn.

    Args:
        nominal: the model the poses are planned on.
        targets: ``(K, 3)`` target positions in the base frame [m].
        sensor_pose: ``(4, 4)`` tool-from-sensor transform [m].
        n: how many candidates to plan.
        rng: the random generator.
        range_m: the sensor's range [m] (default :data:`DEFAULT_RANGE_M`).
        workspace: ``(lower, upper)`` box [m] the tool origin must stay in, or None.
        joint_bounds: ``(lower, upper)`` joint ranges, or None for the limits.

    Returns:
        ``(n', n_joints)`` joint values, ``n' <= n``: views the arm could not reach are left out.

    Raises:
        InputError: no target, a range that is not positive, or no view reachable at all.
    """
    P = target_positions(targets)
    if n < 1:
        raise InputError(f"plan at least one candidate view, got {n}")
    r = DEFAULT_RANGE_M if range_m is None else float(range_m)
    if not r > 0:
        raise InputError(f"the sensor's range must be positive, got {r * 1e3:g} mm")
    lower, upper = nominal.lower.copy(), nominal.upper.copy()
    if joint_bounds is not None:
        lower, upper = np.maximum(lower, joint_bounds[0]), np.minimum(upper, joint_bounds[1])
    M_inv = lie.inverse(np.asarray(sensor_pose, dtype=float))
    which = np.arange(n) % len(P)
    Q = np.full((n, nominal.n_joints), np.nan)
    pending = np.arange(n)
    for _ in range(ATTEMPTS):
        if pending.size == 0:
            break
        m = len(pending)
        q = rng.normal(size=(m, 4))
        R = quaternion_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))  # uniform rotations (Shoemake)
        direction = rng.normal(size=(m, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        y = direction * (r * rng.uniform(size=(m, 1)) ** (1 / 3))  # uniform in the ball
        S = np.tile(np.eye(4), (m, 1, 1))
        S[:, :3, :3], S[:, :3, 3] = R, P[which[pending]] - np.einsum("nij,nj->ni", R, y)
        start = configurations_in_box(nominal, m, rng, None, joint_bounds)
        q, error = inverse_kinematics(nominal, S @ M_inv, start)
        q = wrap_into_limits(nominal, q)
        ok = (error < IK_TOLERANCE) & np.all((q >= lower) & (q <= upper), axis=1)
        if workspace is not None:
            ok &= tool_in_box(nominal, q, workspace)
        Q[pending[ok]] = q[ok]
        pending = pending[~ok]
    found = ~np.isnan(Q[:, 0])
    if not found.any():
        raise InputError(
            f"no configuration within the joint limits{' and the workspace box' if workspace else ''} puts the "
            f"sensor within {r * 1e3:g} mm of the target(s): check the target positions (base frame) and --sensor-pose"
        )
    return Q[found]
