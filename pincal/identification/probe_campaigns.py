"""SIMULATED touch-probe and ball-bar campaigns beside a tracker campaign at the same poses and noise.

The question a robot owner without a tracker asks: how close to a tracker campaign does a probe
campaign come? :func:`make_probe_campaign` simulates the TX60 (a truth whose joint placements are
moved, :func:`~pincal.measurements.simulation.perturb_joint_placements`) touching features with a
tool point (:func:`~pincal.measurements.contact_simulation.simulate_contacts`), and a tracker
measuring the same tool point at the same configurations with the same noise, in its own frame.
:func:`held_out_error_mm` scores a calibration the way such data allow: the calibrated tool point
at held-out configurations against the truth's, after the best rigid alignment (neither data set
fixes the base frame) or, for data without a length, after the best similarity (the scale is not
measured: the calibration takes the nominal model's). ``scripts/benchmark_probes.py`` prints the
table; every set made here is labelled simulated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pincal.identification.gauge import similarity_fit
from pincal.identification.result import IdentificationResult
from pincal.identification.tracker import kabsch
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.robots import load_robot
from pincal.measurements.contact_simulation import simulate_contacts
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, configurations_in_box, perturb_joint_placements


@dataclass(frozen=True, eq=False)
class ProbeCampaign:
    """A simulated campaign without readings and the tracker campaign at the same poses.

    Attributes:
        layouts: the features touched (``"point"``, ``"sphere"``, ``"plane"``, ``"pair"``).
        nominal: the nominal TX60 (shoulder to flange).
        truth: the simulated robot.
        tool_point: ``(3,)`` the true tool point in the flange frame [m].
        contacts: the rows without a reading.
        tracker: the same configurations measured by a tracker (tool point, in its own frame).
        held_out: ``(H, 6)`` configurations for scoring, in the same workspace.
    """

    layouts: tuple[str, ...]
    nominal: PoeModel
    truth: PoeModel
    tool_point: Array
    contacts: MeasurementSet
    tracker: MeasurementSet
    held_out: Array


def make_probe_campaign(
    layouts: tuple[str, ...], n_rows: int = 120, seed: int = 0, noise_m: float = 1e-5, n_held_out: int = 200
) -> ProbeCampaign:
    """Simulate a probe campaign of the TX60 and the tracker campaign at its poses (module docstring).

    Args:
        layouts: the features (:func:`~pincal.measurements.contact_simulation.simulate_contacts`).
        n_rows: rows of the probe campaign (and of the tracker's).
        seed: seed of the truth, the features, the poses and the noise.
        noise_m: noise per axis [m], the same for both campaigns.
        n_held_out: configurations to score on.
    """
    nominal = PoeModel.from_pinocchio(load_robot("tx60"), "flange", "shoulder")
    truth = PoeModel.from_pinocchio(perturb_joint_placements(nominal.model, seed), "flange", "shoulder")
    sim = simulate_contacts(
        nominal, truth, layouts, n_rows, seed, noise_m, workspace=TX60_CAMPAIGN_BOX, label="benchmark campaign"
    )
    rng = np.random.default_rng(seed + 1000)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = lie.exp3(rng.normal(size=3)), rng.uniform(-2.0, 2.0, 3)
    Q = sim.measurements.joints
    x = lie.act(truth.forward(Q), np.broadcast_to(sim.tool_point, (len(Q), 3)))
    tracker = MeasurementSet(
        Q,
        lie.act(X, x + rng.normal(scale=noise_m, size=x.shape)),
        joint_names=nominal.joint_names,
        source=f"simulated: tracker campaign at the poses of ({sim.description})",
    )
    held_out = configurations_in_box(truth, n_held_out, np.random.default_rng(seed + 2000), TX60_CAMPAIGN_BOX)
    return ProbeCampaign(tuple(layouts), nominal, truth, sim.tool_point, sim.measurements, tracker, held_out)


def held_out_error_mm(result: IdentificationResult, campaign: ProbeCampaign, similarity: bool = False) -> float:
    """RMS distance [mm] of the calibrated tool point from the truth's at the held-out configurations.

    Args:
        result: a calibration of ``campaign.contacts`` or ``campaign.tracker``.
        campaign: the campaign.
        similarity: align by the best similarity (rotation, translation and scale) instead of
            the best rigid transform.
    """
    assert result.tool_points is not None
    Q = campaign.held_out
    calibrated = lie.act(result.model.forward(Q), np.broadcast_to(result.tool_points[0], (len(Q), 3)))
    true = lie.act(campaign.truth.forward(Q), np.broadcast_to(campaign.tool_point, (len(Q), 3)))
    if similarity:
        s, X = similarity_fit(calibrated, true)
        aligned = lie.act(X, s * calibrated)
    else:
        aligned = lie.act(kabsch(calibrated, true), calibrated)
    return float(np.sqrt(np.mean(np.sum((aligned - true) ** 2, axis=1)))) * 1e3
