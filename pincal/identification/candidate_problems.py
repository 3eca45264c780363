"""The problems of the model choice's candidates: an error model, rigid or compliant, on some rows, and its start.

:func:`candidate_problem` builds a candidate's problem with the Jacobian and the
identifiability scan where its fits start; :func:`warm_start` starts the next error model at
the best fit already made (its nearest URDF); :func:`compliance_trials` tries the compliance
block on rigid picks; :func:`on_every_row` refits a candidate chosen on a sample of the
configurations on every row (:mod:`pincal.identification.selection` runs them).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pincal.exceptions import InputError
from pincal.identification.candidates import Candidate, CandidateFit, CandidateProblem, fit_candidates
from pincal.identification.cross_validation import CandidateScore, cross_validate
from pincal.identification.preparation import PreparedProblem, registered_nominal
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.settings import CalibrationRequest
from pincal.kinematics.lie import Array
from pincal.kinematics.nearest_urdf import nearest_urdf_model
from pincal.measurements.sets import MeasurementSet


def candidate_problem(
    prepared: PreparedProblem,
    request: CalibrationRequest,
    error_model: str,
    compliance: bool,
    rows: MeasurementSet,
    at: Array | None = None,
) -> CandidateProblem:
    """The problem of an error model, rigid or with the prepared compliance block, on ``rows``: start and scan.

    Args:
        prepared: the prepared problem.
        request: the checked arguments.
        error_model: the error model's name.
        compliance: with the prepared compliance block.
        rows: the rows.
        at: a whole parameter vector (of the rigid problem; the compliance block is appended at
            zero) to take the Jacobian and the scan at instead of the start: the block is tried
            on a fit already made, where one Jacobian serves the scan and the fit's first step.
    """
    base = prepared.problem
    problem = base.with_chain(
        prepared.error_model(error_model), prepared.basis if compliance else None
    ).with_measurements(rows)
    start = problem.zero()
    start[problem.nuisance_block] = prepared.start[base.nuisance_block]
    if rows is not prepared.identification:
        start = registered_nominal(problem, request.settings.lm, start)
    if (
        problem.n_params == base.n_params
        and rows is prepared.identification
        and not compliance
        and (problem.error_model.name == base.error_model.name)
    ):
        return CandidateProblem(problem, start, prepared.observable, prepared.jacobian, None, prepared.residuals)
    point = start
    if at is not None:
        point = start.copy()
        point[: min(len(at), problem.n_params)] = at[: problem.n_params]
    if at is None and rows is prepared.identification and not compliance and base.error_model.name == "poe42":
        # At the nominal model every error model's Jacobian is poe42's times d(twists)/d(parameters).
        r, J = prepared.residuals, mapped_jacobian(prepared.jacobian, base, problem)
        return CandidateProblem(problem, start, prepared.free_mask(problem, request, start, J), J, None, r)
    r, J = problem.jacobian(point)
    return CandidateProblem(
        problem, start, prepared.free_mask(problem, request, point, J), J, None if at is None else point, r
    )


def mapped_jacobian(J_poe42: Array, poe42: CalibrationProblem, problem: CalibrationProblem) -> Array:
    """The Jacobian of ``problem`` at the nominal model from that of the same problem under poe42 (chain rule)."""
    em = problem.error_model
    M = np.zeros((poe42.n_kinematic, em.n_params))
    for k, D in enumerate(em.twist_jacobians(em.zero())):
        M[6 * k : 6 * k + 6, em.blocks[k]] = D
    M[-6:, em.blocks[-1]] = np.eye(6)  # the same tool block (right perturbation)
    J = np.empty((len(J_poe42), problem.n_params))
    J[:, problem.kinematic_block] = J_poe42[:, poe42.kinematic_block] @ M
    J[:, problem.n_kinematic :] = J_poe42[:, poe42.n_kinematic :]
    return J


def warm_start(fits: Sequence[CandidateFit], problem: CalibrationProblem) -> Array | None:
    """Another error model's best fit of the same rows as a start of ``problem`` (its nearest URDF for a revolute one).

    The next error model's fits then start near their solution instead of at the nominal model:
    one Gauss-Newton step from there usually replaces a Levenberg-Marquardt run (each fit still
    starts from the known point of lowest cost, the nominal model included). The best fit under
    a prior is taken (a plain fit may have run off), else the best one. None without a fitted
    candidate, or when ``problem``'s error model cannot hold the fit's nearest URDF.
    """
    fitted = [f for f in fits if not f.candidate.nominal and same_rows(f.problem, problem)]
    held = [f for f in fitted if f.candidate.prior is not None]  # a plain fit may have run off
    if not fitted:
        return None
    best = min(held or fitted, key=lambda f: float(f.residuals @ f.residuals))
    p = best.parameters
    model, _ = nearest_urdf_model(best.problem.poe(p))
    try:
        kinematic = problem.error_model.parameters_of(model)
    except InputError:  # a pitch or gain the error model cannot hold
        return None
    out = problem.zero()
    out[problem.kinematic_block] = kinematic
    out[problem.nuisance_block] = best.problem.nuisance(p)
    return out


def same_rows(a: CalibrationProblem, b: CalibrationProblem) -> bool:
    """The two problems read the same rows through the same kind (their nuisance parameters correspond)."""
    same_kind = type(a.kind) is type(b.kind) and a.kind.measurements is b.kind.measurements
    return same_kind and a.nuisance_block.stop - a.n_kinematic == b.nuisance_block.stop - b.n_kinematic


def compliance_trials(
    prepared: PreparedProblem,
    request: CalibrationRequest,
    picks: Sequence[CandidateScore],
    fits: dict[Candidate, CandidateFit],
    rows: MeasurementSet,
    folds: tuple[list[np.ndarray], np.ndarray],
) -> list[tuple[CandidateScore, CandidateProblem]]:
    """The compliance block tried on each rigid pick: its cross-validated score and problem (``fits`` gains the fits).

    Each trial starts at its pick's fit (the block at zero), with the residual sigma of its own
    plain fit; ``folds`` are the held-out masks and groups of the comparison.
    """
    s = request.settings
    held_out, groups = folds
    tried = []
    for pick in picks:
        base = pick.candidate
        trial = Candidate(base.error_model, base.prior, compliance=True)
        cp = candidate_problem(prepared, request, base.error_model, True, rows, at=fits[base].parameters)
        fitted = fit_candidates(cp, [trial], s.lm, s.residual_sigma_floor)
        fits.update(fitted)
        tried.append((cross_validate(fitted[trial], held_out, groups, s.lm), cp))
    return tried


def on_every_row(
    prepared: PreparedProblem, request: CalibrationRequest, sample_fit: CandidateFit
) -> tuple[CandidateProblem, CandidateFit]:
    """A candidate fitted on a sample of the configurations, refitted on every identification row from there."""
    s, c = request.settings, sample_fit.candidate
    full = candidate_problem(prepared, request, c.error_model, c.compliance, prepared.identification)
    fit = fit_candidates(
        full, [c], s.lm, s.residual_sigma_floor, sigma=sample_fit.sigma, start_from=sample_fit.parameters
    )[c]
    return full, fit
