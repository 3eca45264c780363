"""A sensor on the hand (frame="hand"): residuals, Jacobians, start values, gauge and validation (SIMULATED data)."""

import numpy as np
import pytest
from conftest import check_jacobian

from pincal import lie
from pincal.exceptions import InputError
from pincal.identification.hand_eye import hand_eye_start, rotation_mean
from pincal.identification.kinds import HandSensor, make_kind
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.error_model import Poe42
from pincal.measurements import MeasurementSet


def hand_rows(poe, rng, n=24, n_targets=2, orientation=True, mount=None):
    """Readings of fixed targets by a sensor on the nominal tool: configurations, targets, mount (exact)."""
    Q = poe.random_configurations(n, rng)
    mount = lie.exp6(rng.normal(size=6) * [0.05, 0.05, 0.1, 1, 1, 1]) if mount is None else mount
    targets = np.array([lie.exp6(rng.normal(size=6) * [0.3, 0.3, 0.3, 1, 1, 1]) for _ in range(n_targets)])
    index = np.arange(n) % n_targets
    S = poe.forward(Q) @ mount
    local = lie.inverse(S) @ targets[index]  # each target's pose in the sensor frame
    rotations = local[:, :3, :3] if orientation else None
    mset = MeasurementSet(Q, local[:, :3, 3], rotations, targets=index, source="simulated hand rows")
    return mset, mount, targets


@pytest.mark.parametrize("orientation", [True, False])
def test_hand_jacobian_matches_central_differences(tx60, orientation):
    """Chain, mounting and target columns of the hand kind's Jacobian equal central differences (1e-6 relative)."""
    rng = np.random.default_rng(int(orientation))
    mset, mount, targets = hand_rows(tx60, rng, orientation=orientation)
    noisy = MeasurementSet(
        mset.joints, mset.positions + rng.normal(scale=1e-3, size=(len(mset), 3)), mset.rotations, targets=mset.targets
    )
    start = targets.copy()
    start[:, :3, 3] += 0.01
    kind = HandSensor(noisy, lie.exp6(lie.log6(mount) + 0.01), targets=start)
    problem = CalibrationProblem(Poe42(tx60), kind)
    assert problem.n_params == 42 + 6 + 2 * (6 if orientation else 3)
    p = rng.normal(scale=2e-3, size=problem.n_params)
    p[42:] += rng.normal(scale=0.05, size=problem.n_params - 42)  # away from the start: J_r(mu), J_r(rho) matter
    check_jacobian(problem, p)
    r = problem.residuals(p)
    assert problem.fitness(p) == pytest.approx(problem.item_norms(p).sum(), rel=1e-12)
    dp, dphi = problem.errors(p)  # base-frame vectors of the residuals' lengths
    lengths = np.linalg.norm(r.reshape(len(noisy), -1, 3), axis=2)
    np.testing.assert_allclose(np.linalg.norm(dp, axis=1), lengths[:, 0] / 1e3, rtol=1e-12)
    if orientation:
        np.testing.assert_allclose(np.linalg.norm(dphi, axis=1), lengths[:, 1] / 10, rtol=1e-12)
    np.testing.assert_allclose(problem.fitness(np.stack([p, 0 * p]))[0], problem.fitness(p), rtol=1e-12)


@pytest.mark.parametrize("orientation", [True, False])
def test_hand_start_values_recover_an_exact_mount_and_targets(tx60, orientation):
    """On exact rows, the closed-form start (no sensor_pose) gives the true mounting and targets: zero residuals."""
    rng = np.random.default_rng(10 + int(orientation))
    mset, mount, targets = hand_rows(tx60, rng, n=30, orientation=orientation)
    started = HandSensor(mset).started(tx60)
    np.testing.assert_allclose(started.mount0, mount, atol=1e-9)
    np.testing.assert_allclose(started.targets0[:, :3, 3], targets[:, :3, 3], atol=1e-9)
    if orientation:
        np.testing.assert_allclose(started.targets0[:, :3, :3], targets[:, :3, :3], atol=1e-9)
    problem = CalibrationProblem(Poe42(tx60), started)
    np.testing.assert_allclose(problem.residuals(problem.zero()), 0.0, atol=1e-6)
    given = HandSensor(mset, sensor_pose=mount).started(tx60)
    np.testing.assert_allclose(given.targets0[:, :3, 3], targets[:, :3, 3], atol=1e-12)


