"""A sensor on the hand against a tracker: the same SIMULATED poses and noise, the absolute error that results.

:func:`hand_versus_tracker` simulates a campaign of a sensor on the tool reading fixed targets
(:func:`pincal.measurements.hand_simulation.simulate_hand_campaign`, a truth whose joint
placements are moved), and a laser-tracker campaign at the very same configurations with the
same noise: a reflector at the sensor's origin measured in the tracker's own frame (position-only
rows), or, with orientation readings, the pose of a 6-DOF target in the sensor frame, given as
the tool pose through the nominal mounting (full-pose rows). Both are calibrated
with the same settings and judged on held-out configurations of the same kind, by the figure
the user cares about: where the calibrated model puts the sensor's origin against where it truly
is, after the rigid fit of one onto the other (:func:`aligned_rms_mm`: neither data set fixes the
base frame). ``scripts/benchmark_hand.py`` prints it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.identification.pipeline import calibrate
from pincal.identification.result import IdentificationResult
from pincal.identification.tracker import kabsch
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.hand_simulation import SimulatedHandCampaign, simulate_hand_campaign
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import TrackerNoise, perturb_joint_placements

#: A tracker placement (tracker-from-base twist, [m] and [rad]) for the tracker campaign.
TRACKER_PLACEMENT = np.array([1.0, 2.0, 0.3, 0.1, 0.2, 1.0])
#: The true mounting's offset from the nominal one (right twist: 1-2 mm, 0.6-1.1 deg).
MOUNT_ERROR = np.array([1e-3, -1e-3, 2e-3, 0.01, -0.01, 0.02])


@dataclass(frozen=True, eq=False)
class HandVersusTracker:
    """Absolute errors of a hand-sensor and a tracker calibration on the same held-out configurations.

    Attributes:
        nominal_mm: RMS error of the nominal model with the nominal mounting [mm] (rigidly aligned).
        hand_mm: the hand-sensor calibration's [mm].
        tracker_mm: the tracker calibration's [mm].
        hand_similarity_mm: the hand-sensor calibration's after a similarity fit (a scale error forgiven) [mm].
        tracker_similarity_mm: the tracker calibration's after a similarity fit [mm].
        hand: the hand-sensor calibration.
        tracker: the tracker calibration.
        campaign: the simulated hand campaign (identification and held-out rows).
    """

    nominal_mm: float
    hand_mm: float
    tracker_mm: float
    hand_similarity_mm: float
    tracker_similarity_mm: float
    hand: IdentificationResult
    tracker: IdentificationResult
    campaign: SimulatedHandCampaign

    @property
    def ratio(self) -> float:
        """``hand_mm / tracker_mm``."""
        return self.hand_mm / self.tracker_mm


def aligned_rms_mm(points: Array, true_points: Array, scale: bool = False) -> float:
    """RMS distance [mm] of ``(N, 3)`` points to the true ones after their best rigid fit (Kabsch).

    With ``scale``, after the best similarity (rotation, translation and one scale factor; Umeyama,
    "Least-squares estimation of transformation parameters between two point patterns", IEEE
    TPAMI 13(4), 1991): what is left once a scale error is forgiven.
    """
    A = np.asarray(points, dtype=float)
    B = np.asarray(true_points, dtype=float)
    if not scale:
        return float(np.sqrt(np.mean(np.sum((lie.act(kabsch(A, B), A) - B) ** 2, axis=1)))) * 1e3
    A, B = A - A.mean(axis=0), B - B.mean(axis=0)
    U, S, Vt = np.linalg.svd(B.T @ A)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    s = float(np.trace(np.diag(S) @ D) / np.sum(A**2))
    return float(np.sqrt(np.mean(np.sum((s * A @ (U @ D @ Vt).T - B) ** 2, axis=1)))) * 1e3


def tracker_rows(campaign: SimulatedHandCampaign, rows: np.ndarray, noise: TrackerNoise, seed: int) -> MeasurementSet:
    """A tracker's readings at the campaign's configurations ``rows`` (module docstring)."""
    rng = np.random.default_rng(seed)
    Q = campaign.measurements.joints[rows]
    S = lie.exp6(TRACKER_PLACEMENT) @ campaign.truth.forward(Q) @ campaign.true_sensor_pose
    if campaign.measurements.has_orientation:
        S = S @ lie.inverse(campaign.sensor_pose)
    positions = S[:, :3, 3] + rng.normal(scale=noise.sigma_position_m, size=(len(Q), 3))
    rotations = None
    if campaign.measurements.has_orientation:
        rotations = lie.exp3(rng.normal(scale=noise.sigma_orientation_rad, size=(len(Q), 3))) @ S[:, :3, :3]
    source = f"simulated: a tracker at the configurations of ({campaign.description})"
    return MeasurementSet(Q, positions, rotations, joint_names=campaign.nominal.joint_names, source=source)


def hand_versus_tracker(
    model: pin.Model,
    tool_frame: str,
    base_frame: str,
    sensor_pose: Array,
    n_identification: int,
    n_held_out: int,
    seed: int = 0,
    n_targets: int = 1,
    orientation: bool = False,
    noise: TrackerNoise | None = None,
    simulation: dict[str, Any] | None = None,
    **settings: Any,
) -> HandVersusTracker:
    """Calibrate a SIMULATED hand-sensor campaign and a tracker campaign at the same poses; compare (module docstring).

    Args:
        model: the nominal robot (the truth moves its joint placements: 2 mm, 0.3 deg, seeded).
        tool_frame: the tool frame.
        base_frame: the base frame.
        sensor_pose: ``(4, 4)`` nominal tool-from-sensor transform [m] (the start of the hand
            calibration); the true one is off by :data:`MOUNT_ERROR`.
        n_identification: configurations that identify.
        n_held_out: further configurations the errors are computed on.
        seed: seed of the truth, the campaign and the noise.
        n_targets: fixed targets.
        orientation: the sensor reads orientations too (and the tracker full poses).
        noise: noise per axis of both instruments (default 0.010 mm and 0.003 deg).
        simulation: further arguments of :func:`~pincal.measurements.hand_simulation.simulate_hand_campaign`.
        **settings: :func:`pincal.calibrate` arguments used for both calibrations.
    """
    noise = noise or TrackerNoise()
    nominal = PoeModel.from_pinocchio(model, tool_frame, base_frame)
    truth = PoeModel.from_pinocchio(perturb_joint_placements(model, seed), tool_frame, base_frame)
    M = np.asarray(sensor_pose, dtype=float)
    campaign = simulate_hand_campaign(
        nominal,
        truth,
        M,
        n_poses=n_identification + n_held_out,
        n_targets=n_targets,
        seed=seed,
        noise=noise,
        orientation=orientation,
        true_sensor_pose=M @ lie.exp6(MOUNT_ERROR),
        **(simulation or {}),
    )
    ident = np.arange(n_identification)
    hand = calibrate(nominal, campaign.measurements.subset(ident), frame="hand", sensor_pose=M, seed=seed, **settings)
    tracker = calibrate(nominal, tracker_rows(campaign, ident, noise, seed + 1), frame="tracker", seed=seed, **settings)
    Q = campaign.measurements.joints[n_identification:]
    true_points = (truth.forward(Q) @ campaign.true_sensor_pose)[:, :3, 3]
    hand_points = (hand.model.forward(Q) @ hand.kind_state["sensor_pose"])[:, :3, 3]
    if orientation:
        tracker_points = (tracker.model.forward(Q) @ M)[:, :3, 3]
    else:
        point = np.zeros(3) if tracker.tool_points is None else tracker.tool_points[0]
        tracker_points = lie.act(tracker.model.forward(Q), np.broadcast_to(point, (len(Q), 3)))
    return HandVersusTracker(
        nominal_mm=aligned_rms_mm((nominal.forward(Q) @ M)[:, :3, 3], true_points),
        hand_mm=aligned_rms_mm(hand_points, true_points),
        tracker_mm=aligned_rms_mm(tracker_points, true_points),
        hand_similarity_mm=aligned_rms_mm(hand_points, true_points, scale=True),
        tracker_similarity_mm=aligned_rms_mm(tracker_points, true_points, scale=True),
        hand=hand,
        tracker=tracker,
        campaign=campaign,
    )
