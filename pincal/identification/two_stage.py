"""``pincal.calibrate``: the paper's two-stage identification (IGWO, then LM) and its rivals.

The methods:

- ``"igwo+lm"`` (default, the paper's): a global search by the improved grey wolf optimizer,
  then Levenberg-Marquardt from its best wolf;
- ``"gwo+lm"``: the same with the standard grey wolf optimizer;
- ``"lm"``: Levenberg-Marquardt from the nominal model alone;
- ``"igwo"``, ``"gwo"``: the global search alone (the paper's comparison rows).

What pincal adds to the paper's two-stage method, so that the global stage earns its cost:

1. an *LM probe* first: Levenberg-Marquardt from the nominal model (a few ms). Its estimate
   joins the initial pack beside the nominal model, so the global stage starts from the best
   local answer and can only improve on it;
2. an *early stop*: a pack seeded with the probe stops after ``patience`` iterations without
   a relative improvement of its best fitness above ``tolerance`` (where it cannot improve on
   the start, it costs ``patience`` iterations only); an unseeded pack runs its whole budget;
3. the result is the refined global estimate or the probe, whichever has the lower
   least-squares cost on the identification set: the two-stage result is never worse than
   LM alone on the data it was fitted to.

``seed_with_lm=False`` gives the paper's plain sequence (random pack, then LM).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from pincal.diagnostics import Diagnostic
from pincal.exceptions import InputError
from pincal.identification import checks
from pincal.identification.global_sample import DEFAULT_GLOBAL_CONFIGURATIONS, global_stage_fitness
from pincal.identification.gwo import GreyWolfOptimizer, PackSettings, Progress
from pincal.identification.identifiability import DEFAULT_TOLERANCE, FreeParameters
from pincal.identification.igwo import ImprovedGreyWolfOptimizer
from pincal.identification.lm import LmResult, LmSettings, levenberg_marquardt
from pincal.identification.metrics import error_stats
from pincal.identification.observability import observability_of_jacobian
from pincal.identification.plausibility import MINIMUM_RATIO, check_enough_configurations, plausibility_diagnostics
from pincal.identification.prior import Prior, PriorParameters, residual_sigma
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.identification.result import IdentificationResult
from pincal.identification.selection import (
    MAX_CV_CONFIGURATIONS,
    MIN_CONFIGURATIONS_FOR_CV,
    Candidate,
    Selection,
    default_candidates,
    problems_for,
    sample_configurations,
    select_model,
)
from pincal.identification.steps import (
    RejectedRow,
    _align_gauge,
    _compliance_basis,
    _data_warnings,
    _free_mask,
    _key,
    _reject_outliers,
    _Stages,
    _too_few_for_cv,
    _urdf_kinematics,
    registered_nominal,
)
from pincal.identification.tracker import initial_registration, point_estimates
from pincal.identification.uncertainty import parameter_uncertainty
from pincal.kinematics.compliance import ComplianceSettings
from pincal.kinematics.error_model import make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet
from pincal.threads import numeric_threads

METHODS = ("igwo+lm", "lm", "igwo", "gwo", "gwo+lm")


@dataclass(frozen=True)
class SearchBox:
    """Half-widths of the global stage's search box around the nominal model (zero errors).

    Attributes:
        angle_rad: bound of every angular parameter [rad].
        length_m: bound of every length parameter [m].
    """

    angle_rad: float = 5e-3
    length_m: float = 5e-3

    def bounds(self, units: Sequence[str]) -> tuple[Array, Array]:
        """``(lower, upper)`` corners for parameters of the given units (``"rad"`` or ``"m"`` each)."""
        half = np.array([self.angle_rad if u == "rad" else self.length_m for u in units])
        return -half, half


#: The priors ``prior="auto"`` compares: wide (manufacturing tolerances), then tighter.
DEFAULT_PRIORS = (Prior(10e-3, 10e-3), Prior(1e-3, 1e-3), Prior(0.3e-3, 0.3e-3))

#: Error models ``error_model="auto"`` compares, the paper's first.
AUTO_ERROR_MODELS = ("poe42", "revolute")


def _default_pack() -> PackSettings:
    return PackSettings(n_wolves=30, n_iterations=100, c_variant="2r", patience=15, tolerance=1e-4)


@dataclass(frozen=True)
class CalibrationSettings:
    """Every knob of :func:`calibrate`, with the defaults chosen by measurement (docs/method.md).

    Attributes:
        pack: grey-wolf pack size, budget, C variant and early stop.
        box: search box of the global stage.
        lm: Levenberg-Marquardt stopping rules.
        weighting: residual weighting (eq. 13 with k1 = 100 mm^2/rad^2 by default).
        seed_with_lm: run the LM probe and put its estimate into the initial pack.
        fix_unobservable: find the parameters the data cannot identify and fix them at their
            start value (:mod:`pincal.identification.identifiability`).
        observability_tolerance: unit-column distance below which a parameter is unobservable.
        outlier_threshold: with ``outliers="reject"``, rows whose weighted residual norm exceeds
            this multiple of the median are rejected (5: no Gaussian row of 3 or 6 residuals
            ever is, while a gross error far above the noise always is).
        max_outlier_rounds: fit-and-reject rounds at most.
        uncertainty_samples: configurations for the predicted workspace accuracy (0: skip).
        cv_folds: folds of configurations for the cross-validated choice of error model and
            prior (``error_model="auto"`` or ``prior="auto"``) and the cross-validated error.
        priors: the priors toward the nominal model that ``prior="auto"`` compares (beside
            plain least squares and the nominal model itself).
        global_configurations: the global stage's fitness runs on a seeded sample of this
            many configurations when there are more (None: on every row); LM uses every row
            (:mod:`pincal.identification.global_sample`).
    """

    pack: PackSettings = field(default_factory=_default_pack)
    box: SearchBox = field(default_factory=SearchBox)
    lm: LmSettings = field(default_factory=LmSettings)
    weighting: Weighting = field(default_factory=Weighting)
    seed_with_lm: bool = True
    fix_unobservable: bool = True
    observability_tolerance: float = DEFAULT_TOLERANCE
    outlier_threshold: float = 5.0
    max_outlier_rounds: int = 10
    uncertainty_samples: int = 250
    cv_folds: int = 5
    priors: tuple[Prior, ...] = DEFAULT_PRIORS
    global_configurations: int | None = DEFAULT_GLOBAL_CONFIGURATIONS


FRAMES = ("base", "tracker")
OUTLIER_MODES = (None, "reject")


@numeric_threads
def calibrate(
    poe: PoeModel,
    measurements: MeasurementSet,
    method: str = "igwo+lm",
    error_model: str = "auto",
    seed: int = 0,
    validation: MeasurementSet | None = None,
    *,
    prior: Prior | str | None = "auto",
    settings: CalibrationSettings | None = None,
    frame: str = "base",
    tool_points: ArrayLike | None = None,
    estimate_points: bool | None = None,
    outliers: str | None = None,
    compliance: ComplianceSettings | str | None = "auto",
    progress: Progress | None = None,
) -> IdentificationResult:
    """Identify the kinematic errors of a robot from measurements (the paper's method by default).

    Args:
        poe: the nominal model (e.g. ``PoeModel.from_pinocchio(model, "flange", "shoulder")``).
        measurements: identification rows, in the model's base frame (``frame="base"``) or in
            the tracker's own frame (``frame="tracker"``).
        method: ``"igwo+lm"`` (default), ``"lm"``, ``"igwo"``, ``"gwo"`` or ``"gwo+lm"``.
        error_model: ``"auto"`` (default: whichever of ``"poe42"`` and ``"revolute"`` predicts
            held-out configurations better, by k-fold cross-validation), ``"poe42"`` (the
            paper's 6n + 6 twist coordinates) or ``"revolute"`` (every estimate exactly a URDF).
        seed: seed of the global stage's random generator.
        validation: rows to validate on (not used for fitting; same frame), or None.
        prior: ``"auto"`` (default: plain least squares or one of ``settings.priors``, by
            cross-validation, the nominal model among the candidates), None (plain least
            squares, the paper's), or a :class:`Prior` toward the nominal model.
        settings: pack, search box, LM, weighting, outlier, observability and cross-validation
            settings.
        frame: ``"base"``, or ``"tracker"``: the tracker-to-base transform is unknown and
            estimated (a closed-form registration first, then jointly with the kinematics).
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m] (the start
            value when estimated); default the tool origin.
        estimate_points: estimate the target points; default True for position-only data.
        outliers: None, or ``"reject"``: iterative rejection of rows whose weighted residual
            exceeds ``settings.outlier_threshold`` times the median (listed in the result).
        compliance: a block for the joints' deflection under gravity (:mod:`pincal.kinematics.compliance`):
            ``"auto"`` (default: ``ComplianceSettings()`` where the data's gravity torques vary,
            kept only when cross-validation shows that it predicts held-out poses better), None
            (a rigid robot, the paper's), or ``ComplianceSettings`` (always; every joint whose
            torque varies, the URDF's inertias or, without them, the model-free basis). The
            calibrated model then carries it (``result.model.compliance``).
        progress: ``progress(stage, iteration, n_iterations, best)`` after every iteration
            of every stage (e.g. a progress bar).

    Returns:
        The calibrated model and every stage's numbers (:class:`IdentificationResult`).
    """
    start = time.perf_counter()
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if frame not in FRAMES:
        raise InputError(f"unknown frame {frame!r}; choose one of {', '.join(FRAMES)}")
    if outliers not in OUTLIER_MODES:
        raise InputError(f"unknown outlier mode {outliers!r}; choose None or 'reject'")
    s = settings or CalibrationSettings()
    auto_model, auto_prior = error_model == "auto", isinstance(prior, str)
    if auto_prior and prior != "auto":
        raise InputError(f"unknown prior {prior!r}; give 'auto', None (plain least squares) or a Prior")
    auto_compliance = isinstance(compliance, str)
    if auto_compliance and compliance != "auto":
        raise InputError(f"unknown compliance {compliance!r}; give 'auto', None (rigid) or a ComplianceSettings")
    names = AUTO_ERROR_MODELS if auto_model else (error_model,)
    em = make_error_model(names[0], poe)
    estimate = (not measurements.has_orientation) if estimate_points is None else bool(estimate_points)
    points = None if tool_points is None else np.asarray(tool_points, dtype=float)
    tracker0 = None
    if frame == "tracker":
        tracker0, registered = initial_registration(poe, measurements, points, estimate)
        points = registered if estimate else points
    elif estimate and points is None:
        points = point_estimates(poe, measurements)  # not the tool origin, where joint 6 is invisible

    basis = _compliance_basis(poe, compliance, measurements)
    problem = CalibrationProblem(em, measurements, s.weighting, points, estimate, tracker0, compliance=basis)
    # The start, and the honest "before": nominal kinematics with the frame and points fitted.
    p_start = registered_nominal(problem, s.lm)
    _, J0 = problem.jacobian(p_start)
    free_mask = _free_mask(problem, s, J0)
    rejected: list[RejectedRow] = []
    identification = measurements
    if outliers == "reject":
        keep, rejected = _reject_outliers(problem, free_mask, s, p_start)
        identification = measurements.subset(keep)
        problem = problem.with_measurements(identification)
        p_start = registered_nominal(problem, s.lm, p_start)

    # Which error model and prior predict new configurations best (k-fold cross-validation).
    warnings: list[Diagnostic] = list(_data_warnings(measurements, validation))
    priors: tuple[Prior | None, ...] = (None, *s.priors) if auto_prior else (prior,)  # type: ignore[assignment]
    if auto_prior and s.priors and len(identification) * problem.residuals_per_row < MINIMUM_RATIO * problem.n_params:
        priors = tuple(s.priors)  # too few residuals for plain least squares: only fits held by a prior
    flexible = (False, True) if auto_compliance and basis is not None else (basis is not None,)
    auto = auto_model or auto_prior or len(flexible) > 1
    model_candidates = default_candidates(names, priors, flexible)
    if not (auto_model or auto_prior):
        # The one asked for (rigid and compliant when compliance is "auto"), beside the nominal model.
        asked = [Candidate(names[0], priors[0], compliance=c) for c in flexible]
        model_candidates = [*asked, model_candidates[-1]]
    problems, starts = problems_for(problem, model_candidates, p_start)
    selection: Selection | None = None
    if identification.n_configurations >= MIN_CONFIGURATIONS_FOR_CV and s.cv_folds >= 2:
        tolerance = s.observability_tolerance if s.fix_unobservable else None
        sample = sample_configurations(identification, MAX_CV_CONFIGURATIONS, seed)
        if sample.all():
            cv_problems, cv_starts = problems, starts
            known = {_key(problem): J0} if outliers != "reject" else None  # J0 is of all rows
        else:
            cv_problems, cv_starts = problems_for(
                problem.with_measurements(identification.subset(sample)), model_candidates, p_start
            )
            known = None
        selection = select_model(
            cv_problems,
            cv_starts,
            model_candidates,
            s.lm,
            k=s.cv_folds,
            seed=seed,
            observability_tolerance=tolerance,
            start_jacobians=known,
            allow_nominal=auto_model or auto_prior,
        )
        if not sample.all():
            selection = dataclasses.replace(selection, sampled_from=identification.n_configurations)
    chosen_candidate = model_candidates[0]
    if selection is not None and not auto:
        selection = dataclasses.replace(selection, chosen=chosen_candidate)  # the user's choice, scored
    if selection is not None and auto:
        chosen_candidate = selection.chosen  # may be the nominal model: nothing fitted predicts new poses better
    elif selection is None and auto:
        # Too few configurations to cross-validate: the tightest prior of the list, rigid.
        prior_choice = (s.priors[-1] if s.priors else None) if auto_prior else priors[0]
        chosen_candidate = Candidate(names[0], prior_choice, compliance=flexible[0])
        warnings.append(_too_few_for_cv(identification.n_configurations))

    if chosen_candidate.key not in problems:  # the fallback without cross-validation
        more, more_starts = problems_for(problem, [chosen_candidate], p_start)
        problems.update(more)
        starts.update(more_starts)
    base_key = _key(problem)
    problem, p_start = problems[chosen_candidate.key], starts[chosen_candidate.key]
    em = problem.error_model
    validation_problem = None if validation is None else problem.with_measurements(validation)
    rigid_of_base = base_key == f"{chosen_candidate.key}+compliance"
    if rigid_of_base and outliers != "reject":
        # The same problem without its compliance block: the start's Jacobian loses those (last)
        # columns, and the scan, which offers them a place last, decides the others alike.
        J0, free_mask = J0[:, : problem.n_params], free_mask[: problem.n_params]
    elif chosen_candidate.key != base_key or outliers == "reject":  # else J0 and the scan are this problem's
        _, J0 = problem.jacobian(p_start)
        free_mask = _free_mask(problem, s, J0)
    observable = free_mask
    free_mask = observable.copy()
    if chosen_candidate.nominal:
        free_mask[problem.kinematic_block] = False
        free_mask[problem.compliance_block] = False  # the nominal robot is rigid
    free = FreeParameters(problem, free_mask, p_start)
    if chosen_candidate.prior is None and not chosen_candidate.nominal:
        # Plain least squares needs more residuals than parameters (a prior or the nominal model does not).
        check_enough_configurations(len(identification), free.n_params, problem.residuals_per_row, measurements.source)
    if chosen_candidate.prior is not None and not chosen_candidate.nominal:
        sigma = None if selection is None else selection.sigmas.get(chosen_candidate.key)
        if sigma is None:
            plain = levenberg_marquardt(free.jacobian, free.residuals, free.zero(), s.lm)
            sigma = residual_sigma(float(free.cost(plain.x)), problem.n_residuals, free.n_params)
        free = PriorParameters(problem, free_mask, p_start, chosen_candidate.prior, max(sigma, 1e-12))
    run = _Stages(free, validation_problem)
    zero = free.zero()
    # LM starts from the cross-validation's plain fit of this model where it has one (the same
    # optimum, fewer iterations); the global stage's pack keeps the nominal model too.
    fitted = None if selection is None else selection.solutions.get(chosen_candidate.key)
    lm_start = zero if fitted is None or chosen_candidate.nominal else free.reduce(fitted)

    global_name = method.split("+")[0] if method != "lm" else None
    refine = method == "lm" or method.endswith("+lm")
    candidates: list[tuple[str, Array]] = []
    solved: dict[str, LmResult] = {}  # LM runs, whose final Jacobian the uncertainty reuses
    if chosen_candidate.nominal:
        candidates.append(("nominal", zero))  # frame and points already fitted: p_start
        run.record(
            "nominal", zero, np.array([free.cost(zero)]), 0.0, 0, 0, "kept: cross-validation found nothing better"
        )
    elif global_name is None:
        res = run.lm("lm", lm_start, s.lm, progress)
        candidates.append(("lm", res.x))
        solved["lm"] = res
    else:
        initial = [zero]
        _, half = s.box.bounds(free.param_units)  # around the start (nominal kinematics, fitted frame/points)
        if refine and s.seed_with_lm:
            probe = run.lm("lm-probe", lm_start, s.lm, progress)
            candidates.append(("lm-probe", probe.x))
            solved["lm-probe"] = probe
            initial.append(probe.x)
            # The probe must fit in the box: widen the box where the probe lies outside it.
            half = np.maximum(half, 1.5 * np.abs(probe.x - zero))
        lower, upper = zero - half, zero + half
        # The early stop serves a pack that starts from the probe; a random pack needs its budget.
        pack = s.pack if len(initial) > 1 else dataclasses.replace(s.pack, patience=None)
        optimizer_cls = ImprovedGreyWolfOptimizer if global_name == "igwo" else GreyWolfOptimizer
        optimizer = optimizer_cls(pack, seed=seed)
        fitness, n_sampled = global_stage_fitness(free, s.global_configurations, seed)
        found = optimizer.minimize(fitness, lower, upper, np.array(initial), progress)
        note = f"{'early stop' if found.stopped_early else 'budget'} after {found.n_iterations} iterations"
        if n_sampled is not None:
            note += f"; fitness on {n_sampled} sampled configurations"
        run.record(
            global_name, found.x, found.history, found.wall_time_s, found.n_evaluations, found.n_iterations, note
        )
        if refine and "lm-probe" in solved and np.array_equal(found.x, solved["lm-probe"].x):
            # The pack found nothing better than the probe: LM from there would repeat the probe.
            run.record(
                "lm", found.x, solved["lm-probe"].history[-1:], 0.0, 0, 0, "not run: the global stage kept the probe"
            )
        elif refine:
            res = run.lm("lm", found.x, s.lm, progress)
            candidates.append(("lm", res.x))
            solved["lm"] = res
        else:
            candidates.append((global_name, found.x))

    # The lowest least-squares cost on the identification rows wins (the probe included).
    costs = [float(free.cost(q)) for _, q in candidates]
    chosen, q_final = candidates[int(np.argmin(costs))]
    p_final = free.expand(q_final)
    uncertainty = None
    if s.uncertainty_samples and free.n_params:
        last = solved.get(chosen)
        at_solution = None if last is None else (last.residuals, last.jacobian)
        uncertainty = parameter_uncertainty(free, q_final, s.uncertainty_samples, rng=seed, jacobian=at_solution)
    if tracker0 is not None:
        p_final = _align_gauge(problem, p_final, poe)
    ident_before, valid_before = run.stats(zero)
    ident_after = error_stats(*problem.errors(p_final))
    valid_after = None if validation_problem is None else error_stats(*validation_problem.errors(p_final))
    warnings += checks.cross_validation_checks(selection)
    found_warnings = [
        checks.worse_than_nominal(valid_before, valid_after, "validation rows"),
        checks.tradeoff(ident_before, ident_after, "identification rows"),
        checks.tradeoff(valid_before, valid_after, "validation rows"),
        checks.predicted_accuracy(uncertainty, ident_after, ident_before),
        checks.urdf_keeps_improvement(problem, p_final, ident_before, ident_after, _urdf_kinematics(problem, p_final)),
    ]
    warnings += [w for w in found_warnings if w is not None]
    result = IdentificationResult(
        model=problem.poe(p_final),
        nominal=poe,
        error_model=em,
        parameters=problem.kinematic(p_final).copy(),
        method=method,
        seed=seed,
        weighting=s.weighting,
        stages=tuple(run.records),
        chosen=chosen,
        identification_before=ident_before,
        identification_after=ident_after,
        validation_before=valid_before,
        validation_after=valid_after,
        observability=observability_of_jacobian(J0[:, observable], len(identification)),
        identification=identification,
        validation=validation,
        total_time_s=time.perf_counter() - start,
        frame=frame,
        problem=problem,
        full_parameters=p_final,
        free=free_mask,
        tool_points=problem.points(p_final).copy(),
        tracker=problem.tracker(p_final),
        rejected=tuple(rejected),
        uncertainty=uncertainty,
        target_labels=problem.target_labels,
        nominal_parameters=p_start,
        warnings=tuple(warnings),
        selection=selection,
        prior=chosen_candidate.prior,
    )
    # Plausibility: units, frames, tails, data that cannot support the fit (pincal.identification.plausibility).
    extra = tuple(w for w in plausibility_diagnostics(result) if w not in result.warnings)
    return dataclasses.replace(result, warnings=result.warnings + extra) if extra else result
