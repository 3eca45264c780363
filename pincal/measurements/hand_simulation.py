r"""Simulated campaigns of a sensor on the hand: a scanner on the tool reads fixed targets.

Each target :math:`k` sits where the nominal sensor's origin is at a *reference configuration*
drawn at random (inside the joint bounds and the workspace box, if given), so that the robot can
reach it. A pose is planned as a controller would, on the nominal model and the nominal mounting
:math:`M`: the sensor's orientation is the reference one turned by a random rotation (its axis
uniform, its angle up to ``tilt_rad``), the target lands at a random point of the sensor's field
of view (a cube of half-width ``field_of_view_m`` about the sensor's origin), and the joints come
from damped least-squares inverse kinematics of the tool pose :math:`S M^{-1}`. The *truth* robot
(and the true mounting) at those joints gives the readings, the target's position (and
orientation) in the sensor's frame, :math:`y_j = (T^{true}_j M^{true})^{-1} P_k` plus Gaussian
noise per axis of the sensor's frame. Every set says it is simulated (its ``source``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.error_model import chain_products
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import REVOLUTE, PoeModel
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import TrackerNoise, configurations_in_box

#: Inverse kinematics: iterations per attempt, attempts (random restarts) per pose, and the
#: pose error [m, rad] below which a solution counts.
IK_ITERATIONS, IK_ATTEMPTS, IK_TOLERANCE = 60, 12, 1e-10


@dataclass(frozen=True, eq=False)
class SimulatedHandCampaign:
    """A simulated campaign of a sensor on the hand and the truth behind it.

    Attributes:
        measurements: the rows (readings in the sensor's frame; ``source`` starts with "simulated").
        nominal: the model a calibration starts from.
        truth: the robot that produced the readings.
        sensor_pose: ``(4, 4)`` the nominal tool-from-sensor transform the poses were planned with.
        true_sensor_pose: ``(4, 4)`` the true one.
        targets: ``(K, 4, 4)`` the targets' poses in the base frame.
        description: how the set was made, one line.
    """

    measurements: MeasurementSet
    nominal: PoeModel
    truth: PoeModel
    sensor_pose: Array
    true_sensor_pose: Array
    targets: Array
    description: str


def inverse_kinematics(poe: PoeModel, targets: Array, initial: Array, damping: float = 1e-6) -> tuple[Array, Array]:
    r"""Damped least-squares inverse kinematics of tool poses ``(N, 4, 4)`` from ``initial`` ``(N, n)``.

    Newton steps on the spatial pose error :math:`e = \log_6(T^* T^{-1})` with the spatial joint
    columns :math:`C_i = \mathrm{Ad}(\prod_{k<i} e^{\hat\xi_k\theta_k})\,\xi_i`:
    :math:`\Delta\theta = C^T (C C^T + \lambda I)^{-1} e` (first order, :math:`e^{\widehat{C\Delta\theta}} T = T^*`).

    Returns:
        The joints ``(N, n)`` and the remaining error norm ``(N,)``.
    """
    Q = np.array(initial, dtype=float)
    for _ in range(IK_ITERATIONS):
        prefix = chain_products(poe.twists, Q)
        e = lie.log6(targets @ lie.inverse(prefix[:, -1] @ poe.tool_matrix))
        C = np.einsum("nkab,kb->nak", lie.adjoint(prefix[:, :-1]), poe.twists)
        CCt = C @ np.swapaxes(C, 1, 2) + damping * np.eye(6)
        Q += np.einsum("nak,na->nk", C, np.linalg.solve(CCt, e[..., None])[..., 0])
    error = np.linalg.norm(lie.log6(targets @ lie.inverse(poe.forward(Q))), axis=1)
    return Q, error


def wrap_into_limits(poe: PoeModel, Q: Array) -> Array:
    """Joint values ``(N, n)``, each pure rotation (no pitch) shifted by whole turns into its limits where it fits."""
    w = np.linalg.norm(poe.twists[:, 3:], axis=1)
    pitch = np.einsum("ij,ij->i", poe.twists[:, 3:], poe.twists[:, :3]) / np.where(w > 0, w**2, 1.0)
    turns = (np.array(poe.joint_kinds) == REVOLUTE) & (w > 0) & (np.abs(pitch) < 1e-12) & np.isfinite(poe.lower)
    period = 2 * np.pi / np.where(w > 0, w, 1.0)
    wrapped = poe.lower + np.mod(Q - poe.lower, period)
    return np.where(turns, wrapped, Q)


def _random_rotations(rng: np.random.Generator, n: int, max_angle: float) -> Array:
    """``(n, 3, 3)`` rotations about uniform random axes by angles uniform in ``[0, max_angle]``."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return lie.exp3(axes * rng.uniform(0.0, max_angle, size=(n, 1)))


def simulate_hand_campaign(
    nominal: PoeModel,
    truth: PoeModel,
    sensor_pose: ArrayLike,
    n_poses: int = 60,
    n_targets: int = 1,
    seed: int = 0,
    noise: TrackerNoise | None = None,
    orientation: bool = False,
    true_sensor_pose: ArrayLike | None = None,
    field_of_view_m: float = 0.02,
    tilt_rad: float = float(np.radians(40.0)),
    workspace: tuple[ArrayLike, ArrayLike] | None = None,
    joint_bounds: tuple[ArrayLike, ArrayLike] | None = None,
    label: str = "",
) -> SimulatedHandCampaign:
    """Simulate a sensor on the tool reading fixed targets (module docstring).

    Args:
        nominal: the model a calibration will start from (and the poses are planned on).
        truth: the robot that is "measured".
        sensor_pose: ``(4, 4)`` nominal tool-from-sensor transform [m].
        n_poses: number of configurations (spread over the targets in turn).
        n_targets: number of fixed targets.
        seed: seed of every random draw.
        noise: sensor noise per axis of its frame (default 0.010 mm and 0.003 deg).
        orientation: the sensor also reads the targets' orientations.
        true_sensor_pose: the true mounting (default ``sensor_pose``).
        field_of_view_m: half-width of the cube about the sensor's origin the targets land in [m].
        tilt_rad: largest turn of the sensor from a target's reference orientation [rad].
        workspace: ``(lower, upper)`` box [m] for the tool origin at the reference configurations.
        joint_bounds: ``(lower, upper)`` joint ranges for the reference configurations and the
            inverse kinematics' restarts.
        label: text added to the set's description.

    Raises:
        InputError: a count below 1, or poses the inverse kinematics cannot reach within the limits.
    """
    if n_poses < 1 or n_targets < 1:
        raise InputError(f"n_poses and n_targets must be at least 1, got {n_poses} and {n_targets}")
    noise = noise or TrackerNoise()
    rng = np.random.default_rng(seed)
    M = np.array(sensor_pose, dtype=float)
    M_true = M if true_sensor_pose is None else np.array(true_sensor_pose, dtype=float)
    reference = configurations_in_box(nominal, n_targets, rng, workspace, joint_bounds)
    S_ref = nominal.forward(reference) @ M
    targets = np.tile(np.eye(4), (n_targets, 1, 1))
    targets[:, :3, 3] = S_ref[:, :3, 3]
    targets[:, :3, :3] = _random_rotations(rng, n_targets, np.pi)
    index = np.arange(n_poses) % n_targets
    Q = np.zeros((n_poses, nominal.n_joints))
    pending = np.arange(n_poses)
    for attempt in range(IK_ATTEMPTS):
        if pending.size == 0:
            break
        k = index[pending]
        R = _random_rotations(rng, len(pending), tilt_rad) @ S_ref[k, :3, :3]
        y = rng.uniform(-field_of_view_m, field_of_view_m, size=(len(pending), 3))
        S = np.tile(np.eye(4), (len(pending), 1, 1))
        S[:, :3, :3], S[:, :3, 3] = R, targets[k, :3, 3] - np.einsum("nij,nj->ni", R, y)
        start = reference[k] if attempt == 0 else configurations_in_box(nominal, len(pending), rng, None, joint_bounds)
        q, error = inverse_kinematics(nominal, S @ lie.inverse(M), start)
        q = wrap_into_limits(nominal, q)
        ok = (error < IK_TOLERANCE) & np.all((q >= nominal.lower) & (q <= nominal.upper), axis=1)
        Q[pending[ok]] = q[ok]
        pending = pending[~ok]
    if pending.size:
        raise InputError(f"{pending.size} of {n_poses} poses out of reach within the joint limits: lower the tilt")
    S_true = truth.forward(Q) @ M_true
    local = lie.inverse(S_true) @ targets[index]
    positions = local[:, :3, 3] + rng.normal(scale=noise.sigma_position_m, size=(n_poses, 3))
    rotations = None
    if orientation:
        rotations = lie.exp3(rng.normal(scale=noise.sigma_orientation_rad, size=(n_poses, 3))) @ local[:, :3, :3]
    parts = [
        f"simulated: a sensor on {truth.tool_frame!r} reads {n_targets} fixed target(s) in {n_poses} configurations",
        "positions and orientations" if orientation else "positions only",
        f"{noise.describe()} in the sensor frame",
        f"field of view +-{field_of_view_m * 1e3:g} mm, tilt up to {np.degrees(tilt_rad):g} deg",
        f"seed {seed}",
    ]
    if label:
        parts.append(label)
    description = "; ".join(parts)
    measurements = MeasurementSet(
        joints=Q,
        positions=positions,
        rotations=rotations,
        targets=index,
        target_labels=tuple(f"T{k + 1}" for k in range(n_targets)),
        joint_names=nominal.joint_names,
        source=description,
    )
    return SimulatedHandCampaign(measurements, nominal, truth, M, M_true, targets, description)
