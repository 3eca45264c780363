r"""Simulated calibration campaigns: a truth robot, random poses, tracker noise, outliers, compliance.

Every set this module makes says so: its ``source`` starts with "simulated" and describes the
truth, noise and seed. The truth is the nominal model plus an error set, either the paper's
Table 2 (:data:`TABLE2`: :math:`\delta\omega` [rad] and :math:`\delta v` [mm] added to the nominal
twist coordinates, the tool error as :math:`g_{SH}\exp(\delta\xi_{SH})`) or random errors of given
magnitudes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.compliance import gravity_torques
from pincal.kinematics.error_model import Poe42, make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet

#: Paper Table 2 (Qiao et al. 2024), the identified TX60 errors, used as pincal's simulation
#: truth. Rows dw_x, dw_y, dw_z [rad], dv_x, dv_y, dv_z [mm]; columns xi_1..xi_6, xi_SH. The paper
#: does not say how they combine with the model; pincal adds them to the nominal twist
#: coordinates (w parts in rad, v parts in mm) and applies the tool column as g_SH exp(dxi_SH):
#: read so, they move a TX60 by the paper's "before" errors (ACPE ~0.6 mm, ACAE ~0.15 deg).
TABLE2 = np.array(
    [
        [-2.20e-4, 4.10e-4, 6.10e-4, 2.60e-4, -3.10e-4, 1.90e-4, 9.00e-5],
        [-5.30e-4, 6.30e-4, -9.00e-5, -1.90e-4, -2.20e-4, -3.30e-4, -8.00e-5],
        [-1.20e-4, 1.10e-3, 1.50e-3, -3.00e-5, 4.90e-4, -4.00e-5, 2.00e-3],
        [-2.01e-2, -2.02e-2, -1.95e-2, -1.71e-2, -4.80e-3, 2.03e-2, 2.07e-2],
        [1.34e-2, -2.03e-2, 2.00e-2, -2.22e-2, -2.02e-2, 2.30e-2, 2.00e-2],
        [-1.40e-3, -1.94e-2, 2.01e-2, -1.90e-3, -3.80e-3, -1.68e-2, -5.90e-3],
    ]
)

#: Joint ranges of the embedded TX60 campaign [deg], each +- about zero: restricted like a tracker
#: campaign that keeps the reflector in view (joint 1 within +-75 deg, moderate wrist motion).
#: With the Table 2 truth they give the paper's nominal errors (ACPE ~0.6 mm, ~0.15 deg).
TX60_CAMPAIGN_JOINT_RANGE_DEG = np.array([75.0, 70.0, 100.0, 120.0, 90.0, 180.0])

#: Box for the flange origin in the shoulder frame [m] (lower, upper corners): at most 0.30 m
#: below the shoulder, i.e. at least 75 mm above the floor that base_link stands on.
TX60_CAMPAIGN_BOX = (np.array([-1.0, -1.0, -0.30]), np.array([1.0, 1.0, 1.0]))


@dataclass(frozen=True)
class TrackerNoise:
    """Gaussian measurement noise, independent per axis.

    Attributes:
        sigma_position_m: standard deviation per axis of the measured position [m].
        sigma_orientation_rad: standard deviation per axis of the measured orientation [rad]
            (a rotation vector applied on the left of the true orientation).
    """

    sigma_position_m: float = 1e-5
    sigma_orientation_rad: float = float(np.radians(0.003))

    def describe(self, orientation: bool = True) -> str:
        """The noise in mm and deg, labelled; of the positions alone when the rows have no ``orientation``."""
        if not orientation:
            return f"sigma {self.sigma_position_m * 1e3:g} mm per axis"
        return f"sigma {self.sigma_position_m * 1e3:g} mm and {np.degrees(self.sigma_orientation_rad):g} deg per axis"


@dataclass(frozen=True, eq=False)
class SimulatedCampaign:
    """A simulated measurement campaign and the truth behind it.

    Attributes:
        measurements: the simulated rows (``source`` starts with "simulated").
        nominal: the model the calibration starts from.
        truth: the model that produced the measurements (before compliance and noise).
        true_positions: ``(N, 3)`` noise-free measured points [m] (compliance included).
        true_rotations: ``(N, 3, 3)`` noise-free orientations, or None for position-only rows.
        outlier_rows: indices of the rows given a gross error.
        description: how the set was made, one line.
    """

    measurements: MeasurementSet
    nominal: PoeModel
    truth: PoeModel
    true_positions: Array
    true_rotations: Array | None
    outlier_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    description: str = ""


def table2_truth(nominal: PoeModel) -> PoeModel:
    """The nominal model plus the paper's Table 2 errors (6-joint chains only)."""
    if nominal.n_joints != 6:
        raise InputError(f"Table 2 holds errors of 6 joints; the chain has {nominal.n_joints}")
    em = Poe42(nominal)
    return em.poe(em.from_paper_table(TABLE2))


