"""The default that generalises: prior, cross-validated choice, warnings, on SIMULATED stress cases."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.optimize
from conftest import cached_poe

from pincal import lie
from pincal.cli import main
from pincal.identification import calibrate
from pincal.identification.campaigns import STRESS_CASES, fixed_choice_errors, make_campaign, validation_rms_mm
from pincal.identification.checks import predicted_accuracy, tradeoff
from pincal.identification.cross_validation import folds_of_groups, item_groups
from pincal.identification.identifiability import FreeParameters, observable_parameters
from pincal.identification.kinds import BaseFrame
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.metrics import ErrorStats
from pincal.identification.prior import Prior, PriorParameters
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.tracker import initial_registration
from pincal.kinematics.error_model import Poe42
from pincal.measurements import MeasurementSet
from pincal.measurements.measurement_files import write_measurements
from pincal.measurements.simulation import simulate_campaign, table2_truth

REFLECTORS = np.array([[0.05, 0.0, 0.03], [-0.03, 0.04, 0.02], [0.0, -0.05, 0.06]])


# Sparse 1-reflector TX60, a sparse Panda, another day, 1 mm noise over small errors in part of
# the workspace (where plain poe42 is several times worse than the nominal model), compliance.
@pytest.mark.parametrize("index", [0, 3, 6, 9, 10])
def test_default_is_never_worse_than_the_registered_nominal_and_near_the_best_choice(index):
    """On SIMULATED stress cases the default's validation error <= nominal's, and <= 1.1x the best fixed choice."""
    c = make_campaign(STRESS_CASES[index], seed=0)
    default = calibrate(c.nominal, c.identification, method="lm", frame=c.case.frame)
    nominal = validation_rms_mm(default, c.validation, c.case.other_day, nominal=True)
    auto = validation_rms_mm(default, c.validation, c.case.other_day)
    fixed = fixed_choice_errors(c)
    assert auto <= nominal * (1 + 1e-9)
    assert auto <= 1.10 * min(fixed.values())
    if index == 9:  # the overfitting case: the paper's plain poe42 is far worse than the nominal model
        assert fixed["poe42"] > 2 * nominal
        assert default.selection.chosen.nominal and any(w.code == "kept-nominal" for w in default.warnings)


def test_plain_poe42_on_sparse_data_warns_that_it_is_worse_than_nominal():
    """Forcing plain poe42 where it overfits: report.json and the table warn (worse on validation and held out)."""
    c = make_campaign(STRESS_CASES[9], seed=0)
    r = calibrate(
        c.nominal,
        c.identification,
        method="lm",
        frame="tracker",
        error_model="poe42",
        prior=None,
        validation=c.validation,
    )
    codes = [w.code for w in r.warnings]
    assert codes.count("worse-than-nominal") == 2  # validation rows and cross-validation
    report = json.loads(json.dumps(r.report()))
    assert {w["code"] for w in report["warnings"]} >= {"worse-than-nominal"}
    assert all(w["evidence"] and w["fix"] for w in report["warnings"])
    assert "WARNING (worse-than-nominal)" in r.table()


def test_paper_experiment_keeps_its_figures(tx60):
    """The embedded SIMULATED campaign: the default stays at 1.02x the noise floor and picks poe42."""
    from pincal.identification.metrics import evaluate
    from pincal.measurements.datasets import load_default

    nominal, data = load_default()
    ident, valid = data.split(110, seed=0)
    r = calibrate(nominal, ident, validation=valid)
    floor = evaluate(table2_truth(nominal), valid)
    assert r.error_model.name == "poe42"
    assert r.validation_after.acpe_mm <= 1.03 * floor.acpe_mm
    assert r.validation_after.acae_deg <= 1.05 * floor.acae_deg
    assert r.selection is not None and r.report()["cross_validation"]["chosen"] == r.selection.chosen.name
    assert r.warnings == ()


# ---------------------------------------------------------------------- the prior
def test_prior_rows_and_jacobian_match_finite_differences(tx60):
    """PriorParameters: residuals = data rows + sigma q_k / s_k rows, Jacobian equal to central differences."""
    c = simulate_campaign(tx60, table2_truth(tx60), 20, seed=3, orientation=False, tool_points=REFLECTORS)
    problem = CalibrationProblem(Poe42(tx60), BaseFrame(c.measurements, REFLECTORS, estimate_points=True))
    mask = np.ones(problem.n_params, dtype=bool)
    prior = Prior(angle_rad=2e-3, length_m=1e-3)
    free = PriorParameters(problem, mask, None, prior, sigma=0.5)
    q = np.random.default_rng(0).normal(scale=1e-4, size=free.n_params)
    r, J = free.jacobian(q)
    n_data = problem.n_residuals
    np.testing.assert_allclose(r[:n_data], problem.residuals(q))
    units = np.array(problem.param_units)[: problem.n_kinematic]
    np.testing.assert_allclose(r[n_data:], 0.5 * q[: problem.n_kinematic] / np.where(units == "rad", 2e-3, 1e-3))
    h = 1e-7
    fd = np.stack([(free.residuals(q + h * e) - free.residuals(q - h * e)) / (2 * h) for e in np.eye(len(q))], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-5 * np.abs(J).max())
    assert np.isclose(free.cost(q), r @ r)


def test_a_prior_holds_unseen_directions_at_nominal_and_leaves_seen_ones(tx60):
    """With a prior, rich data give the plain fit (to 1 %); a parameter the data barely see stays near zero."""
    c = simulate_campaign(tx60, table2_truth(tx60), 60, seed=1)
    problem = CalibrationProblem(Poe42(tx60), c.measurements)
    mask = observable_parameters(problem)
    plain = FreeParameters(problem, mask)
    q_plain = levenberg_marquardt(plain.jacobian, plain.residuals, plain.zero(), LmSettings()).x
    held = PriorParameters(problem, mask, None, Prior(10e-3, 10e-3), sigma=0.01)
    q_map = levenberg_marquardt(held.jacobian, held.residuals, held.zero(), LmSettings()).x
    assert np.linalg.norm(q_map - q_plain) <= 0.01 * np.linalg.norm(q_plain)
    tight = PriorParameters(problem, mask, None, Prior(1e-7, 1e-7), sigma=0.01)
    q_tight = levenberg_marquardt(tight.jacobian, tight.residuals, tight.zero(), LmSettings()).x
    assert np.abs(q_tight).max() < 1e-5


# ---------------------------------------------------------------------- cross-validation
def test_folds_never_split_a_configuration():
    """Every configuration (all its reflector rows) is held out in exactly one fold; fold sizes differ by <= 1."""
    c = simulate_campaign(cached_poe("tx60"), cached_poe("tx60"), 23, seed=0, orientation=False, tool_points=REFLECTORS)
    groups = item_groups(CalibrationProblem(Poe42(cached_poe("tx60")), c.measurements))
    folds = folds_of_groups(groups, 5, seed=2)
    ids = c.measurements.configuration_ids
    assert np.all(np.sum(folds, axis=0) == 1)
    sizes = [len(set(ids[f])) for f in folds]
    assert max(sizes) - min(sizes) <= 1
    for f in folds:
        assert not set(ids[f]) & set(ids[~f])


# ---------------------------------------------------------------------- items 1-4 of the issue
def _tracker_file(tmp_path, labels):
    """A SIMULATED TX60 campaign, position only, 3 reflectors labelled as given, in a tracker frame."""
    tx60 = cached_poe("tx60")
    c = simulate_campaign(tx60, table2_truth(tx60), 40, seed=11, orientation=False, tool_points=REFLECTORS)
    m = c.measurements
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = lie.exp3([0.1, 0.2, 2.0]), [2.0, -1.0, 0.4]
    named = np.array(labels)[m.targets]
    mset = MeasurementSet(m.joints, lie.act(X, m.positions), targets=named, source=m.source)
    path = tmp_path / "tracker.csv"
    write_measurements(path, mset, joint_unit="deg", length_unit="mm", orientation=None, comment="simulated: test")
    return path, c


@pytest.mark.parametrize("labels", [["1", "2", "3"], ["SMR1", "SMR2", "SMR10"]])
def test_cli_tracker_frame_with_reflectors_labelled_as_trackers_do(tmp_path, labels):
    """`pincal calibrate --frame tracker` on reflectors 1..3 (or SMR names) runs to the end; labels kept."""
    path, _ = _tracker_file(tmp_path, labels)
    out = tmp_path / "result"
    assert main(["calibrate", "tx60", "--data", str(path), "--frame", "tracker", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["target_labels"] == labels
    assert len(report["target_points_m"]) == 3
    assert f"target_{labels[1]}.dx [m]" in report["uncertainty"]["parameter_std"]


def test_reflector_points_start_from_least_squares_not_the_flange(tx60):
    """Base frame, 3 reflectors, no tool_points: joint 6's rotation stays free and validation reaches the floor."""
    c = simulate_campaign(tx60, table2_truth(tx60), 80, seed=4, orientation=False, tool_points=REFLECTORS)
    ident, valid = c.measurements.split(60, seed=0)
    r = calibrate(tx60, ident, method="lm", error_model="poe42", prior=None, validation=valid)
    assert not [n for n in r.fixed_parameters if n.startswith("joint_6.dw")]
    floor = np.linalg.norm(valid.positions - lie.act(c.truth.forward(valid.joints), REFLECTORS[valid.targets]), axis=1)
    assert r.validation_after.acpe_mm <= 1.2 * floor.mean() * 1e3


