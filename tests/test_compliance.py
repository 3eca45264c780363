"""Joint compliance under gravity: torques, bases, the block's Jacobian, calibration with and without it."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_poe, check_jacobian

from pincal import calibrate, compensate, export_urdf, lie, load_calibrated
from pincal.cli import main
from pincal.exceptions import InputError
from pincal.identification.identifiability import FreeParameters
from pincal.identification.kinds import TrackerFrame
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.settings import CalibrationSettings
from pincal.identification.uncertainty import parameter_uncertainty
from pincal.kinematics.compliance import (
    ComplianceBasis,
    ComplianceSettings,
    gravity_torques,
    torque_compliance,
    with_compliance,
)
from pincal.kinematics.error_model import Poe42, RevoluteErrors
from pincal.kinematics.robots import robot_urdf_path
from pincal.measurements import MeasurementSet
from pincal.measurements.measurement_files import write_measurements
from pincal.measurements.simulation import perturb_joint_placements, random_truth, simulate_campaign, table2_truth
from pincal.output.result_files import load_calibration
from pincal.view.scene import build_scene
from pincal.view.visualization import open_view


def _massless(poe):
    """The same chain on a copy of its model whose bodies carry no mass (a kinematic-only URDF)."""
    model = pin.Model(poe.model)
    for j in range(1, model.njoints):
        model.inertias[j] = pin.Inertia.Zero()
    return type(poe).from_pinocchio(model, poe.tool_frame, poe.base_frame)


def test_torques_are_minus_pinocchio_gravity_with_payload(tx60):
    """Torques are -computeGeneralizedGravity; a payload adds the torque of a point mass at its centre of mass."""
    Q = tx60.random_configurations(5, 1)
    model, data = tx60.model, tx60.model.createData()
    iv = [model.idx_vs[j] for j in tx60.joint_ids]
    expected = np.array([-pin.computeGeneralizedGravity(model, data, q)[iv] for q in tx60.to_q(Q)])
    np.testing.assert_allclose(gravity_torques(tx60, Q), expected, atol=1e-10)
    com = np.array([0.01, -0.02, 0.1])
    extra = gravity_torques(tx60, Q, 2.0, com) - expected
    for k, q in enumerate(Q):
        # a 2 kg point at the tool-frame point com: tau = J_v(com)^T (m g) with g = (0, 0, -9.81)
        J = np.empty((3, 6))
        h = 1e-6
        for i in range(6):
            e = np.zeros(6)
            e[i] = h
            J[:, i] = (lie.act(tx60.forward(q + e), com) - lie.act(tx60.forward(q - e), com)) / (2 * h)
        np.testing.assert_allclose(extra[k], J.T @ (2.0 * np.array([0, 0, -9.81])), atol=1e-6)


@pytest.mark.parametrize("basis", ["torque", "regressor"])
@pytest.mark.parametrize("orientation", [True, False])
def test_jacobian_of_the_compliance_block_matches_central_differences(tx60, basis, orientation):
    """Every column of the Jacobian, compliance block included, equals central differences (1e-6 relative)."""
    rng = np.random.default_rng([int(orientation), len(basis)])
    Q = tx60.random_configurations(20, rng)
    T = tx60.forward(Q)
    rotations = T[:, :3, :3] if orientation else None
    mset = MeasurementSet(Q, T[:, :3, 3] + rng.normal(scale=1e-3, size=(20, 3)), rotations)
    comp = ComplianceBasis(tx60, ComplianceSettings(basis=basis, payload_kg=1.0), Q)
    kind = TrackerFrame(mset, estimate_points=not orientation, tracker=np.eye(4))
    problem = CalibrationProblem(RevoluteErrors(tx60), kind, compliance=comp)
    assert problem.compliance_block.stop == problem.n_params and problem.compliance_block.start > 0
    p = rng.normal(scale=2e-3, size=problem.n_params)
    check_jacobian(problem, p)
    np.testing.assert_allclose(problem.fitness(np.stack([p, 2 * p]))[1], problem.fitness(2 * p), rtol=1e-12)
    expected = problem.item_norms(p).sum()
    assert problem.fitness(p) == pytest.approx(expected, rel=1e-12)


def _soft(nominal, truth, tool_rms_m=0.5e-3):
    """The truth with compliant joints 2 and 3, scaled to deflect the tool by ``tool_rms_m`` RMS (simulated)."""
    Q = nominal.random_configurations(200, 0)
    c = np.zeros(nominal.n_joints)
    c[1] = c[2] = 1e-7
    rigid = truth.forward(Q)[:, :3, 3]
    moved = with_compliance(truth, torque_compliance(nominal, c)).forward(Q)[:, :3, 3]
    c *= tool_rms_m / np.sqrt(np.mean(np.sum((moved - rigid) ** 2, axis=1)))
    return with_compliance(truth, torque_compliance(nominal, c)), c


def _validation_mm(nominal, truth, compliance, seeds, error_model="poe42"):
    """Mean validation position error [mm] over simulated campaigns (110 identify, 50 validate each)."""
    settings = CalibrationSettings(uncertainty_samples=0)
    errors = []
    for seed in seeds:
        ident, valid = simulate_campaign(nominal, truth, 160, seed=seed).measurements.split(110, seed=0)
        result = calibrate(
            nominal, ident, "lm", error_model, validation=valid, prior=None, settings=settings, compliance=compliance
        )
        errors.append(result.validation_after.acpe_mm)
    return float(np.mean(errors)), result


@pytest.mark.parametrize("robot", ["tx60", "ur10"])
def test_block_reaches_the_noise_floor_under_gravity_deflections(robot):
    """Simulated ~0.5 mm deflections: plain LM stays far above the floor, the block within 1.15x of it."""
    nominal = cached_poe(robot)
    truth = table2_truth(nominal) if robot == "tx60" else random_truth(nominal, 1)[0]
    soft, c = _soft(nominal, truth)
    seeds = (3, 4, 5)
    floor, _ = _validation_mm(nominal, truth, None, seeds)  # rigid robot, plain model
    plain, _ = _validation_mm(nominal, soft, None, seeds)
    block, result = _validation_mm(nominal, soft, ComplianceSettings(), seeds)
    assert plain > 5 * floor
    assert block <= 1.15 * floor
    identified = result.model.compliance
    assert identified is not None and identified.basis == "torque"
    np.testing.assert_allclose(identified.compliance_rad_per_nm[1:3], c[1:3], rtol=0.05)


@pytest.mark.parametrize("robot", ["tx60", "ur10"])
def test_block_changes_nothing_without_deflections(robot):
    """Simulated rigid robot: validation with the block is within 2 % of the plain model's (mean of 5 campaigns)."""
    nominal = cached_poe(robot)
    truth = table2_truth(nominal) if robot == "tx60" else random_truth(nominal, 1)[0]
    seeds = (3, 4, 5, 6, 7)
    plain, _ = _validation_mm(nominal, truth, None, seeds)
    block, result = _validation_mm(nominal, truth, ComplianceSettings(), seeds)
    assert abs(block / plain - 1) < 0.02
    assert np.all(np.abs(result.model.compliance.compliance_rad_per_nm) < 1e-6)


