"""Laser-tracker workflows: position-only and multi-reflector data, the tracker frame, outliers, uncertainty."""

import dataclasses

import numpy as np
import pytest
from conftest import cached_model, cached_poe

from pincal import PoeModel, lie
from pincal.identification import CalibrationSettings, calibrate
from pincal.identification.residuals import Weighting
from pincal.measurements import MeasurementSet
from pincal.measurements.simulation import (
    TX60_CAMPAIGN_BOX,
    TX60_CAMPAIGN_JOINT_RANGE_DEG,
    perturb_joint_placements,
    simulate_campaign,
    table2_truth,
)

REFLECTORS = np.array([[0.05, 0.0, 0.03], [-0.03, 0.04, 0.02], [0.0, -0.05, 0.06]])
TX60_BOUNDS = (-np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG), np.radians(TX60_CAMPAIGN_JOINT_RANGE_DEG))


def floor_and_ratio(result, campaign, valid_index):
    """Validation ACPE over the noise floor (the truth's own validation error)."""
    m = campaign.measurements
    floor = np.linalg.norm(m.positions[valid_index] - campaign.true_positions[valid_index], axis=1).mean() * 1e3
    return result.validation_after.acpe_mm / floor


def split_rows(mset, n_ident_configs, seed=0):
    """Identification and validation subsets plus the validation row indices."""
    ident, valid = mset.split(n_ident_configs, seed=seed)
    ids = mset.configuration_ids
    valid_configs = set(ids[np.isin(mset.rows, valid.rows)])
    return ident, valid, np.flatnonzero(np.isin(ids, list(valid_configs)))


def ur10_truth(seed):
    """UR10 (tool0) with +-2 mm / +-0.3 deg errors on every joint placement."""
    nominal = cached_poe("ur10")
    truth_model = perturb_joint_placements(cached_model("ur10"), seed)
    return nominal, PoeModel.from_pinocchio(truth_model, "tool0")


@pytest.mark.parametrize("n_reflectors", [1, 3])
def test_position_only_tx60_reaches_the_noise_floor(n_reflectors, tx60):
    """Position-only TX60 (Table 2 truth), 1 or 3 reflectors known to 20 mm: validation <= 1.2x the floor."""
    c = simulate_campaign(
        tx60,
        table2_truth(tx60),
        160,
        seed=n_reflectors,
        orientation=False,
        tool_points=REFLECTORS[:n_reflectors],
        workspace=TX60_CAMPAIGN_BOX,
        joint_bounds=TX60_BOUNDS,
    )
    ident, valid, vi = split_rows(c.measurements, 110)
    result = calibrate(tx60, ident, validation=valid, tool_points=REFLECTORS[:n_reflectors] + 0.02)
    assert floor_and_ratio(result, c, vi) <= 1.2
    assert result.validation_after.acae_deg is None
    # The tool block cannot be told from the reflector points: fixed and named.
    assert {f"tool.d{k}{a} [{u}]" for k, u in (("v", "m"), ("w", "rad")) for a in "xyz"} <= set(result.fixed_parameters)
    assert result.report()["fixed_parameters"] == list(result.fixed_parameters)


@pytest.mark.parametrize("n_reflectors", [1, 3])
@pytest.mark.parametrize("error_model", ["revolute", "poe42"])
def test_position_only_ur10_reaches_the_noise_floor(n_reflectors, error_model):
    """Position-only UR10 (joint placements off by 2 mm / 0.3 deg), 1 or 3 reflectors: <= 1.2x the floor."""
    nominal, truth = ur10_truth(n_reflectors)
    c = simulate_campaign(
        nominal, truth, 160, seed=10 + n_reflectors, orientation=False, tool_points=REFLECTORS[:n_reflectors]
    )
    ident, valid, vi = split_rows(c.measurements, 110)
    result = calibrate(
        nominal, ident, validation=valid, error_model=error_model, tool_points=REFLECTORS[:n_reflectors] - 0.02
    )
    assert floor_and_ratio(result, c, vi) <= 1.2


def to_tracker(mset: MeasurementSet, X: np.ndarray) -> MeasurementSet:
    """The same rows measured in a tracker frame: y_T = X y_B."""
    rotations = None if mset.rotations is None else X[:3, :3] @ mset.rotations
    return dataclasses.replace(mset, positions=lie.act(X, mset.positions), rotations=rotations)


