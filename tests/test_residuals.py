"""Residuals, weighting and the paper's fitness (eq. 13)."""

import numpy as np
import pytest
from conftest import check_jacobian

from pincal import lie
from pincal.exceptions import InputError
from pincal.identification.kinds import BaseFrame, TrackerFrame
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.kinematics.error_model import Poe42
from pincal.measurements import MeasurementSet


def offset_measurements(tx60, rng, n=20):
    """Measurements of the nominal TX60 moved by known position and orientation offsets."""
    Q = tx60.random_configurations(n, rng)
    T = tx60.forward(Q)
    dp = rng.normal(scale=1e-3, size=(n, 3))
    dphi = rng.normal(scale=1e-3, size=(n, 3))
    return MeasurementSet(Q, T[:, :3, 3] + dp, lie.exp3(dphi) @ T[:, :3, :3]), dp, dphi


def test_errors_are_position_difference_and_rotation_log(tx60):
    """Errors: dp = p_meas - p_model [m] and dphi = log3(R_meas R_model^T) [rad], not log6's linear part."""
    rng = np.random.default_rng(0)
    mset, dp, dphi = offset_measurements(tx60, rng)
    problem = CalibrationProblem(Poe42(tx60), mset)
    got_dp, got_dphi = problem.errors(np.zeros(42))
    np.testing.assert_allclose(got_dp, dp, atol=1e-15)
    np.testing.assert_allclose(got_dphi, dphi, atol=1e-15)


def test_fitness_is_eq13_in_mm_and_rad(tx60):
    """Fitness f = sum_j sqrt(k1 |dphi_j|^2 + |dp_j|^2) with dp in mm, dphi in rad, k1 = 100."""
    rng = np.random.default_rng(1)
    mset, dp, dphi = offset_measurements(tx60, rng)
    problem = CalibrationProblem(Poe42(tx60), mset)
    expected = np.sum(np.sqrt(100 * np.sum(dphi**2, axis=1) + np.sum((dp * 1e3) ** 2, axis=1)))
    assert problem.fitness(np.zeros(42)) == pytest.approx(expected, rel=1e-12)
    assert problem.cost(np.zeros(42)) == pytest.approx(np.sum(problem.residuals(np.zeros(42)) ** 2), rel=1e-12)
    k1 = CalibrationProblem(Poe42(tx60), mset, Weighting(k1_mm2_per_rad2=400))
    expected = np.sum(np.sqrt(400 * np.sum(dphi**2, axis=1) + np.sum((dp * 1e3) ** 2, axis=1)))
    assert k1.fitness(np.zeros(42)) == pytest.approx(expected, rel=1e-12)


def test_fitness_of_many_parameter_sets(tx60):
    """fitness((P, B)) equals fitness of each row."""
    rng = np.random.default_rng(2)
    mset, _, _ = offset_measurements(tx60, rng)
    problem = CalibrationProblem(Poe42(tx60), mset)
    P = rng.normal(scale=1e-3, size=(5, 42))
    np.testing.assert_allclose(problem.fitness(P), [problem.fitness(p) for p in P], rtol=1e-13)
    np.testing.assert_allclose(problem.cost(P), [problem.cost(p) for p in P], rtol=1e-13)


def test_sigma_weighting_and_row_weights(tx60):
    """With sigmas each residual is divided by its sigma; row weights multiply the row."""
    rng = np.random.default_rng(3)
    mset, dp, dphi = offset_measurements(tx60, rng, n=4)
    weights = np.array([1.0, 2.0, 0.5, 1.0])
    mset = MeasurementSet(mset.joints, mset.positions, mset.rotations, weights=weights)
    w = Weighting(sigma_position_m=2e-5, sigma_orientation_rad=1e-4)
    r = CalibrationProblem(Poe42(tx60), mset, w).weighted(np.zeros(42)).reshape(-1, 6)
    np.testing.assert_allclose(r[:, :3], weights[:, None] * dp / 2e-5, rtol=1e-9)
    np.testing.assert_allclose(r[:, 3:], weights[:, None] * dphi / 1e-4, rtol=1e-9)
    assert "sigma_p = 0.02 mm" in w.describe()
    assert "k1 = 100 mm^2/rad^2" in Weighting().describe()