def test_torque_of_the_true_geometry_changes_nothing(tx60):
    """Torques of the nominal geometry instead of the true one (2 mm / 0.3 deg off): effect below the noise.

    The deflection moves the tool by < 10 um (the simulated noise per axis) at any pose, and a
    calibration that uses the nominal torques still reaches the noise floor.
    """
    Q = tx60.random_configurations(200, 2)
    truth = type(tx60).from_pinocchio(perturb_joint_placements(tx60.model, 3), tx60.tool_frame, tx60.base_frame)
    on_nominal, c = _soft(tx60, truth)
    on_truth = with_compliance(truth, torque_compliance(truth, c))  # the real arm: torques of its own geometry
    deflection = np.linalg.norm(on_truth.forward(Q)[:, :3, 3] - truth.forward(Q)[:, :3, 3], axis=1)
    assert np.sqrt(np.mean(deflection**2)) > 0.3e-3
    assert np.abs(on_truth.forward(Q) - on_nominal.forward(Q))[:, :3, 3].max() < 1e-5
    floor, _ = _validation_mm(tx60, truth, None, (3, 4))
    block, _ = _validation_mm(tx60, on_truth, ComplianceSettings(), (3, 4))
    assert block <= 1.15 * floor


def test_regressor_basis_without_inertias_fits_the_deflection(tx60):
    """A kinematic-only URDF: the model-free basis explains a simulated deflection to the noise floor."""
    truth = table2_truth(tx60)
    soft, _ = _soft(tx60, truth)
    massless = _massless(tx60)
    with pytest.raises(InputError, match="needs link masses"):
        ComplianceBasis(massless, ComplianceSettings(basis="torque"), tx60.random_configurations(5, 0))
    with pytest.raises(InputError, match="'joint_1': no gravity torque reaches it"):
        ComplianceBasis(massless, ComplianceSettings(joints=("joint_1",)), tx60.random_configurations(5, 0))
    with pytest.raises(InputError, match="'joint_1': its gravity torque is zero"):
        ComplianceBasis(tx60, ComplianceSettings(joints=("joint_1",)), tx60.random_configurations(5, 0))
    settings = CalibrationSettings(uncertainty_samples=0)
    ident, valid = simulate_campaign(tx60, soft, 160, seed=3).measurements.split(110, seed=0)
    floor, _ = _validation_mm(tx60, truth, None, (3,))
    result = calibrate(
        massless, ident, "lm", "poe42", validation=valid, prior=None, settings=settings, compliance=ComplianceSettings()
    )
    assert result.model.compliance.basis == "regressor"
    assert result.validation_after.acpe_mm <= 1.15 * floor
    assert any(".g1 [rad]" in name for name in result.problem.param_names)