def random_truth(
    nominal: PoeModel,
    rng: np.random.Generator | int | None = None,
    angle_rad: float = 1e-3,
    length_m: float = 1e-3,
    error_model: str = "poe42",
) -> tuple[PoeModel, Array]:
    """Nominal plus random errors, uniform in ``[-angle_rad, angle_rad]`` / ``[-length_m, length_m]``.

    Args:
        nominal: the nominal model.
        rng: generator or seed.
        angle_rad: bound of every angular parameter [rad].
        length_m: bound of every length parameter [m].
        error_model: ``"poe42"`` (gains and pitches included) or ``"revolute"``.

    Returns:
        The truth model and its parameter vector in that error model.
    """
    if not (0 <= angle_rad <= 10 and 0 <= length_m <= 1e3):  # NaN fails too
        raise InputError(f"random errors up to {angle_rad!r} rad and {length_m!r} m: expected 0..10 rad and 0..1000 m")
    rng = np.random.default_rng(rng)
    em = make_error_model(error_model, nominal)
    bounds = np.array([angle_rad if u == "rad" else length_m for u in em.param_units])
    p = rng.uniform(-bounds, bounds)
    return em.poe(p), p


def configurations_in_box(
    poe: PoeModel,
    n: int,
    rng: np.random.Generator,
    box: tuple[ArrayLike, ArrayLike] | None = None,
    joint_bounds: tuple[ArrayLike, ArrayLike] | None = None,
    max_draws: int = 1_000_000,
) -> Array:
    """``(n, n_joints)`` random joint values, uniform inside the limits, tool origin inside ``box``.

    Args:
        poe: the model that decides where the tool is.
        n: number of configurations.
        rng: random generator.
        box: ``(lower, upper)`` corners in the base frame [m], or None for no restriction.
        joint_bounds: ``(lower, upper)`` joint ranges [rad or m], intersected with the limits;
            None for the full limits.
        max_draws: give up after this many candidates.
    """
    lo = np.where(np.isfinite(poe.lower), poe.lower, -np.pi)
    hi = np.where(np.isfinite(poe.upper), poe.upper, np.pi)
    if joint_bounds is not None:
        lo = np.maximum(lo, np.asarray(joint_bounds[0], dtype=float))
        hi = np.minimum(hi, np.asarray(joint_bounds[1], dtype=float))
        if np.any(lo > hi):
            raise InputError("joint_bounds do not overlap the joint limits")
    if box is None:
        return rng.uniform(lo, hi, size=(n, poe.n_joints))
    lower, upper = (np.asarray(c, dtype=float) for c in box)
    found: list[Array] = []
    count, drawn = 0, 0
    while count < n:
        if drawn >= max_draws:
            raise InputError(
                f"only {count} of {n} random configurations put the tool in the box "
                f"{np.round(lower, 4).tolist()}..{np.round(upper, 4).tolist()} m ({max_draws} drawn)"
            )
        Q = rng.uniform(lo, hi, size=(4096, poe.n_joints))
        drawn += len(Q)
        keep = Q[tool_in_box(poe, Q, (lower, upper))]
        found.append(keep)
        count += len(keep)
    return np.vstack(found)[:n]


