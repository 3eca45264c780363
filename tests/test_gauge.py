"""Gauges said out loud: the base frame and the scale found numerically, fixed, reported and warned about."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from pincal import calibrate
from pincal.identification.gauge import DIRECTIONS, find_gauge, pinned_parameters, similarity_fit
from pincal.identification.identifiability import observable_parameters
from pincal.identification.kinds import BaseFrame, TouchProbe, TrackerFrame
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics import lie
from pincal.kinematics.error_model import Poe42
from pincal.measurements import MeasurementSet
from pincal.measurements.contact_simulation import simulate_contacts
from pincal.measurements.simulation import TX60_CAMPAIGN_BOX, perturb_joint_placements

BASE = DIRECTIONS[:6]


@functools.cache
def campaign(tx60, layouts: tuple[str, ...], n_rows: int = 90):
    """SIMULATED rows of a TX60 with moved joint placements (noise 0.01 mm)."""
    from pincal import PoeModel

    truth = PoeModel.from_pinocchio(perturb_joint_placements(tx60.model, 3), tx60.tool_frame, tx60.base_frame)
    return simulate_contacts(tx60, truth, layouts, n_rows, 3, 1e-5, workspace=TX60_CAMPAIGN_BOX)


def start_problem(tx60, mset):
    """The probe problem at its start."""
    return CalibrationProblem(Poe42(tx60), TouchProbe(mset).started(tx60))


def test_pivots_leave_base_and_scale_unobservable_a_sphere_fixes_the_scale(tx60):
    """Numerically: pivots hide all 7 directions; a sphere's radius shows the scale; readings show everything."""
    pivots = start_problem(tx60, campaign(tx60, ("point",)).measurements)
    gauge = find_gauge(pivots, pivots.zero())
    assert gauge.unobservable == DIRECTIONS and gauge.scale_free and gauge.base_free == BASE
    assert max(gauge.misses.values()) < 1e-7
    sphere = start_problem(tx60, campaign(tx60, ("sphere",)).measurements)
    gauge = find_gauge(sphere, sphere.zero())
    assert gauge.unobservable == BASE and gauge.misses["scale"] > 1e-2
    Q = tx60.random_configurations(30, 0)
    T = tx60.forward(Q)
    mset = MeasurementSet(Q, T[:, :3, 3], T[:, :3, :3])
    assert find_gauge(CalibrationProblem(Poe42(tx60), BaseFrame(mset)), np.zeros(42)).unobservable == ()
    tracker = CalibrationProblem(Poe42(tx60), TrackerFrame(mset, tracker=np.eye(4)))
    assert find_gauge(tracker, tracker.zero()).unobservable == BASE


def test_scan_fixes_one_parameter_per_gauge(tx60):
    """The scan holds the pivots' base rotations and scale (pinned) on top of what its QR fixes, 13 in all."""
    problem = start_problem(tx60, campaign(tx60, ("point",)).measurements)
    _, J = problem.jacobian(problem.zero())
    pinned = pinned_parameters(problem, problem.zero(), J, 1e-7)
    assert len(pinned) == 4  # three base rotations (their J g is the residual turned) and the scale
    free = observable_parameters(problem, problem.zero(), jacobian=J)
    assert np.count_nonzero(~free) == 6 + 6 + 1  # tool frame (one tool point), base frame, scale
    assert not free[pinned].any()


def test_pivot_only_calibration_warns_about_the_scale_and_does_not_collapse(tx60):
    """A pivot set: the scale-unobservable warning names a ball-bar length; the fit stays near the noise."""
    result = calibrate(tx60, campaign(tx60, ("point",)).measurements, "lm", "poe42", frame="probe", prior=None,
                       compliance=None)  # fmt: skip
    codes = [w.code for w in result.warnings]
    assert "scale-unobservable" in codes and "large-errors" not in codes
    warning = next(w for w in result.warnings if w.code == "scale-unobservable")
    assert "ball-bar length" in warning.fix and "sphere" in warning.fix
    assert 0.005 < result.identification_after.rms_mm < 0.03  # the noise is 0.01 mm per axis: no collapse
    # the predicted accuracy is stated after aligning the base frame and scale the data cannot fix
    assert result.uncertainty.predicted_mean_mm < 0.05
    report = result.report()
    assert report["gauge"]["unobservable"] == list(DIRECTIONS) and "scale" in report["gauge"]["fixed_by"]
    assert "nor the scale" in result.table() and "base frame (translation x, y, z, rotation x, y, z)" in result.table()
    assert {f["kind"] for f in report["features"].values()} == {"point"}
    assert not {"scale-mismatch", "other-frame"} & set(codes)


def test_sphere_calibration_has_no_scale_warning(tx60):
    """A sphere set fixes the scale: no scale warning, the base frame still said to be unobservable."""
    result = calibrate(tx60, campaign(tx60, ("sphere",)).measurements, "lm", "poe42", frame="probe", prior=None,
                       compliance=None)  # fmt: skip
    assert "scale-unobservable" not in [w.code for w in result.warnings]
    assert result.gauge.unobservable == BASE and result.gauge.scale == 1.0
    assert result.report()["gauge"]["fixed_by"] == {
        "base_frame": "the base frame nearest the nominal one (a rigid fit of the joint axes)"
    }


def test_similarity_fit_recovers_scale_and_pose():
    """Umeyama's fit returns the scale and transform that made the points."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(20, 3))
    X = lie.exp6(rng.normal(size=6))
    s, Y = similarity_fit(A, lie.act(X, 1.3 * A))
    assert s == pytest.approx(1.3, rel=1e-12)
    np.testing.assert_allclose(Y, X, atol=1e-12)


def test_distances_are_judged_by_their_own_tail(tx60):
    """Gaussian plane and pair residuals raise no heavy-tails; a 1 mm gross error in a pair is found and rejected."""
    import dataclasses

    from pincal.identification.plausibility import tail_factor

    assert tail_factor(3) == 5.0 and tail_factor(6) == 5.0 and 10.5 < tail_factor(1) < 10.7
    mset = campaign(tx60, ("plane", "pair"), 200).measurements
    fixed = {"prior": None, "compliance": None}
    clean = calibrate(tx60, mset, "lm", "revolute", frame="probe", **fixed)
    assert "heavy-tails" not in [w.code for w in clean.warnings]
    joints = mset.joints.copy()
    pair_row = int(np.flatnonzero(np.asarray(mset.targets) == mset.target_labels.index("bar1"))[0])
    joints[pair_row, 1] += 0.004  # joint 2 by 4 mrad: the tool point moves a few mm
    bad = dataclasses.replace(mset, joints=joints)
    warned = calibrate(tx60, bad, "lm", "revolute", frame="probe", **fixed)
    heavy = next(w for w in warned.warnings if w.code == "heavy-tails")
    assert f"line {int(mset.rows[pair_row])} " in heavy.evidence and "10.6" in heavy.message
    rejected = [
        r.index for r in calibrate(tx60, bad, "lm", "revolute", frame="probe", outliers="reject", **fixed).rejected
    ]
    pair = np.flatnonzero(np.asarray(mset.targets) == mset.targets[pair_row])
    assert set(pair) <= set(rejected) and len(rejected) == len(set(rejected))  # both rows, each once
