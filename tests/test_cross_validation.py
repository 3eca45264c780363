"""Cross-validation from each candidate's own fit agrees with refitting every fold (SIMULATED stress cases)."""

from __future__ import annotations

import numpy as np
import pytest

from pincal.identification.campaigns import STRESS_CASES, make_campaign, validation_rms_mm
from pincal.identification.candidates import solve_normal, solve_normal_batched
from pincal.identification.cross_validation import folds_of_groups, item_groups
from pincal.identification.identifiability import FreeParameters
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.pipeline import calibrate
from pincal.identification.preparation import prepare_problem
from pincal.identification.prior import PriorParameters
from pincal.identification.selection import choose, choose_model
from pincal.identification.settings import CalibrationRequest

TIAGO = len(STRESS_CASES) - 1  # the TIAGo-like motion-capture case (issue 18)


def exact_cost_per_row(fit, held_out):
    """Held-out weighted cost per item of full refits: each fold fitted from the start by LM, its rows predicted."""
    problem, start = fit.problem, fit.free.base
    rows_of = problem.kind.layout.item_rows
    total, n_items = 0.0, 0
    for test in held_out:
        train_rows = np.zeros(len(problem.measurements), dtype=bool)
        train_rows[np.unique(rows_of[~test])] = True
        train = problem.with_measurements(problem.measurements.subset(train_rows))
        if isinstance(fit.free, PriorParameters):
            free = PriorParameters(train, fit.free.free, start, fit.free.prior, fit.free.sigma)
        else:
            free = FreeParameters(train, fit.free.free, start)
        q = levenberg_marquardt(free.jacobian, free.residuals, free.zero(), LmSettings(max_iterations=300)).x
        heldout = problem.held_out(problem.measurements.subset(~train_rows))
        r = heldout.target.weighted(heldout.parameters(free.expand(q)))
        total, n_items = total + float(r @ r), n_items + heldout.target.n_items
    return total / n_items


@pytest.mark.parametrize("index", [TIAGO, 0, 4, 9])
def test_every_candidates_score_agrees_with_refitting_each_fold(index):
    """Every candidate (plain, priors, nominal, compliance): the CV cost within 5 % of exact refits; same choice."""
    c = make_campaign(STRESS_CASES[index], seed=0)
    request = CalibrationRequest.of(frame=c.case.frame)
    prepared = prepare_problem(c.nominal, c.identification, None, request)
    choice = choose_model(prepared, request)
    groups = item_groups(prepared.problem)
    held_out = folds_of_groups(groups, choice.selection.n_folds, request.seed)
    exact = {}
    for score in choice.selection.scores:
        exact[score.candidate] = exact_cost_per_row(choice.fits[score.candidate], held_out)
        assert score.cost_per_row == pytest.approx(exact[score.candidate], rel=0.05), score.candidate.name
    # The same choice from the exact costs.
    rigid = [s for s in choice.selection.scores if not s.candidate.compliance]
    assert choose(rigid).candidate == choose([_with_cost(s, exact[s.candidate]) for s in rigid]).candidate


def _with_cost(score, cost):
    """The score with its held-out cost scaled to ``cost`` (per-configuration costs scaled alike)."""
    import dataclasses

    scale = cost / score.cost_per_row
    return dataclasses.replace(score, cost_per_row=cost, configuration_costs=score.configuration_costs * scale)


def test_tiago_like_campaign_chooses_a_fit_that_beats_nominal():
    """The sparse TIAGo-like mocap campaign: a fitted model is chosen, far better than nominal on validation."""
    c = make_campaign(STRESS_CASES[TIAGO], seed=0)
    r = calibrate(c.nominal, c.identification, method="lm", frame="tracker")
    assert not r.selection.chosen.nominal
    assert validation_rms_mm(r, c.validation) < 0.5 * validation_rms_mm(r, c.validation, nominal=True)


def test_batched_normal_solves_equal_one_at_a_time():
    """solve_normal_batched gives solve_normal's answer per system, a singular system among them included."""
    rng = np.random.default_rng(3)
    J = rng.normal(size=(4, 30, 6))
    H = np.einsum("kri,krj->kij", J, J)
    b = rng.normal(size=(4, 6))
    one_by_one = np.array([solve_normal(Hk, bk) for Hk, bk in zip(H, b, strict=True)])
    np.testing.assert_allclose(solve_normal_batched(H, b), one_by_one, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", H, one_by_one), b, atol=1e-10)
    H[2, :, 0] = H[2, 0, :] = 0.0  # rank deficient: Cholesky fails, least squares for every system
    one_by_one = np.array([solve_normal(Hk, bk) for Hk, bk in zip(H, b, strict=True)])
    np.testing.assert_allclose(solve_normal_batched(H, b), one_by_one, rtol=1e-10, atol=1e-12)
