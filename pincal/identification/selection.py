"""Step 2 of a calibration: choose the error model, the prior and the compliance block by cross-validation.

:func:`choose_model` fits every candidate (:mod:`pincal.identification.candidates`), scores each
by k-fold cross-validation from its own fit (:mod:`pincal.identification.cross_validation`) and
chooses with :func:`choose`:

1. along each error model's regularisation path (plain, then ever tighter priors, then the
   nominal model itself) the one-standard-error rule picks the strongest regularisation the
   held-out poses cannot tell from the best;
2. between the error models' picks the lower cross-validated cost wins;
3. the compliance block is then tried on each error model's pick of step 1 (fitted ones:
   the nominal model aside), and the best of these is kept only when it lowers the held-out
   cost of the choice of step 2 by more than :data:`COMPLIANCE_STANDARD_ERRORS` standard
   errors. One rule for every candidate: a non-geometric effect must show itself clearly in
   held-out poses.

Chosen from measurement (docs/method.md, "A default that generalises"). With the error model
and the prior fixed by the caller the candidate is scored (the cross-validated error is
reported) and the nominal model beside it, but never chosen instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pincal.diagnostics import Diagnostic
from pincal.identification.candidate_problems import candidate_problem, compliance_trials, on_every_row, warm_start
from pincal.identification.candidates import Candidate, CandidateFit, CandidateProblem, fit_candidates, polished
from pincal.identification.cross_validation import (
    MIN_CONFIGURATIONS_FOR_CV,
    CandidateScore,
    cross_validate,
    cross_validate_all,
    folds_of_groups,
    item_groups,
)
from pincal.identification.gwo import Progress
from pincal.identification.plausibility import MINIMUM_RATIO, check_enough_configurations
from pincal.identification.preparation import PreparedProblem
from pincal.identification.prior import kinematics_in_range
from pincal.identification.settings import CalibrationRequest
from pincal.measurements.sets import MeasurementSet

#: Above this many configurations the comparison runs on a seeded sample of them (its cost then
#: stops growing with the data; which model predicts best is settled long before, and the final
#: fit uses every row).
MAX_CV_CONFIGURATIONS = 300

#: The ``progress`` stage name of the model choice.
CROSS_VALIDATION = "cross-validation"

#: Standard errors by which the compliance block must improve the held-out cost to be kept.
COMPLIANCE_STANDARD_ERRORS = 2.0


@dataclass(frozen=True, eq=False)
class Selection:
    """The outcome of the cross-validated comparison.

    Attributes:
        scores: every candidate's cross-validated error, in the order tried.
        chosen: the candidate chosen.
        n_folds: folds of configurations.
        n_configurations: configurations split into folds.
        sampled_from: the identification's configurations when the comparison ran on a seeded
            sample of them (large sets, :data:`MAX_CV_CONFIGURATIONS`), else None.
    """

    scores: tuple[CandidateScore, ...]
    chosen: Candidate
    n_folds: int
    n_configurations: int
    sampled_from: int | None = None

    def score(self, name: str) -> CandidateScore:
        """The score of the candidate called ``name``."""
        for s in self.scores:
            if s.candidate.name == name:
                return s
        raise KeyError(f"no candidate {name!r}; candidates: {[s.candidate.name for s in self.scores]}")

    @property
    def chosen_score(self) -> CandidateScore:
        """The chosen candidate's score."""
        return self.score(self.chosen.name)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "meaning": (
                f"{self.n_folds}-fold cross-validation by configuration ({self.n_configurations} configurations"
                + ("" if self.sampled_from is None else f", a seeded sample of the {self.sampled_from}")
                + "): each candidate fitted on the other folds predicts the held-out rows"
            ),
            "chosen": self.chosen.name,
            "n_folds": self.n_folds,
            "candidates": [s.to_dict() for s in self.scores],
        }


@dataclass(frozen=True, eq=False)
class ModelChoice:
    """The chosen way to calibrate and its fit on every identification row.

    Attributes:
        candidate: the chosen candidate.
        fit: its fit on every identification row (the LM probe of the stages).
        problem: its problem (parameters, start, observable mask, start Jacobian).
        selection: the cross-validated comparison, or None (too few configurations).
        fits: every candidate fitted on every identification row (by candidate).
        warnings: what the choice found (no cross-validation possible).
        urdf_fit: when the chosen model is not a URDF, the fit of the URDF-exact candidate to
            export (:func:`urdf_pick`) on every identification row, else None.
    """

    candidate: Candidate
    fit: CandidateFit
    problem: CandidateProblem
    selection: Selection | None
    fits: dict[Candidate, CandidateFit]
    warnings: tuple[Diagnostic, ...] = ()
    urdf_fit: CandidateFit | None = None


def sample_configurations(measurements: MeasurementSet, n: int, seed: int = 0) -> np.ndarray:
    """Boolean mask of the rows of ``n`` configurations drawn without replacement (all rows if fewer).

    Drawn by :attr:`~pincal.measurements.sets.MeasurementSet.split_units`: a ball-bar pair's two
    configurations count as one and are drawn together, so that no pair is split.
    """
    ids = measurements.split_units
    n_conf = measurements.n_split_units
    if n_conf <= n:
        return np.ones(len(ids), dtype=bool)
    chosen = np.random.default_rng(seed).choice(n_conf, size=n, replace=False)
    return np.isin(ids, chosen)