def test_constant_torques_are_fixed_and_named(tx60):
    """Poses that leave joint 2's and 3's torques unchanged: their compliance is fixed as unobservable, by name."""
    rng = np.random.default_rng(4)
    Q = tx60.random_configurations(60, rng)
    Q[:, 1:3] = [0.3, 0.8]  # the torque of joints 2 and 3 depends only on q2, q3 (and the wrist, a little)
    Q[:, 3:5] = 0.0
    T = tx60.forward(Q)
    mset = MeasurementSet(Q, T[:, :3, 3], T[:, :3, :3])
    result = calibrate(
        tx60,
        mset,
        "lm",
        "poe42",
        prior=None,
        settings=CalibrationSettings(uncertainty_samples=0),
        compliance=ComplianceSettings(joints=("joint_2", "joint_3")),
    )
    fixed = set(np.array(result.problem.param_names)[~result.free])
    assert {"compliance.joint_2 [rad]", "compliance.joint_3 [rad]"} <= fixed


@pytest.fixture(scope="module")
def soft_result():
    """A poe42 calibration with the compliance block on a simulated compliant TX60 (Table 2 errors)."""
    nominal = cached_poe("tx60")
    soft, c = _soft(nominal, table2_truth(nominal))
    ident, valid = simulate_campaign(nominal, soft, 160, seed=3).measurements.split(110, seed=0)
    settings = CalibrationSettings(uncertainty_samples=0)
    result = calibrate(
        nominal, ident, "lm", "poe42", validation=valid, prior=None, settings=settings, compliance=ComplianceSettings()
    )
    return result, soft


def test_sidecar_keeps_the_compliance_and_load_calibrated_restores_it(soft_result, tmp_path):
    """The URDF cannot hold the compliance: the sidecar does, load_calibrated restores it, the report says so."""
    result, _ = soft_result
    report = export_urdf(result, robot_urdf_path("tx60"), tmp_path / "cal.urdf")
    assert report.compliant_joints == ("joint_2", "joint_3") and not report.urdf_exact
    assert "cannot hold the compliance of joint_2, joint_3" in report.summary()
    assert report.urdf_only.max_mm > 0.1  # the URDF alone leaves the deflection out
    data = json.loads(report.sidecar.read_text())
    assert data["format_version"] == 2 and [j["name"] for j in data["compliance"]["joints"]] == ["joint_2", "joint_3"]
    restored = load_calibrated(report.urdf)
    assert restored.compliance is not None
    np.testing.assert_allclose(restored.compliance.weights, result.model.compliance.weights, rtol=1e-15)
    Q = result.model.random_configurations(100, 5)
    gap = np.abs(restored.forward(Q)[:, :3, 3] - result.model.forward(Q)[:, :3, 3]).max()
    assert gap <= report.compliance_reload_m + 1e-12 and gap < 1e-5  # torques on the calibrated URDF's geometry
    rigid = export_urdf(with_compliance(result.model, None), robot_urdf_path("tx60"), tmp_path / "rigid.urdf")
    assert (
        json.loads(rigid.sidecar.read_text())["format_version"] == 1 and load_calibrated(rigid.urdf).compliance is None
    )


def test_compensated_program_includes_the_deflection(soft_result):
    """Compensated joints put the compliant truth on the targets; without the block they miss by the sag."""
    result, soft = soft_result
    Q = soft.random_configurations(20, 9)
    targets = result.nominal.forward(Q)
    comp = compensate(result, Q)
    rigid = compensate(with_compliance(result.model, None), Q)
    np.testing.assert_array_equal(comp.converged, rigid.converged)  # one target at the stretched elbow fails both
    ok = comp.converged
    assert ok.sum() >= 18 and comp.position_error_m[ok].max() < 1e-9
    reached = soft.forward(comp.joints[ok])
    assert np.linalg.norm(reached[:, :3, 3] - targets[ok, :3, 3], axis=1).max() < 0.05e-3
    missed = np.linalg.norm(soft.forward(rigid.joints[ok])[:, :3, 3] - targets[ok, :3, 3], axis=1)
    assert missed.mean() > 0.1e-3
    deflection = result.model.compliance.deflection(comp.joints[ok])
    np.testing.assert_allclose(comp.joints[ok], rigid.joints[ok] - deflection, atol=1e-7)