def test_before_is_the_nominal_kinematics_with_frame_and_points_fitted(tmp_path):
    """Tracker frame, estimated points: "before" equals a scipy fit of frame + points with nominal kinematics."""
    tx60 = cached_poe("tx60")
    path, _ = _tracker_file(tmp_path, ["1", "2", "3"])
    from pincal.measurements.measurement_files import read_measurements

    mset = read_measurements(path, tx60)
    r = calibrate(tx60, mset, method="lm", frame="tracker")
    index = mset.target_index(mset.target_labels)
    T = tx60.forward(mset.joints)
    X0, p0 = initial_registration(tx60, mset)

    def residuals(x):
        X = X0 @ lie.exp6(x[:6])
        return (mset.positions - lie.act(X, lie.act(T, x[6:].reshape(3, 3)[index]))).ravel()

    fit = scipy.optimize.least_squares(residuals, np.concatenate([np.zeros(6), p0.ravel()]), method="lm")
    independent = np.linalg.norm(fit.fun.reshape(-1, 3), axis=1).mean() * 1e3
    assert r.identification_before.acpe_mm == pytest.approx(independent, rel=1e-6)
    first_guess = np.linalg.norm(residuals(np.zeros(15)).reshape(-1, 3), axis=1).mean() * 1e3
    assert r.identification_before.acpe_mm < first_guess


