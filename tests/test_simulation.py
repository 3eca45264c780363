"""The campaign simulator: Table 2 truth, noise, workspace, outliers, compliance, reflectors."""

import numpy as np
import pytest
from conftest import cached_poe

from pincal import lie
from pincal.exceptions import InputError
from pincal.identification.metrics import evaluate
from pincal.kinematics.error_model import Poe42
from pincal.measurements.simulation import (
    TABLE2,
    TX60_CAMPAIGN_BOX,
    TrackerNoise,
    configurations_in_box,
    gravity_deflection,
    random_truth,
    simulate_campaign,
    table2_truth,
)


def test_table2_truth_adds_the_paper_errors(tx60):
    """Table 2 is added to the nominal twists (w in rad, v in mm) and the tool is g_SH exp(dxi_SH)."""
    truth = table2_truth(tx60)
    np.testing.assert_allclose(truth.twists[:, 3:] - tx60.twists[:, 3:], TABLE2[:3, :6].T, atol=1e-16)
    np.testing.assert_allclose((truth.twists[:, :3] - tx60.twists[:, :3]) * 1e3, TABLE2[3:, :6].T, atol=1e-13)
    dxi = np.concatenate([TABLE2[3:, 6] * 1e-3, TABLE2[:3, 6]])
    np.testing.assert_allclose(truth.tool_matrix, tx60.tool_matrix @ lie.exp6(dxi), atol=1e-16)
    np.testing.assert_allclose(Poe42(tx60).to_paper_table(Poe42(tx60).parameters_of(truth)), TABLE2, atol=1e-12)
    with pytest.raises(InputError, match="6 joints"):
        table2_truth(cached_poe("panda"))


def test_noise_free_campaign_is_the_truth(tx60):
    """Without noise the truth model explains every row exactly; the nominal misses by ~0.6 mm."""
    truth = table2_truth(tx60)
    c = simulate_campaign(tx60, truth, 200, seed=1, noise=TrackerNoise(0.0, 0.0))
    assert evaluate(truth, c.measurements).acpe_mm < 1e-12
    assert 0.3 < evaluate(tx60, c.measurements).acpe_mm < 1.5
    assert c.measurements.source.startswith("simulated") and c.measurements.is_simulated
    np.testing.assert_allclose(c.true_positions, c.measurements.positions, atol=0)


def test_noise_has_the_requested_sigma(tx60):
    """Position and orientation noise have the requested standard deviation per axis (2000 rows)."""
    truth = table2_truth(tx60)
    noise = TrackerNoise(sigma_position_m=2e-5, sigma_orientation_rad=1e-4)
    c = simulate_campaign(tx60, truth, 2000, seed=2, noise=noise)
    dp = c.measurements.positions - c.true_positions
    dphi = lie.log3(c.measurements.rotations @ np.swapaxes(c.true_rotations, 1, 2))
    np.testing.assert_allclose(dp.std(axis=0), 2e-5, rtol=0.06)
    np.testing.assert_allclose(dphi.std(axis=0), 1e-4, rtol=0.06)
    assert "0.02 mm" in c.description and "seed 2" in c.description


def test_seeded_and_reproducible(tx60):
    """The same seed gives the same campaign, another seed another one."""
    truth = table2_truth(tx60)
    a, b = (simulate_campaign(tx60, truth, 20, seed=3) for _ in range(2))
    np.testing.assert_array_equal(a.measurements.joints, b.measurements.joints)
    np.testing.assert_array_equal(a.measurements.positions, b.measurements.positions)
    c = simulate_campaign(tx60, truth, 20, seed=4)
    assert not np.allclose(a.measurements.joints, c.measurements.joints)


def test_workspace_box_and_joint_bounds(tx60):
    """Configurations respect the joint bounds and put the tool inside the box."""
    rng = np.random.default_rng(5)
    bounds = (np.full(6, -1.0), np.full(6, 1.0))
    Q = configurations_in_box(tx60, 300, rng, TX60_CAMPAIGN_BOX, bounds)
    assert Q.shape == (300, 6) and np.all(np.abs(Q) <= 1.0)
    p = tx60.forward(Q)[:, :3, 3]
    assert np.all(p >= TX60_CAMPAIGN_BOX[0]) and np.all(p <= TX60_CAMPAIGN_BOX[1])
    with pytest.raises(InputError, match="put the tool in the box"):
        configurations_in_box(tx60, 5, rng, (np.full(3, 5.0), np.full(3, 6.0)), max_draws=10_000)