def test_view_scene_draws_the_deflected_calibrated_robot(soft_result):
    """The view's calibrated tool poses and predictions include the deflection."""
    result, _ = soft_result
    scene = build_scene(result.nominal, result.model, result.identification)
    theta = result.identification.joints[0]
    rigid = with_compliance(result.model, None).forward(result.model.effective_joints(theta))
    np.testing.assert_allclose(scene.tool_poses(theta)["calibrated"], scene.world_from_base @ rigid, atol=1e-12)
    assert np.abs(result.model.effective_joints(theta) - theta).max() > 1e-5


def test_cli_calibrate_with_compliance_writes_and_reloads_it(tmp_path, capsys):
    """`pincal calibrate --compliance` records the block in report.json and the sidecar; the folder reloads it."""
    nominal = cached_poe("tx60")
    soft, _ = _soft(nominal, table2_truth(nominal))
    data = tmp_path / "soft.csv"
    write_measurements(data, simulate_campaign(nominal, soft, 60, seed=2).measurements)
    out = tmp_path / "out"
    argv = ["calibrate", "tx60", "--data", str(data), "--method", "lm", "--out", str(out), "--quiet"]
    assert main([*argv, "--compliance", "joint_2,joint_3"]) == 0
    assert "joint compliance of joint_2, joint_3 (the URDF cannot hold it" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert [j["name"] for j in report["compliance"]["joints"]] == ["joint_2", "joint_3"]
    loaded = load_calibration(out)
    assert loaded.model.compliance is not None
    Q = nominal.random_configurations(5, 1)
    np.testing.assert_allclose(loaded.model.forward(Q), load_calibrated(out / "calibrated.urdf").forward(Q), atol=1e-5)
    assert main([*argv[:-3], "--out", str(tmp_path / "bad"), "--quiet", "--compliance", "joint_9"]) == 2
    assert "compliance joint 'joint_9' is not on the chain" in capsys.readouterr().err
    assert main([*argv[:-3], "--out", str(tmp_path / "bad"), "--quiet", "--payload-kg", "1"]) == 2


def test_predicted_workspace_accuracy_includes_the_compliance_columns(tx60):
    """The workspace prediction of a compliance-only fit equals sigma propagated through central differences."""
    rng = np.random.default_rng(11)
    Q = tx60.random_configurations(40, rng)
    T = tx60.forward(Q)
    mset = MeasurementSet(Q, T[:, :3, 3] + rng.normal(scale=1e-4, size=(40, 3)), T[:, :3, :3])
    problem = CalibrationProblem(Poe42(tx60), mset, compliance=ComplianceBasis(tx60, ComplianceSettings(), Q))
    mask = np.zeros(problem.n_params, dtype=bool)
    mask[problem.compliance_block] = True
    free = FreeParameters(problem, mask)
    unc = parameter_uncertainty(free, free.zero(), n_workspace=50, rng=3)
    r, J = free.jacobian(free.zero())
    cov = float(r @ r) / (J.shape[0] - J.shape[1]) * np.linalg.inv(J.T @ J)
    Qw = np.random.default_rng(3).uniform(Q.min(axis=0), Q.max(axis=0), size=(50, 6))
    B = problem.compliance.columns(Qw)
    h = 1e-7
    Jx = np.stack(
        [(tx60.forward(Qw + h * B[:, :, k])[:, :3, 3] - tx60.forward(Qw - h * B[:, :, k])[:, :3, 3]) / (2 * h)
         for k in range(B.shape[2])],
        axis=2,
    )  # fmt: skip
    expected = np.sqrt(np.einsum("nib,bc,nic->n", Jx, cov, Jx)).mean() * 1e3
    assert unc.predicted_mean_mm == pytest.approx(expected, rel=1e-5)


def test_view_puts_the_calibrated_arm_at_its_deflected_joints(soft_result):
    """The view drives the calibrated robot's meshes (and the nominal ghost's) with the deflected joint angles."""
    result, _ = soft_result
    scene = build_scene(result.nominal, result.model, result.identification)
    server, view = open_view(scene, robot_urdf_path("tx60"))
    try:
        shown = {}
        for name, (_, robot) in view.robots.items():
            robot.display = lambda q, name=name: shown.__setitem__(name, np.array(q))
        theta = result.identification.joints[3]
        view.show_configuration(theta)
        np.testing.assert_allclose(shown["calibrated"], result.model.to_q(result.model.effective_joints(theta)))
        # The nominal ghost differs from the calibrated robot by its magnified kinematic errors only.
        ghost = view.robots["nominal"][0]
        assert ghost.compliance is result.model.compliance
        np.testing.assert_allclose(shown["nominal"], ghost.to_q(result.model.effective_joints(theta)))
    finally:
        server.close()
