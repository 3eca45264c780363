"""calibrate() as a pipeline: each step on its own, and what the default refuses or says (SIMULATED data)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import cached_poe

from pincal import lie
from pincal.exceptions import InputError
from pincal.identification import calibrate
from pincal.identification.build import build_result
from pincal.identification.campaigns import STRESS_CASES, make_campaign
from pincal.identification.kinds import BaseFrame, TrackerFrame
from pincal.identification.preparation import prepare_problem
from pincal.identification.prior import Prior
from pincal.identification.selection import choose_model
from pincal.identification.settings import CalibrationRequest, CalibrationSettings
from pincal.identification.stages import fit_in_stages
from pincal.measurements import MeasurementSet
from pincal.measurements.datasets import load_default
from pincal.measurements.simulation import simulate_campaign, table2_truth


@pytest.fixture(scope="module")
def embedded():
    """The embedded SIMULATED campaign, split 110 / 50."""
    poe, data = load_default()
    return (poe, *data.split(110, seed=0))


def _in_tracker(mset: MeasurementSet) -> tuple[MeasurementSet, np.ndarray]:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = lie.exp3([0.2, -0.1, 1.3]), [1.5, -0.4, 0.2]
    return MeasurementSet(mset.joints, lie.act(X, mset.positions), X[:3, :3] @ mset.rotations, source=mset.source), X


def test_prepare_problem_registers_the_tracker_and_fits_the_nominal_frame(embedded):
    """Step 1: tracker-frame rows get a closed-form registration, then the nominal model's best frame."""
    poe, ident, _ = embedded
    rows, X = _in_tracker(ident)
    prepared = prepare_problem(poe, rows, None, CalibrationRequest.of(frame="tracker"))
    kind = prepared.problem.kind
    assert isinstance(kind, TrackerFrame)
    np.testing.assert_allclose(kind.tracker0, X, atol=5e-3)  # the Kabsch start, within the nominal's errors
    assert prepared.problem.cost(prepared.start) < prepared.problem.cost(prepared.problem.zero())  # refined by LM
    assert np.all(prepared.start[prepared.problem.kinematic_block] == 0)
    # the base frame cannot be told from tracker data: the scan fixes six kinematic parameters
    assert np.count_nonzero(~prepared.observable[prepared.problem.kinematic_block]) == 6


def test_choose_model_scores_a_fixed_choice_beside_the_nominal_model(embedded):
    """Step 2: with the error model and prior fixed, that candidate is chosen; the nominal model is only scored."""
    poe, ident, _ = embedded
    request = CalibrationRequest.of(error_model="revolute", prior=None, compliance=None)
    choice = choose_model(prepare_problem(poe, ident, None, request), request)
    names = [s.candidate.name for s in choice.selection.scores]
    assert names == ["revolute", "nominal"]
    assert choice.candidate.name == "revolute" and choice.fit.lm is not None
    assert choice.selection.score("nominal").cost_per_row > choice.selection.score("revolute").cost_per_row


def test_fit_in_stages_runs_the_method_it_is_asked_for(embedded):
    """Step 3: "lm" is one stage (the choice's fit); "igwo+lm" records the probe, the pack and LM."""
    poe, ident, valid = embedded
    for method, stages in (("lm", ["lm"]), ("igwo+lm", ["lm-probe", "igwo", "lm"])):
        request = CalibrationRequest.of(method=method, error_model="poe42", prior=None, compliance=None)
        prepared = prepare_problem(poe, ident, valid, request)
        choice = choose_model(prepared, request)
        staged = fit_in_stages(choice, request, choice.problem.problem.held_out(valid))
        assert [s.name for s in staged.stages] == stages
        assert staged.chosen in stages
        assert staged.stages[0].validation is not None
        np.testing.assert_allclose(staged.q, choice.fit.q)  # the pack kept the probe on these clean data