def _standard_error(diff: np.ndarray) -> float:
    return float(np.std(diff, ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0


def one_standard_error(scores: Sequence[CandidateScore]) -> CandidateScore:
    """The simplest of ``scores`` whose cross-validated cost is within one standard error of the lowest.

    The "one-standard-error rule" (Hastie, Tibshirani, Friedman, The Elements of Statistical
    Learning, 2nd ed., section 7.10): the standard error is that of the mean per-configuration
    difference to the best candidate (a paired comparison over the same held-out poses); among
    the candidates within it, the one with the fewest effective parameters wins.
    """
    best = min(scores, key=lambda s: s.cost_per_row)
    eligible = []
    for s in scores:
        diff = s.configuration_costs - best.configuration_costs
        if diff.mean() <= _standard_error(diff):
            eligible.append(s)
    return min(eligible, key=lambda s: (s.effective_parameters, s.cost_per_row))


def path_picks(scores: Sequence[CandidateScore], allow_nominal: bool = False) -> list[CandidateScore]:
    """Each error model's pick along its regularisation path (step 1 of the module docstring)."""
    nominal = [s for s in scores if s.candidate.nominal] if allow_nominal else []
    picks = []
    for key in dict.fromkeys(s.candidate.key for s in scores if not s.candidate.nominal):
        path = [s for s in scores if s.candidate.key == key and not s.candidate.nominal] + nominal
        picks.append(one_standard_error(path))
    return picks


def choose(scores: Sequence[CandidateScore], allow_nominal: bool = True) -> CandidateScore:
    """The rigid choice (steps 1 and 2 of the module docstring) among ``scores``."""
    picks = path_picks(scores, allow_nominal)
    if not picks:
        return next(s for s in scores if s.candidate.nominal)
    return min(picks, key=lambda s: s.cost_per_row)


def compliance_pays(rigid: CandidateScore, compliant: CandidateScore) -> bool:
    """The compliance block lowers the held-out cost by more than :data:`COMPLIANCE_STANDARD_ERRORS` standard errors."""
    diff = rigid.configuration_costs - compliant.configuration_costs
    return bool(diff.mean() > COMPLIANCE_STANDARD_ERRORS * _standard_error(diff))


def _enough_residuals(cp: CandidateProblem) -> bool:
    n_free = int(np.count_nonzero(cp.observable))
    return cp.problem.n_distinct_residuals >= MINIMUM_RATIO * n_free


def choose_model(
    prepared: PreparedProblem, request: CalibrationRequest, progress: Progress | None = None
) -> ModelChoice:
    """Fit, cross-validate and choose (module docstring).

    Args:
        prepared: the prepared problem.
        request: the checked arguments.
        progress: ``progress("cross-validation", k, n, held-out cost)`` after each candidate is scored.

    Raises:
        InputError: too few distinct residuals for two per free parameter under every candidate.
    """
    s = request.settings
    identification = prepared.identification
    always = request.compliance is not None and not isinstance(request.compliance, str)
    compliant = always and prepared.basis is not None
    problems = {m: candidate_problem(prepared, request, m, compliant, identification) for m in request.error_models}
    # Every fit needs two distinct residuals per free parameter, a prior's too (an exact fit says nothing).
    usable = [m for m, cp in problems.items() if _enough_residuals(cp)]
    if not usable:
        smallest = min(problems.values(), key=lambda cp: int(np.count_nonzero(cp.observable)))
        m, n_conf = smallest.problem.n_distinct_residuals, identification.n_configurations
        n_free = int(np.count_nonzero(smallest.observable))
        check_enough_configurations(n_conf, n_free, m / max(n_conf, 1), identification.source, n_residuals=m)
    candidates = [Candidate(m, prior, compliance=compliant) for m in usable for prior in request.priors]
    nominal = Candidate(request.error_models[0], nominal=True)
    n_conf = identification.n_configurations
    warnings: list[Diagnostic] = []
    if n_conf < MIN_CONFIGURATIONS_FOR_CV or s.cv_folds < 2:
        # Too few configurations to cross-validate: the tightest prior asked for, rigid.
        priors = [c for c in candidates if c.prior is not None] if request.auto_prior else candidates
        chosen = min(
            priors or candidates, key=lambda c: (c.prior.length_m, c.prior.angle_rad) if c.prior else (1e300, 1e300)
        )
        alone = fit_candidates(problems[chosen.error_model], [chosen], s.lm, s.residual_sigma_floor)
        if request.auto:
            warnings.append(too_few_for_cv(n_conf))
        fit = polished(alone[chosen], s.lm)
        return ModelChoice(chosen, fit, problems[chosen.error_model], None, alone, tuple(warnings))

    sample = sample_configurations(identification, MAX_CV_CONFIGURATIONS, request.seed)
    rows = identification if sample.all() else identification.subset(sample)
    cv_problems = (
        problems if sample.all() else {m: candidate_problem(prepared, request, m, compliant, rows) for m in usable}
    )
    groups = item_groups(cv_problems[usable[0]].problem)
    k = max(2, min(s.cv_folds, int(groups.max()) + 1))
    held_out = folds_of_groups(groups, k, request.seed)
    fits: dict[Candidate, CandidateFit] = {}
    scores: list[CandidateScore] = []
    for name in usable:
        wanted = [c for c in candidates if c.error_model == name] + ([nominal] if name == nominal.error_model else [])
        warm = warm_start(list(fits.values()), cv_problems[name].problem)
        fitted = fit_candidates(cv_problems[name], wanted, s.lm, s.residual_sigma_floor, start_from=warm)
        fits.update(fitted)
        scores += cross_validate_all([fitted[c] for c in wanted], held_out, groups, s.lm)
        if progress is not None:
            progress(CROSS_VALIDATION, len(scores), len(candidates) + 1, min(x.cost_per_row for x in scores))
    if nominal not in fits:  # the first error model was refused: the nominal model in the next one's problem
        fitted = fit_candidates(cv_problems[usable[0]], [nominal], s.lm, s.residual_sigma_floor)
        fits.update(fitted)
        scores.append(cross_validate(fitted[nominal], held_out, groups, s.lm))
    choosing = request.auto_model or request.auto_prior
    # A fit that ran off (beyond any kinematic error a calibration gives) is scored, never chosen.
    admissible = [x for x in scores if x.candidate.nominal or within_bounds(fits[x.candidate])]
    chosen_score = (
        choose(admissible, allow_nominal=choosing) if choosing else next(x for x in scores if not x.candidate.nominal)
    )
    chosen = chosen_score.candidate
    if request.compliance == "auto" and prepared.basis is not None:
        # The block is tried on every error model's rigid pick; the best is kept only if it pays.
        fitted_scores = [x for x in admissible if not x.candidate.nominal]
        picks = path_picks(fitted_scores if choosing else [chosen_score])
        tried = compliance_trials(prepared, request, picks, fits, rows, (held_out, groups))
        scores += [x for x, _ in tried]
        cv_problems = {**cv_problems, **{x.candidate.key: cp for x, cp in tried}}
        kept = [x for x, _ in tried if within_bounds(fits[x.candidate])]
        best_trial = min(kept, key=lambda x: x.cost_per_row) if kept else None
        if best_trial is not None and compliance_pays(chosen_score, best_trial):
            chosen, chosen_score = best_trial.candidate, best_trial
    selection = Selection(
        scores=tuple(scores),
        chosen=chosen,
        n_folds=k,
        n_configurations=int(groups.max()) + 1,
        sampled_from=None if sample.all() else n_conf,
    )
    key = chosen.key if not chosen.nominal else nominal.error_model
    urdf = urdf_pick(scores, chosen)
    if sample.all():
        cp = cv_problems[key] if key in cv_problems else problems[chosen.error_model]
        urdf_fit = None if urdf is None else fits[urdf]  # a Gauss-Newton step passed its linearity check: no polish
        return ModelChoice(chosen, polished(fits[chosen], s.lm), cp, selection, fits, tuple(warnings), urdf_fit)
    # The comparison ran on a sample: the chosen candidate (and the URDF's) on every row, from their sample fits.
    refits = {c: on_every_row(prepared, request, fits[c]) for c in [chosen] + ([] if urdf is None else [urdf])}
    full, fit = refits[chosen]
    urdf_fit = None if urdf is None else refits[urdf][1]
    everything = {**fits, **{c: f for c, (_, f) in refits.items()}}
    return ModelChoice(chosen, polished(fit, s.lm), full, selection, everything, tuple(warnings), urdf_fit)


def within_bounds(fit: CandidateFit) -> bool:
    """The fit's kinematic errors are finite and within what any calibration gives (1 km, 10 rad)."""
    return kinematics_in_range(fit.problem, fit.parameters)


def urdf_pick(scores: Sequence[CandidateScore], chosen: Candidate) -> Candidate | None:
    """The URDF-exact candidate to export when ``chosen`` is not one (None when it is, or none was scored).

    The one-standard-error pick along the rigid revolute path, the nominal model included: the
    best a URDF alone can hold, by the same rule as the choice itself.
    """
    if chosen.urdf_exact:
        return None
    path = [s for s in scores if s.candidate.error_model == "revolute" and s.candidate.urdf_exact]
    path = [s for s in path if not s.candidate.nominal]
    if not path:
        return None
    return one_standard_error(path + [s for s in scores if s.candidate.nominal]).candidate


def too_few_for_cv(n_configurations: int) -> Diagnostic:
    """The ``no-cross-validation`` warning."""
    return Diagnostic(
        code="no-cross-validation",
        message=(
            "too few configurations to cross-validate the choice of error model and prior; the fit is held near "
            "the nominal model by the tightest prior of the list."
        ),
        evidence=f"{n_configurations} configurations, {MIN_CONFIGURATIONS_FOR_CV} needed",
        fix="measure more configurations, or choose the error model and the prior explicitly",
    )