def floor_box(poe: PoeModel) -> tuple[Array, Array] | None:
    """Where the tool origin may go above the robot's floor, as a box in the base frame {S} [m].

    The floor is the xy plane of the model's root frame (the frame the URDF's root link, the
    robot's foot, stands on): the box is ``z >= -h`` in {S}, ``h`` the height of {S} above that
    plane (0 when {S} is the root frame, 0.375 m for the TX60's shoulder), unbounded otherwise.
    None when {S}'s z axis is not the root frame's (a tilted base frame, where a floor is not a
    height in {S}).
    """
    data = poe.model.createData()
    pin.framesForwardKinematics(poe.model, data, poe.locked_q)
    base = data.oMf[poe.model.getFrameId(poe.base_frame)]
    if abs(base.rotation[2, 2] - 1.0) > 1e-9:
        return None
    return np.array([-np.inf, -np.inf, 0.0 - base.translation[2]]), np.full(3, np.inf)


def describe_box(box: tuple[ArrayLike, ArrayLike]) -> str:
    """``tool origin z >= -0.3 m`` (a floor only) or the box's corners [m], base frame."""
    lower, upper = (np.asarray(c, dtype=float) for c in box)
    if np.all(np.isinf(lower[:2])) and np.all(np.isinf(upper)):
        return f"tool origin z >= {lower[2] + 0.0:.4g} m"
    return f"tool in the box {np.round(lower, 3).tolist()}..{np.round(upper, 3).tolist()} m"


def tool_in_box(poe: PoeModel, Q: ArrayLike, box: tuple[ArrayLike, ArrayLike]) -> np.ndarray:
    """``(N,)`` which configurations put the tool origin inside ``box`` (lower, upper corners [m], base frame)."""
    lower, upper = (np.asarray(c, dtype=float) for c in box)
    p = poe.forward(np.asarray(Q, dtype=float).reshape(-1, poe.n_joints))[:, :3, 3]
    return np.all((p >= lower) & (p <= upper), axis=1)


def gravity_deflection(poe: PoeModel, Q: ArrayLike, compliance_rad_per_nm: ArrayLike) -> Array:
    r"""Joint deflections [rad] proportional to the gravity torque of the source model.

    :math:`\Delta\theta = c \odot \tau(\theta)`, :math:`\tau = -g(\theta)` the torque gravity
    applies (:func:`pincal.kinematics.compliance.gravity_torques`, eq. C1: a positive compliance
    sags), from the model's inertias (approximate for the packaged TX60).
    """
    c = np.broadcast_to(np.asarray(compliance_rad_per_nm, dtype=float), (poe.n_joints,))
    return c * gravity_torques(poe, np.asarray(Q, dtype=float))