def test_hand_eye_start_from_positions_uses_the_spread_of_the_readings(tx60):
    """From positions alone the mounting's rotation comes from the readings' spread (exact rows: exact rotation)."""
    rng = np.random.default_rng(3)
    mset, mount, _ = hand_rows(tx60, rng, n=20, n_targets=1, orientation=False)
    T = tx60.forward(mset.joints)
    got = hand_eye_start(T, mset.positions, np.zeros(len(mset), dtype=int), 1)
    np.testing.assert_allclose(got, mount, atol=1e-9)


def test_rotation_mean_is_the_geodesic_mean():
    """The rotation mean of exp(+-a) R is R (symmetric spread), and weights pull it toward a rotation."""
    rng = np.random.default_rng(4)
    R = lie.exp3(rng.normal(size=3))
    a = rng.normal(scale=0.2, size=(5, 3))
    spread = np.concatenate([lie.exp3(a), lie.exp3(-a)]) @ R
    np.testing.assert_allclose(rotation_mean(spread), R, atol=1e-12)
    pulled = rotation_mean(np.stack([R, lie.exp3(np.array([0.3, 0, 0])) @ R]), [1.0, 3.0])
    np.testing.assert_allclose(lie.log3(pulled @ R.T), [0.225, 0, 0], atol=1e-12)


def test_hand_rebase_keeps_the_residuals(tx60):
    """Moving the base by X and the targets with it (rebase) keeps every residual; the base-frame errors turn by R_X."""
    rng = np.random.default_rng(5)
    for orientation in (True, False):
        mset, mount, targets = hand_rows(tx60, rng, orientation=orientation)
        kind = HandSensor(mset, mount, targets=targets)
        nu = rng.normal(scale=0.01, size=kind.n_params)
        X = lie.exp6(rng.normal(size=6))
        T = tx60.forward(mset.joints)
        dp, dphi = kind.errors(T, nu)
        dp2, dphi2 = kind.errors(X @ T, kind.rebase(nu, X))
        np.testing.assert_allclose(kind.residuals(X @ T, kind.rebase(nu, X)), kind.residuals(T, nu), atol=1e-12)
        np.testing.assert_allclose(dp2, dp @ X[:3, :3].T, atol=1e-12)
        if orientation:
            np.testing.assert_allclose(dphi2, dphi @ X[:3, :3].T, atol=1e-10)


def test_hand_validation_refits_a_target_identification_never_saw(tx60):
    """Validation rows of a new target: refitted with the model held (exact rows: zero error); known ones carried."""
    rng = np.random.default_rng(6)
    mset, mount, targets = hand_rows(tx60, rng, n=30, n_targets=3, orientation=True)
    ident = mset.subset(mset.targets != 2)
    kind = HandSensor(ident, mount).started(tx60)
    problem = CalibrationProblem(Poe42(tx60), kind)
    held = problem.held_out(mset.subset(mset.targets != 0))  # targets 1 (seen) and 2 (new)
    assert held.target.kind.target_labels == ("1", "2")
    dp, dphi = held.errors(problem.zero())
    np.testing.assert_allclose(dp, 0.0, atol=1e-9)
    np.testing.assert_allclose(dphi, 0.0, atol=1e-9)
    p = problem.zero()
    p[42 + 6 + 6] = 1e-3  # move target 1 (the second of the identification's): carried to validation
    dp, _ = held.errors(p)
    seen = held.measurements.targets == 1  # indices into the file's labels 0, 1, 2
    np.testing.assert_allclose(dp[seen], [[-1e-3, 0, 0]] * int(seen.sum()), atol=1e-9)
    np.testing.assert_allclose(dp[~seen], 0.0, atol=1e-9)


def test_hand_options_and_bad_input(tx60):
    """frame='hand' takes sensor_pose only; a bad sensor pose or orientation rows without pose targets are refused."""
    rng = np.random.default_rng(7)
    mset, _, _ = hand_rows(tx60, rng, n=6)
    assert isinstance(make_kind("hand", mset, sensor_pose=np.eye(4), tool_points=None), HandSensor)
    with pytest.raises(InputError, match="frame 'hand' takes no tool_points"):
        make_kind("hand", mset, tool_points=np.zeros((2, 3)))
    with pytest.raises(InputError, match="sensor_pose"):
        HandSensor(mset, sensor_pose=np.eye(3))
    with pytest.raises(InputError, match="not a rotation"):
        HandSensor(mset, sensor_pose=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(InputError, match="need targets with orientations"):
        HandSensor(mset, pose_targets=False)