def test_build_result_reports_the_stages_and_the_numbers(embedded):
    """Steps 4-5: the result carries the stages, before/after errors on both sets and no warning on clean data."""
    poe, ident, valid = embedded
    request = CalibrationRequest.of(method="lm")
    prepared = prepare_problem(poe, ident, valid, request)
    choice = choose_model(prepared, request)
    held_out = choice.problem.problem.held_out(valid)
    result = build_result(prepared, choice, fit_in_stages(choice, request, held_out), request, held_out, 0.1)
    assert result.validation_after.acpe_mm < 0.05 * result.validation_before.acpe_mm
    assert result.uncertainty is not None and result.warnings == ()
    assert result.selection is choice.selection and result.total_time_s == 0.1


@pytest.mark.parametrize("n_poses", [1, 3])
def test_one_or_three_poses_are_refused_under_every_prior(n_poses):
    """1 or 3 full poses (6 or 18 residuals, 30+ parameters): refused with the default and with a fixed prior."""
    tx60 = cached_poe("tx60")
    c = simulate_campaign(tx60, table2_truth(tx60), n_poses, seed=1)
    for prior in ("auto", Prior(1e-3, 1e-3)):
        with pytest.raises(InputError, match="distinct configuration"):
            calibrate(tx60, c.measurements, method="lm", prior=prior)


def test_a_kept_nominal_model_gets_no_spurious_warning_and_no_predicted_accuracy():
    """Kept nominal: kept-nominal said, worse-than-nominal not (equal within rounding), no predicted accuracy."""
    c = make_campaign(STRESS_CASES[9], seed=0)
    r = calibrate(c.nominal, c.identification, method="lm", frame=c.case.frame, validation=c.validation)
    assert r.selection.chosen.nominal
    codes = [w.code for w in r.warnings]
    assert "kept-nominal" in codes and "worse-than-nominal" not in codes and "predicted-accuracy" not in codes
    assert r.uncertainty is None
    report = json.loads(json.dumps(r.report()))
    assert report["uncertainty"]["kept_nominal"] is True
    assert report["uncertainty"]["cross_validated_rms_mm"] == pytest.approx(r.selection.chosen_score.rms_mm)


def test_validation_rows_that_are_identification_rows_are_flagged(embedded):
    """--validation equal to --data: a warning says the validation measures the fit, not the prediction."""
    poe, ident, _ = embedded
    r = calibrate(poe, ident, method="lm", validation=ident)
    flagged = [w for w in r.warnings if w.code == "validation-is-identification"]
    assert len(flagged) == 1 and f"{len(ident)} of {len(ident)}" in flagged[0].evidence
    assert not any(w.code == "validation-is-identification" for w in calibrate(poe, ident, method="lm").warnings)


def test_a_prior_is_never_scaled_below_the_floor(embedded):
    """The prior's sigma is floored (1 um by default, 1 with the measurements' sigmas): a near-exact fit holds."""
    poe, ident, _ = embedded
    request = CalibrationRequest.of(method="lm", error_model="poe42", prior=Prior(1e-3, 1e-3), compliance=None)
    choice = choose_model(prepare_problem(poe, ident, None, request), request)
    assert choice.fit.sigma >= request.settings.residual_sigma_floor
    high = CalibrationSettings(sigma_floor=10.0)
    request = CalibrationRequest.of(
        method="lm", error_model="poe42", prior=Prior(1e-3, 1e-3), compliance=None, settings=high
    )
    choice = choose_model(prepare_problem(poe, ident, None, request), request)
    assert choice.fit.sigma == 10.0


def test_the_kinds_registry_builds_each_frame(embedded):
    """make_kind: base and tracker frames; an option a kind does not take is refused in one line."""
    from pincal.identification.kinds import make_kind

    _, ident, _ = embedded
    assert isinstance(make_kind("base", ident, tool_points=None, estimate_points=False), BaseFrame)
    assert isinstance(make_kind("tracker", ident), TrackerFrame)
    with pytest.raises(InputError, match="unknown frame 'moon'"):
        make_kind("moon", ident)
    with pytest.raises(InputError, match="takes no sensor_pose"):
        make_kind("base", ident, sensor_pose=np.eye(4))