def test_tracker_registration_from_20_random_placements(tx60):
    """Any tracker placement (random rotation, up to 5 m away), reflectors unknown to +-50 mm: all 20 succeed."""
    rng = np.random.default_rng(2024)
    truth = table2_truth(tx60)
    for trial in range(20):
        X = np.eye(4)
        X[:3, :3] = lie.exp3(rng.normal(size=3) * 2.0)
        X[:3, 3] = rng.uniform(-5.0, 5.0, 3)
        full_pose = trial % 2 == 0
        points = None if full_pose else REFLECTORS
        c = simulate_campaign(
            tx60,
            truth,
            80,
            seed=100 + trial,
            orientation=full_pose,
            tool_points=points,
            workspace=TX60_CAMPAIGN_BOX,
            joint_bounds=TX60_BOUNDS,
        )
        tracked = dataclasses.replace(
            c, measurements=to_tracker(c.measurements, X), true_positions=lie.act(X, c.true_positions)
        )
        ident, valid, vi = split_rows(tracked.measurements, 55, seed=trial)
        guess = None if full_pose else REFLECTORS + rng.uniform(-0.05, 0.05, REFLECTORS.shape)
        result = calibrate(tx60, ident, validation=valid, frame="tracker", tool_points=guess, method="lm")
        ratio = floor_and_ratio(result, tracked, vi)
        assert ratio <= 1.3, (trial, ratio)
        assert result.validation_before.acpe_mm > 0.3  # the nominal model, registered, is off by the Table 2 errors
        np.testing.assert_allclose(result.tracker[:3, :3], X[:3, :3], atol=5e-3)
        np.testing.assert_allclose(result.tracker[:3, 3], X[:3, 3], atol=5e-3)


def test_tracker_solution_stays_in_the_nominal_base(tx60):
    """In the tracker frame the calibrated chain is re-based next to the nominal one (twists within 2e-3)."""
    rng = np.random.default_rng(7)
    X = np.eye(4)
    X[:3, :3] = lie.exp3(rng.normal(size=3))
    X[:3, 3] = [2.0, -1.0, 0.5]
    truth = table2_truth(tx60)
    c = simulate_campaign(tx60, truth, 110, seed=7, workspace=TX60_CAMPAIGN_BOX, joint_bounds=TX60_BOUNDS)
    result = calibrate(tx60, to_tracker(c.measurements, X), frame="tracker", method="lm")
    assert np.abs(result.model.twists - tx60.twists).max() < 2e-3
    assert len(result.fixed_parameters) == 6  # the base frame cannot be told from the tracker's


def test_three_outliers_of_5_mm(tx60):
    """Three gross 5 mm errors among 110 rows: rejected, validation ACPE within 10 % of the clean fit."""
    from pincal.measurements.datasets import load_default

    nominal, mset = load_default()
    ident, valid = mset.split(110, seed=0)
    clean = calibrate(nominal, ident, validation=valid)
    rng = np.random.default_rng(3)
    bad_rows = rng.choice(len(ident), 3, replace=False)
    positions = ident.positions.copy()
    direction = rng.normal(size=(3, 3))
    positions[bad_rows] += 5e-3 * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    dirty = dataclasses.replace(ident, positions=positions)
    robust = calibrate(nominal, dirty, validation=valid, outliers="reject")
    assert robust.validation_after.acpe_mm < 1.10 * clean.validation_after.acpe_mm
    assert sorted(r.index for r in robust.rejected) == sorted(bad_rows.tolist())
    assert {r["row"] for r in robust.report()["outliers"]["rejected"]} == set(ident.rows[bad_rows].tolist())
    assert all(r.position_error_mm > 4.0 for r in robust.rejected)
    naive = calibrate(nominal, dirty, validation=valid)
    assert naive.validation_after.acpe_mm > 3 * clean.validation_after.acpe_mm  # the case is not trivial


def test_predicted_accuracy_matches_the_true_model_error(tx60):
    """Predicted workspace accuracy within 15 % of the real error over 8 noise draws; sigma0 within 5 % of 1.

    With the true sigmas as weights, the covariance propagated to the workspace predicts the
    RMS error of the calibrated model against the truth (one draw varies by +-25 %, the mean
    of 8 by ~5 %); the a-posteriori sigma0 of unit weight is then ~1.
    """
    truth = table2_truth(tx60)
    weighting = Weighting(sigma_position_m=1e-5, sigma_orientation_rad=float(np.radians(0.003)))  # the true noise
    settings = CalibrationSettings(weighting=weighting)
    fixed = {"error_model": "poe42", "prior": None, "compliance": None, "settings": settings}
    real_sq, predicted, sigma0 = [], [], []
    for seed in range(11, 19):
        c = simulate_campaign(tx60, truth, 110, seed=seed, workspace=TX60_CAMPAIGN_BOX, joint_bounds=TX60_BOUNDS)
        result = calibrate(tx60, c.measurements, "lm", **fixed)
        Qd = c.measurements.joints
        Q = np.random.default_rng(0).uniform(Qd.min(axis=0), Qd.max(axis=0), size=(2000, 6))
        real = np.linalg.norm(result.model.forward(Q)[:, :3, 3] - truth.forward(Q)[:, :3, 3], axis=1) * 1e3
        u = result.uncertainty
        assert u.predicted_p95_mm > u.predicted_mean_mm > 0
        real_sq.append(np.mean(real**2))
        predicted.append(u.predicted_mean_mm)
        sigma0.append(u.sigma0)
    assert 0.85 < np.mean(predicted) / np.sqrt(np.mean(real_sq)) < 1.15
    assert 0.95 < np.mean(sigma0) < 1.05  # residuals divided by the true sigmas: unit variance
    std = result.report()["uncertainty"]["parameter_std"]
    assert len(std) == 42 and all(v is None or v > 0 for v in std.values())