def test_weighting_rejects_bad_values():
    """Half-given sigmas and non-positive values are InputErrors."""
    with pytest.raises(InputError, match="both"):
        Weighting(sigma_position_m=1e-5)
    with pytest.raises(InputError, match="k1"):
        Weighting(k1_mm2_per_rad2=-1)


def test_position_only_residuals_and_tool_points(tx60):
    """Position-only rows give 3 residuals each, measured at the target's tool point."""
    rng = np.random.default_rng(4)
    Q = tx60.random_configurations(6, rng)
    points = np.array([[0.0, 0.0, 0.1], [0.05, 0.0, 0.0]])
    targets = np.array([0, 1, 0, 1, 0, 1])
    T = tx60.forward(Q)
    mset = MeasurementSet(Q, lie.act(T, points[targets]), targets=targets)
    problem = CalibrationProblem(Poe42(tx60), BaseFrame(mset, tool_points=points))
    assert problem.n_residuals == 18 and problem.n_items == 6
    np.testing.assert_allclose(problem.residuals(np.zeros(42)), 0, atol=1e-12)
    with pytest.raises(InputError, match="tool_points"):
        BaseFrame(mset, tool_points=points[:1])


def test_joint_count_mismatch(tx60):
    """Measurements with the wrong number of joints are refused naming the counts."""
    mset = MeasurementSet(np.zeros((3, 5)), np.zeros((3, 3)), source="five.csv")
    with pytest.raises(InputError, match="five.csv: 5 joint values per row, the chain has 6"):
        CalibrationProblem(Poe42(tx60), mset)


@pytest.mark.parametrize("orientation", [True, False])
@pytest.mark.parametrize("with_points", [True, False])
@pytest.mark.parametrize("with_tracker", [True, False])
def test_jacobian_with_points_and_tracker_matches_central_differences(tx60, orientation, with_points, with_tracker):
    """Target-point and tracker-frame blocks of the Jacobian equal central differences (1e-6 relative)."""
    rng = np.random.default_rng([int(orientation), int(with_points), int(with_tracker)])
    Q = tx60.random_configurations(30, rng)
    targets = np.tile([0, 1], 15)
    tracker = lie.exp6(rng.normal(size=6) * [1, 1, 1, 1, 1, 1])
    points = np.array([[0.02, 0.0, 0.05], [-0.03, 0.01, 0.04]])
    T = tx60.forward(Q)
    y = lie.act(tracker, lie.act(T, points[targets]))
    rotations = tracker[:3, :3] @ T[:, :3, :3] if orientation else None
    mset = MeasurementSet(Q, y + rng.normal(scale=1e-3, size=y.shape), rotations, targets=targets)
    if with_tracker:
        kind = TrackerFrame(mset, points + 0.01, with_points, tracker=lie.exp6(lie.log6(tracker) + 0.01))
    else:
        kind = BaseFrame(mset, points + 0.01, with_points)
    problem = CalibrationProblem(Poe42(tx60), kind)
    p = rng.normal(scale=2e-3, size=problem.n_params)
    check_jacobian(problem, p)
    np.testing.assert_allclose(problem.fitness(p[None])[0], problem.fitness(p), rtol=1e-12)
    expected = problem.item_norms(p).sum()
    assert problem.fitness(p) == pytest.approx(expected, rel=1e-12)


def test_parameter_layout_names(tx60):
    """Kinematic, target and tracker blocks are named and sized in that order."""
    Q = tx60.random_configurations(4, 0)
    mset = MeasurementSet(Q, tx60.forward(Q)[:, :3, 3], targets=np.array([0, 1, 0, 1]))
    problem = CalibrationProblem(Poe42(tx60), TrackerFrame(mset, estimate_points=True, tracker=np.eye(4)))
    assert problem.n_params == 42 + 6 + 6
    assert problem.param_names[42] == "target_0.dx [m]" and problem.param_names[-1] == "tracker.dwz [rad]"
    assert problem.param_units[-1] == "rad" and problem.param_units[-4] == "m"