def test_outliers(tx60):
    """n_outliers rows carry a gross position error of the requested size."""
    truth = table2_truth(tx60)
    c = simulate_campaign(tx60, truth, 50, seed=6, noise=TrackerNoise(0.0, 0.0), n_outliers=3, outlier_m=5e-3)
    err = np.linalg.norm(c.measurements.positions - c.true_positions, axis=1)
    assert len(c.outlier_rows) == 3
    np.testing.assert_allclose(err[c.outlier_rows], 5e-3, rtol=1e-12)
    assert np.count_nonzero(err) == 3
    assert "3 outliers of 5 mm" in c.description


def test_gravity_compliance_deflects_joints(tx60):
    """Compliance deflects each joint by c * gravity torque, the compliance block's sign; joint 1 carries none."""
    from pincal.kinematics.compliance import torque_compliance

    Q = np.array([[0.0, 0.5, 0.5, 0.0, 0.3, 0.0]])
    d = gravity_deflection(tx60, Q, 1e-5)
    assert abs(d[0, 0]) < 1e-15 and abs(d[0, 1]) > 1e-5
    np.testing.assert_allclose(Q + d, torque_compliance(tx60, 1e-5).effective_joints(Q), atol=1e-15)
    truth = table2_truth(tx60)
    stiff = simulate_campaign(tx60, truth, 30, seed=7, noise=TrackerNoise(0.0, 0.0))
    soft = simulate_campaign(tx60, truth, 30, seed=7, noise=TrackerNoise(0.0, 0.0), compliance_rad_per_nm=1e-5)
    assert evaluate(truth, soft.measurements).acpe_mm > 10 * evaluate(truth, stiff.measurements).acpe_mm + 1e-3


def test_position_only_with_several_reflectors(tx60):
    """Each configuration gives one position-only row per reflector, with targets 0..K-1."""
    points = np.array([[0.05, 0, 0.02], [0, 0.05, 0.02], [0, 0, 0.08]])
    c = simulate_campaign(tx60, table2_truth(tx60), 10, seed=8, orientation=False, tool_points=points)
    m = c.measurements
    assert len(m) == 30 and not m.has_orientation and m.n_targets == 3
    np.testing.assert_array_equal(m.targets[:6], [0, 1, 2, 0, 1, 2])
    np.testing.assert_array_equal(m.joints[0], m.joints[2])
    with pytest.raises(InputError, match="position-only"):
        simulate_campaign(tx60, table2_truth(tx60), 10, orientation=True, tool_points=points)


@pytest.mark.parametrize("name", ["poe42", "revolute"])
def test_random_truth_bounds(name, tx60):
    """Random truths stay inside the requested bounds per parameter unit."""
    truth, p = random_truth(tx60, rng=9, angle_rad=2e-3, length_m=3e-3, error_model=name)
    assert np.all(np.abs(p) <= 3e-3) and np.abs(p).max() > 1e-3
    if name == "revolute":
        np.testing.assert_allclose(np.linalg.norm(truth.twists[:, 3:], axis=1), 1.0, atol=1e-15)


def test_joint_offsets_fold_into_twists(tx60):
    """apply_joint_offsets(poe, d).forward(theta) equals poe.forward(theta + d) to 1e-14."""
    from pincal.measurements.simulation import apply_joint_offsets

    rng = np.random.default_rng(10)
    d = rng.uniform(-0.05, 0.05, 6)
    Q = tx60.random_configurations(100, rng)
    np.testing.assert_allclose(apply_joint_offsets(tx60, d).forward(Q), tx60.forward(Q + d), atol=1e-14)


def test_hard_truth_is_far_from_nominal(tx60):
    """Hard truths move the TX60 by millimetres to centimetres and differ per seed."""
    from pincal.measurements.simulation import hard_truth

    Q = tx60.random_configurations(200, 11)
    errors = []
    for seed in range(3):
        truth = hard_truth(tx60, seed)
        errors.append(np.linalg.norm(truth.forward(Q)[:, :3, 3] - tx60.forward(Q)[:, :3, 3], axis=1).mean())
    assert min(errors) > 2e-3 and max(errors) < 0.1
    assert len(set(np.round(errors, 6))) == 3
