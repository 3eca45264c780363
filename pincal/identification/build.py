"""Steps 4 and 5 of a calibration: check the result, and build what :func:`pincal.calibrate` returns.

:func:`align_gauge` re-expresses a solution whose base frame the data cannot fix (a tracker, a
sensor on the hand, a touch probe) in the base frame nearest the nominal one, and one whose scale
they cannot fix (pivots, planes) at the nominal model's scale (:mod:`pincal.identification.gauge`
finds which); :func:`check_result` gathers the
warnings (:mod:`pincal.identification.checks`); :func:`build_result` assembles the
:class:`~pincal.identification.result.IdentificationResult` with the uncertainty, the errors
before and after, and the plausibility checks (:mod:`pincal.identification.plausibility`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pincal.diagnostics import Diagnostic
from pincal.exceptions import FitRanOff
from pincal.identification import checks
from pincal.identification.gauge import gauge_of, nearest_similarity, rescaled
from pincal.identification.metrics import ErrorStats, error_stats
from pincal.identification.observability import observability_of_jacobian
from pincal.identification.plausibility import plausibility_diagnostics
from pincal.identification.preparation import PreparedProblem
from pincal.identification.prior import ANGLE_RANGE_RAD, LENGTH_RANGE_M, kinematics_in_range
from pincal.identification.residuals import CalibrationProblem, HeldOutRows
from pincal.identification.result import IdentificationResult, UrdfModel
from pincal.identification.selection import ModelChoice
from pincal.identification.settings import CalibrationRequest
from pincal.identification.stages import StagedFit
from pincal.identification.tracker import align_to_nominal, rebase
from pincal.identification.uncertainty import Uncertainty, parameter_uncertainty
from pincal.kinematics.lie import Array
from pincal.kinematics.nearest_urdf import nearest_urdf_model
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


def align_gauge(
    problem: CalibrationProblem, p: Array, nominal: PoeModel, scale_free: bool = False
) -> tuple[Array, float]:
    """The same predictions with the kinematics in the base frame (and scale) closest to the nominal one.

    Args:
        problem: the problem ``p`` belongs to.
        p: its parameters.
        nominal: the nominal model.
        scale_free: the data fix no scale (:class:`~pincal.identification.gauge.Gauge`): the
            solution is first scaled by the factor of a similarity fit of its joint axes to the
            nominal ones (the residuals then scale by it, as such data allow).

    Returns:
        The parameters and the scale factor applied (1 without ``scale_free``).
    """
    out, s = p.copy(), 1.0
    if scale_free:
        s, _ = nearest_similarity(problem.poe(p), nominal)
        out[problem.kinematic_block] = problem.error_model.parameters_of(rescaled(problem.poe(p), s))
        out[problem.nuisance_block] = problem.kind.rescale(problem.nuisance(p), s)
    if problem.kind.fixes_base:
        return out, s
    calibrated = problem.poe(out)
    X = align_to_nominal(calibrated, nominal)
    out[problem.kinematic_block] = problem.error_model.parameters_of(rebase(calibrated, X))
    out[problem.nuisance_block] = problem.kind.rebase(problem.nuisance(out), X)
    return out, s


def urdf_kinematics(problem: CalibrationProblem, p: Array) -> Array | None:
    """The kinematic parameters of the nearest URDF model of a poe42 estimate (None if the model is a URDF)."""
    if problem.error_model.name != "poe42":
        return None
    urdf_poe, _ = nearest_urdf_model(problem.poe(p))
    return problem.error_model.parameters_of(urdf_poe)


def urdf_model(
    choice: ModelChoice,
    nominal: PoeModel,
    validation: MeasurementSet | None,
    before: ErrorStats,
    after: ErrorStats,
    scale_free: bool = False,
) -> UrdfModel | None:
    """The URDF-exact model to export (:func:`~pincal.identification.selection.urdf_pick`), in the nominal base.

    Args:
        choice: the model choice (its ``urdf_fit``).
        nominal: the nominal model (the gauge).
        validation: the validation rows, or None.
        before: the registered nominal model's errors (validation rows, else identification rows).
        after: the calibrated model's errors on the same rows.
        scale_free: the data fix no scale: the fit is brought to the nominal scale too (:func:`align_gauge`).
    """
    fit = choice.urdf_fit
    if fit is None:
        return None
    problem = fit.problem
    p, _ = align_gauge(problem, fit.parameters, nominal, scale_free)
    ident = error_stats(*problem.errors(p))
    valid = None if validation is None else error_stats(*problem.held_out(validation).errors(p))
    mine = valid if valid is not None else ident
    gained = before.acpe_mm - after.acpe_mm
    kept = (before.acpe_mm - mine.acpe_mm) / gained if gained > 0 else None
    return UrdfModel(
        candidate=fit.candidate.name,
        model=problem.error_model.poe(problem.kinematic(p)),
        error_model=problem.error_model,
        parameters=problem.kinematic(p).copy(),
        identification=ident,
        validation=valid,
        kept_share=kept,
    )


def check_result(
    choice: ModelChoice,
    problem: CalibrationProblem,
    p_final: Array,
    before: tuple[ErrorStats, ErrorStats | None],
    after: tuple[ErrorStats, ErrorStats | None],
    uncertainty: Uncertainty | None,
    urdf: UrdfModel | None = None,
) -> list[Diagnostic]:
    """What may be wrong with the result (:mod:`pincal.identification.checks`), from the numbers already computed."""
    (ident_before, valid_before), (ident_after, valid_after) = before, after
    found = [
        *checks.cross_validation_checks(choice.selection),
        checks.worse_than_nominal(valid_before, valid_after, "validation rows"),
        checks.tradeoff(ident_before, ident_after, "identification rows"),
        checks.tradeoff(valid_before, valid_after, "validation rows"),
        checks.predicted_accuracy(uncertainty, ident_after, ident_before),
    ]
    if urdf is not None:
        found.append(checks.urdf_refit_keeps_improvement(urdf.kept_share, urdf.candidate))
    elif not choice.candidate.nominal:
        found.append(
            checks.urdf_keeps_improvement(
                problem, p_final, ident_before, ident_after, urdf_kinematics(problem, p_final)
            )
        )
    return [w for w in found if w is not None]


def build_result(
    prepared: PreparedProblem,
    choice: ModelChoice,
    staged: StagedFit,
    request: CalibrationRequest,
    validation: HeldOutRows | None,
    total_time_s: float,
) -> IdentificationResult:
    """The result of a calibration (module docstring).

    Args:
        prepared: the prepared problem (step 1).
        choice: the chosen candidate (step 2).
        staged: the stages run on it (step 3).
        request: the checked arguments.
        validation: the chosen problem's predictions of the validation rows, or None.
        total_time_s: the wall time so far [s].
    """
    s = request.settings
    cp = choice.problem
    problem, free = cp.problem, staged.free
    uncertainty = None
    if s.uncertainty_samples and free.n_params and not choice.candidate.nominal:
        at_solution = None if staged.lm is None else (staged.lm.residuals, staged.lm.jacobian)
        uncertainty = parameter_uncertainty(
            free, staged.q, s.uncertainty_samples, rng=request.seed, jacobian=at_solution
        )
    gauge = gauge_of(prepared.survey(problem, staged.parameters))  # the survey the scans used
    p_final, scale = align_gauge(problem, staged.parameters, prepared.nominal, gauge.scale_free)
    gauge = dataclasses.replace(gauge, scale=scale)
    if not np.all(np.isfinite(p_final)) or not kinematics_in_range(problem, p_final):
        raise FitRanOff(
            f"{prepared.identification.source}: the fit ran off (kinematic errors not finite or beyond "
            f"{LENGTH_RANGE_M[1]:g} m / {ANGLE_RANGE_RAD[1]:g} rad): check the data's units (joint values in "
            "radians under a [deg] header?) and frame, or give a prior"
        )
    p_start = cp.start
    ident_before = error_stats(*problem.errors(p_start))
    valid_before = None if validation is None else error_stats(*validation.errors(p_start))
    ident_after = error_stats(*problem.errors(p_final))
    valid_after = None if validation is None else error_stats(*validation.errors(p_final))
    on_valid = valid_before is not None and valid_after is not None
    urdf = urdf_model(
        choice,
        prepared.nominal,
        prepared.validation,
        valid_before if on_valid else ident_before,  # type: ignore[arg-type]
        valid_after if on_valid else ident_after,  # type: ignore[arg-type]
        gauge.scale_free,
    )
    warnings = [*prepared.warnings, *choice.warnings, *gauge.diagnostics()]
    warnings += check_result(
        choice, problem, p_final, (ident_before, valid_before), (ident_after, valid_after), uncertainty, urdf
    )
    state = problem.state(p_final)
    tracker = state.get("tracker")
    result = IdentificationResult(
        model=problem.poe(p_final),
        nominal=prepared.nominal,
        error_model=problem.error_model,
        parameters=problem.kinematic(p_final).copy(),
        method=request.method,
        seed=request.seed,
        weighting=s.weighting,
        stages=staged.stages,
        chosen=staged.chosen,
        identification_before=ident_before,
        identification_after=ident_after,
        validation_before=valid_before,
        validation_after=valid_after,
        observability=observability_of_jacobian(cp.jacobian[:, cp.observable], len(prepared.identification)),
        identification=prepared.identification,
        validation=prepared.validation,
        total_time_s=total_time_s,
        frame=problem.kind.name,
        problem=problem,
        full_parameters=p_final,
        free=free.free.copy(),
        tool_points=None if state.get("tool_points") is None else np.array(state["tool_points"]),
        tracker=None if tracker is None else np.asarray(tracker),
        rejected=prepared.rejected,
        uncertainty=uncertainty,
        target_labels=tuple(state.get("target_labels", prepared.identification.used_labels)),  # type: ignore[arg-type]
        nominal_parameters=p_start,
        warnings=tuple(dict.fromkeys(warnings)),
        selection=choice.selection,
        prior=None if choice.candidate.nominal else choice.candidate.prior,
        urdf=urdf,
        kind_state=state,
        gauge=gauge,
        features=state.get("features"),  # type: ignore[arg-type]
    )
    extra = tuple(w for w in plausibility_diagnostics(result) if w not in result.warnings)
    return dataclasses.replace(result, warnings=result.warnings + extra) if extra else result