def test_joint_values_just_beyond_the_limits_reach_the_report(tmp_path):
    """A row 1 % of the range beyond a limit is accepted; the warning is in report.json; far beyond is an error."""
    tx60 = cached_poe("tx60")
    c = simulate_campaign(tx60, table2_truth(tx60), 30, seed=2)
    joints = c.measurements.joints.copy()
    joints[3, 0] = tx60.upper[0] + 0.01 * (tx60.upper[0] - tx60.lower[0])
    T = c.truth.forward(joints)  # the robot really stood there
    mset = MeasurementSet(joints, T[:, :3, 3], T[:, :3, :3], source="simulated: test")
    path = tmp_path / "d.csv"
    write_measurements(path, mset, comment="simulated: test")
    out = tmp_path / "r"
    assert main(["calibrate", "tx60", "--data", str(path), "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert [w["code"] for w in report["warnings"]].count("joints-beyond-limits") == 1
    joints[3, 0] = tx60.upper[0] + 0.1 * (tx60.upper[0] - tx60.lower[0])
    write_measurements(path, MeasurementSet(joints, mset.positions, mset.rotations), comment="simulated: test")
    assert main(["calibrate", "tx60", "--data", str(path), "--out", str(tmp_path / "r2"), "--quiet"]) == 2
    args = ["calibrate", "tx60", "--data", str(path), "--out", str(tmp_path / "r3"), "--quiet", "--no-limit-check"]
    assert main(args) == 0


# ---------------------------------------------------------------------- the other warnings
def test_urdf_alone_losing_the_improvement_is_reported(tx60):
    """A truth of joint gains and pitches only: the URDF alone keeps < half of the gain; revolute does not warn."""
    twists = tx60.twists * 1.005  # 0.5 % gain error on every joint
    twists[:, :3] += 0.002 * twists[:, 3:]  # and a pitch of 2 mm/rad
    c = simulate_campaign(tx60, tx60.replace_kinematics(twists, tx60.tool), 80, seed=0)
    r = calibrate(tx60, c.measurements, method="lm", error_model="poe42", prior=None)
    assert "urdf-loses-improvement" in [w.code for w in r.warnings]
    r = calibrate(tx60, c.measurements, method="lm", error_model="revolute", prior=None)
    assert "urdf-loses-improvement" not in [w.code for w in r.warnings]


def test_tradeoff_and_predicted_accuracy_checks():
    """Position worse while attitude better is flagged; so is a predicted accuracy above the residual."""
    before = ErrorStats(10, 1.0, 2.0, 1.1, 0.1, 0.2, 0.11)
    assert tradeoff(before, ErrorStats(10, 1.2, 2.0, 1.3, 0.05, 0.1, 0.06), "validation rows") is not None
    assert tradeoff(before, ErrorStats(10, 0.5, 1.0, 0.6, 0.05, 0.1, 0.06), "validation rows") is None

    class U:
        predicted_mean_mm = 0.5

    residual = ErrorStats(10, 0.1, 0.3, 0.12)
    assert predicted_accuracy(U(), residual, ErrorStats(10, 1.0, 2.0, 1.1)) is not None
    U.predicted_mean_mm = 0.05
    assert predicted_accuracy(U(), residual, ErrorStats(10, 1.0, 2.0, 1.1)) is None