def simulate_campaign(
    nominal: PoeModel,
    truth: PoeModel,
    n_poses: int = 160,
    seed: int = 0,
    noise: TrackerNoise | None = None,
    workspace: tuple[ArrayLike, ArrayLike] | None = None,
    joint_bounds: tuple[ArrayLike, ArrayLike] | None = None,
    orientation: bool = True,
    tool_points: ArrayLike | None = None,
    n_outliers: int = 0,
    outlier_m: float = 5e-3,
    compliance_rad_per_nm: ArrayLike | None = None,
    label: str = "",
    configurations: ArrayLike | None = None,
) -> SimulatedCampaign:
    """Simulate a tracker campaign on the truth robot.

    Args:
        nominal: the model a calibration will start from (defines the joint names).
        truth: the robot that is "measured".
        n_poses: number of configurations.
        seed: seed of every random draw (configurations, noise, outliers), in that order.
        noise: tracker noise (default 0.010 mm and 0.003 deg per axis).
        workspace: ``(lower, upper)`` box [m] in the base frame for the tool origin, or None.
        joint_bounds: ``(lower, upper)`` joint ranges to draw from (within the limits), or None.
        orientation: full-pose rows (True) or position-only rows.
        tool_points: ``(K, 3)`` reflector points in the tool frame [m]; each configuration then
            gives K position-only rows with targets 0..K-1. Default: the tool origin.
        n_outliers: rows given a gross position error.
        outlier_m: size of each gross error [m], in a random direction.
        compliance_rad_per_nm: joint compliance (scalar or per joint) for an unmodelled
            gravity deflection, or None.
        label: text added to the set's description.
        configurations: ``(N, n)`` joint values to measure at [rad or m] instead of random
            ones (``n_poses``, ``workspace`` and ``joint_bounds`` are then not used).
    """
    noise = noise or TrackerNoise()
    rng = np.random.default_rng(seed)
    if configurations is None:
        Q = configurations_in_box(truth, n_poses, rng, workspace, joint_bounds)
    else:
        Q = np.asarray(configurations, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != nominal.n_joints or not np.all(np.isfinite(Q)):
            raise InputError(f"configurations: expected finite (N, {nominal.n_joints}) joint values, got {Q.shape}")
        n_poses, workspace, joint_bounds = len(Q), None, None
    Q_true = Q if compliance_rad_per_nm is None else Q + gravity_deflection(truth, Q, compliance_rad_per_nm)
    T = truth.forward(Q_true)
    if tool_points is not None:
        points = np.asarray(tool_points, dtype=float).reshape(-1, 3)
        if orientation:
            raise InputError("several reflector points give position-only rows: use orientation=False")
    else:
        points = np.zeros((1, 3))
    K = len(points)
    joints = np.repeat(Q, K, axis=0)
    targets = np.tile(np.arange(K), n_poses)
    T_rows = np.repeat(T, K, axis=0)
    true_positions = lie.act(T_rows, points[targets])
    N = len(joints)
    positions = true_positions + rng.normal(scale=noise.sigma_position_m, size=(N, 3))
    true_rotations = rotations = None
    if orientation:
        true_rotations = T_rows[:, :3, :3]
        rotations = lie.exp3(rng.normal(scale=noise.sigma_orientation_rad, size=(N, 3))) @ true_rotations
    outliers = np.sort(rng.choice(N, size=n_outliers, replace=False)) if n_outliers else np.zeros(0, dtype=int)
    if n_outliers:
        direction = rng.normal(size=(n_outliers, 3))
        positions[outliers] += outlier_m * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    parts = [
        f"simulated: {n_poses} {'given' if configurations is not None else 'random'} configurations "
        f"of {truth.tool_frame!r} in {truth.base_frame!r}",
        "full pose" if orientation else f"position only, {K} reflector(s)",
        noise.describe(orientation),
        f"seed {seed}",
    ]
    if joint_bounds is not None:
        parts.append("joints drawn in restricted ranges")
    if workspace is not None:
        parts.append(describe_box(workspace))
    if n_outliers:
        parts.append(f"{n_outliers} outliers of {outlier_m * 1e3:g} mm")
    if compliance_rad_per_nm is not None:
        parts.append("unmodelled gravity compliance")
    if label:
        parts.append(label)
    description = "; ".join(parts)
    measurements = MeasurementSet(
        joints=joints,
        positions=positions,
        rotations=rotations,
        targets=targets,
        joint_names=nominal.joint_names,
        source=description,
    )
    return SimulatedCampaign(
        measurements=measurements,
        nominal=nominal,
        truth=truth,
        true_positions=true_positions,
        true_rotations=true_rotations,
        outlier_rows=outliers,
        description=description,
    )


def apply_joint_offsets(poe: PoeModel, offsets: ArrayLike) -> PoeModel:
    r"""The same robot with joint zero offsets folded into its twists and tool (exactly).

    A robot whose joints read :math:`\theta` while they stand at :math:`\theta + \delta` has
    :math:`\prod_i e^{\hat\xi_i(\theta_i + \delta_i)} g_{SH} = \prod_i e^{\hat\xi'_i\theta_i} g'_{SH}`
    with :math:`E_i = e^{\hat\xi_i\delta_i}`, :math:`\xi'_i = \mathrm{Ad}(E_1\cdots E_{i-1})\xi_i`
    and :math:`g'_{SH} = E_1\cdots E_n g_{SH}`: offsets are absorbed by the POE twists.

    Args:
        poe: the robot.
        offsets: ``(n,)`` joint zero offsets [rad or m].
    """
    offsets = np.asarray(offsets, dtype=float).reshape(poe.n_joints)
    E = lie.exp6(poe.twists * offsets[:, None])
    prefix = np.eye(4)
    twists = np.empty_like(poe.twists)
    for i in range(poe.n_joints):
        twists[i] = lie.adjoint(prefix) @ poe.twists[i]
        prefix = prefix @ E[i]
    return poe.replace_kinematics(twists, prefix @ poe.tool_matrix)


def hard_truth(
    nominal: PoeModel,
    rng: np.random.Generator | int | None = None,
    twist_scale: float = 10.0,
    offset_rad: float = float(np.radians(2.0)),
    tool_offset_m: float = 0.020,
) -> PoeModel:
    """A truth far from nominal, for testing global searches (the identifier issue's benchmark).

    Per seed: every twist and tool error of the paper's Table 2 magnitude times
    ``twist_scale`` with a random sign and a random factor in [0.5, 1.5]; joint zero offsets
    uniform in ``[-offset_rad, offset_rad]``; a tool position error uniform in
    ``[-tool_offset_m, tool_offset_m]`` per axis. 6-joint chains (Table 2) only.
    """
    rng = np.random.default_rng(rng)
    table = TABLE2 * twist_scale * rng.choice([-1.0, 1.0], size=TABLE2.shape) * rng.uniform(0.5, 1.5, TABLE2.shape)
    em = Poe42(nominal)
    p = em.from_paper_table(table)
    p[-6:-3] += rng.uniform(-tool_offset_m, tool_offset_m, size=3)
    return apply_joint_offsets(em.poe(p), rng.uniform(-offset_rad, offset_rad, size=nominal.n_joints))


def perturb_joint_placements(
    model: pin.Model,
    rng: np.random.Generator | int | None = None,
    translation_m: float = 2e-3,
    rotation_rad: float = float(np.radians(0.3)),
    joints: list[str] | None = None,
) -> pin.Model:
    """A copy of a Pinocchio model whose joint placements carry random errors (a URDF-like truth).

    Each joint placement M becomes ``M exp(d)`` with the translation part of d uniform in
    ``[-translation_m, translation_m]`` and the rotation part uniform in
    ``[-rotation_rad, rotation_rad]`` per axis (FIGAROH's synthetic benchmark uses 2 mm and
    0.3 deg on every joint placement).

    Args:
        model: the nominal model (not modified).
        rng: generator or seed.
        translation_m: bound per axis [m].
        rotation_rad: bound per axis [rad].
        joints: names of the joints to perturb (default: every joint).
    """
    rng = np.random.default_rng(rng)
    out = pin.Model(model)
    names = list(model.names)[1:] if joints is None else joints
    for name in names:
        j = out.getJointId(name)
        d = np.concatenate([rng.uniform(-translation_m, translation_m, 3), rng.uniform(-rotation_rad, rotation_rad, 3)])
        out.jointPlacements[j] = out.jointPlacements[j] * pin.exp6(d)
    return out
