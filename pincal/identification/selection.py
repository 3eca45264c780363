"""Choosing the error model and the prior by k-fold cross-validation by configuration.

The question a calibration must answer on real data is not "which model fits these rows best"
(the richest always does) but "which model predicts poses it has not seen". With few poses, a
small part of the workspace, noise at the level of the errors or unmodelled effects, the answer
may be a simpler model, a model held near the nominal one by a prior, or the nominal kinematics
themselves. :func:`select_model` answers it from the data: the configurations are split into
``k`` folds; each candidate is fitted (Levenberg-Marquardt) on ``k - 1`` of them, with the
tracker frame and reflector points fitted alongside, and predicts the rows of the last; the
candidate whose held-out rows have the lowest weighted sum of squares per row is chosen.

A fold never splits a configuration: the rows of one pose (one per reflector) share their joint
values, so a held-out configuration is a truly new pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pincal.identification.identifiability import FreeParameters, observable_parameters
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.metrics import per_pose_errors
from pincal.identification.prior import Prior, PriorParameters, residual_sigma
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.error_model import make_error_model
from pincal.kinematics.lie import Array
from pincal.measurements.sets import MeasurementSet

#: Fewer configurations than this and no cross-validation is run (the folds would be too small).
MIN_CONFIGURATIONS_FOR_CV = 8

#: Above this many configurations the comparison runs on a seeded sample of them (its cost then
#: stops growing with the data; which model predicts best is settled long before, and the final
#: fit uses every row).
MAX_CV_CONFIGURATIONS = 300


#: Standard errors by which the compliance block must improve the held-out cost to be kept.
COMPLIANCE_STANDARD_ERRORS = 2.0


def sample_configurations(measurements: MeasurementSet, n: int, seed: int = 0) -> np.ndarray:
    """Boolean mask of the rows of ``n`` configurations drawn without replacement (all rows if fewer)."""
    ids = measurements.configuration_ids
    n_conf = int(ids.max()) + 1 if len(ids) else 0
    if n_conf <= n:
        return np.ones(len(ids), dtype=bool)
    chosen = np.random.default_rng(seed).choice(n_conf, size=n, replace=False)
    return np.isin(ids, chosen)


@dataclass(frozen=True)
class Candidate:
    """A way to calibrate: an error model with or without a prior, or the nominal kinematics.

    Attributes:
        error_model: ``"poe42"`` or ``"revolute"`` (ignored when ``nominal``).
        prior: the prior toward the nominal model, or None for plain least squares.
        nominal: no kinematic fit at all (the nominal model, frame and points fitted).
        compliance: with the joint-compliance block (:mod:`pincal.kinematics.compliance`).
    """

    error_model: str
    prior: Prior | None = None
    nominal: bool = False
    compliance: bool = False

    @property
    def key(self) -> str:
        """The calibration problem the candidate is fitted in: ``"poe42"`` or ``"poe42+compliance"``."""
        return self.error_model + ("+compliance" if self.compliance and not self.nominal else "")

    @property
    def name(self) -> str:
        """``"poe42"``, ``"revolute, prior 1 mm / 1 mrad, compliance"`` or ``"nominal"``."""
        if self.nominal:
            return "nominal"
        text = self.error_model
        if self.prior is not None:
            text += f", prior {self.prior.length_m * 1e3:g} mm / {self.prior.angle_rad * 1e3:g} mrad"
        return text + (", compliance" if self.compliance else "")


@dataclass(frozen=True)
class CandidateScore:
    """A candidate's cross-validated prediction error.

    Attributes:
        candidate: the candidate.
        cost_per_row: held-out weighted sum of squares per row (what is compared).
        rms_mm: RMS position error of the held-out rows [mm].
        rms_deg: RMS attitude error of the held-out rows [deg], or None for position-only data.
        configuration_costs: ``(C,)`` held-out weighted sum of squares of each configuration.
        effective_parameters: trace of the fit's hat matrix: the number of parameters the
            data effectively fit (the free ones for plain least squares, fewer with a prior).
    """

    candidate: Candidate
    cost_per_row: float
    rms_mm: float
    rms_deg: float | None
    configuration_costs: Array
    effective_parameters: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "candidate": self.candidate.name,
            "error_model": None if self.candidate.nominal else self.candidate.error_model,
            "compliance": self.candidate.compliance,
            "prior": None if self.candidate.prior is None else self.candidate.prior.to_dict(),
            "cost_per_row": self.cost_per_row,
            "rms_mm": self.rms_mm,
            "rms_deg": self.rms_deg,
            "effective_parameters": self.effective_parameters,
        }


@dataclass(frozen=True)
class Selection:
    """The outcome of :func:`select_model`.

    Attributes:
        scores: every candidate's cross-validated error, in the order tried.
        chosen: the candidate with the lowest held-out cost.
        n_folds: folds of configurations.
        n_configurations: configurations split into folds.
        sigmas: per problem key, the weighted-residual sigma of its plain fit (the prior's scale).
        solutions: per problem key, the whole parameter vector of its plain fit.
        sampled_from: the identification's configurations when the comparison ran on a seeded
            sample of them (large sets, :data:`MAX_CV_CONFIGURATIONS`), else None.
    """

    scores: tuple[CandidateScore, ...]
    chosen: Candidate
    n_folds: int
    n_configurations: int
    sigmas: dict[str, float] = field(default_factory=dict)
    solutions: dict[str, Array] = field(default_factory=dict)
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


def folds_by_configuration(measurements: MeasurementSet, k: int, seed: int = 0) -> list[Array]:
    """``k`` boolean masks of held-out rows; every configuration in exactly one, sizes within one."""
    ids = measurements.configuration_ids
    order = np.random.default_rng(seed).permutation(int(ids.max()) + 1)
    fold_of = np.empty_like(order)
    fold_of[order] = np.arange(len(order)) % k
    return [fold_of[ids] == f for f in range(k)]


@dataclass(frozen=True)
class _Linearised:
    """One error model's plain fit and its Jacobian there: what every candidate's folds start from."""

    fitted: FreeParameters
    q: Array  # the free parameters at the plain fit
    r: Array  # weighted residuals there
    J: Array  # their Jacobian
    A: Array  # J^T J
    g: Array  # J^T r

    @classmethod
    def at(cls, fitted: FreeParameters, q: Array, r: Array, J: Array) -> _Linearised:
        return cls(fitted, q, r, J, J.T @ J, J.T @ r)


def select_model(
    problems: dict[str, CalibrationProblem],
    starts: dict[str, Array],
    candidates: Sequence[Candidate],
    settings: LmSettings,
    *,
    k: int = 5,
    seed: int = 0,
    observability_tolerance: float | None = None,
    start_jacobians: dict[str, Array] | None = None,
    allow_nominal: bool = True,
) -> Selection:
    r"""Cross-validate the candidates and choose the one that predicts held-out configurations best.

    Every fit the comparison needs is one Gauss-Newton step from one of two linearisations per
    error model: its plain least-squares fit (for the plain and the prior candidates) and its
    start (for the nominal model, whose frame and points are refitted per fold). With the normal
    equations :math:`A = J^T J`, :math:`g = J^T r` and a fold's share :math:`A_f, g_f`, the fit
    without the fold under prior weights :math:`P` (zero for plain least squares) solves

    .. math:: (A - A_f + P)\,\delta = -(g - g_f) - P q_0,

    and the held-out rows are then predicted exactly (not linearly) at :math:`q_0 + \delta`. A
    candidate costs a few small linear solves and the held-out rows' forward kinematics, not
    ``k`` fits: linear in the number of poses.

    Args:
        problems: the calibration problem of each candidate's ``key``, on all rows.
        starts: per key, the start (nominal kinematics with frame and points fitted).
        candidates: what to compare.
        settings: Levenberg-Marquardt stopping rules (for the plain fits).
        k: folds (at most the number of configurations).
        seed: seed of the fold assignment.
        observability_tolerance: tolerance of the unobservable-parameter scan (None: keep all).
        start_jacobians: per key, the Jacobian at its start if already computed.
        allow_nominal: the nominal model may be chosen (else it is only scored).

    Returns:
        Every candidate's score and the chosen one.
    """
    first = next(iter(problems.values()))
    measurements = first.measurements
    n_conf = measurements.n_configurations
    k = max(2, min(k, n_conf))
    held_out = folds_by_configuration(measurements, k, seed)

    plain: dict[str, _Linearised] = {}
    at_start: dict[str, _Linearised] = {}
    sigmas: dict[str, float] = {}
    solutions: dict[str, Array] = {}
    for name, problem in problems.items():
        start = starts[name]
        known = (start_jacobians or {}).get(name)
        r0, J0 = problem.jacobian(start) if known is None else (problem.residuals(start), known)
        if observability_tolerance is None:
            mask = np.ones(problem.n_params, dtype=bool)
        else:
            mask = observable_parameters(problem, start, observability_tolerance, jacobian=J0)
        fitted = FreeParameters(problem, mask, start)
        res = levenberg_marquardt(fitted.jacobian, fitted.residuals, fitted.zero(), settings)
        plain[name] = _Linearised.at(fitted, res.x, res.residuals, res.jacobian)
        sigmas[name] = residual_sigma(res.cost, problem.n_residuals, fitted.n_params)
        solutions[name] = fitted.expand(res.x)
        # The nominal model: only the frame and reflector points move (kinematic columns dropped).
        frame_mask = mask.copy()
        frame_mask[problem.kinematic_block] = False
        frame_mask[problem.compliance_block] = False  # and rigid
        frame_only = FreeParameters(problem, frame_mask, start)
        at_start[name] = _Linearised.at(frame_only, frame_only.zero(), r0, J0[:, frame_only.index])

    scores = []
    for candidate in candidates:
        name = candidate.key
        lin = at_start[name] if candidate.nominal else plain[name]
        weights = np.zeros(lin.fitted.n_params)
        if candidate.prior is not None and not candidate.nominal:
            prior = PriorParameters(
                lin.fitted.problem, lin.fitted.free, lin.fitted.base, candidate.prior, max(sigmas[name], 1e-12)
            )
            weights[prior.prior_columns] = prior.prior_weights**2
        scores.append(_score(candidate, lin, weights, held_out))
    chosen = choose(scores, allow_nominal).candidate
    return Selection(
        scores=tuple(scores), chosen=chosen, n_folds=k, n_configurations=n_conf, sigmas=sigmas, solutions=solutions
    )


def _solve(H: Array, b: Array) -> Array:
    if not len(b):
        return np.zeros(0)
    return np.asarray(np.linalg.lstsq(H, b, rcond=None)[0], dtype=float)


def _score(candidate: Candidate, lin: _Linearised, prior_weights: Array, held_out: list[Array]) -> CandidateScore:
    """Held-out error of each fold's fit (one Gauss-Newton step from the linearisation ``lin``)."""
    fitted = lin.fitted
    problem = fitted.problem
    m = problem.residuals_per_row
    P = np.diag(prior_weights)
    pull = prior_weights * lin.q  # gradient of the prior term at q0 (zero error: the nominal model)
    configuration = np.asarray(problem.measurements.configuration_ids, dtype=int)
    per_configuration = np.zeros(int(configuration.max()) + 1)
    steps = []
    for test in held_out:
        rows = np.repeat(test, m)
        J_f, r_f = lin.J[rows], lin.r[rows]
        steps.append(_solve(lin.A - J_f.T @ J_f + P, -(lin.g - J_f.T @ r_f) - pull))
    # Every fold's estimate predicts every row in one batched pass; each row is scored by the
    # estimate of the fold that held it out.
    dp_k, dphi_k = problem.errors(fitted.expand(lin.q + np.array(steps)))
    fold_of = np.argmax(np.array(held_out), axis=0)
    every = np.arange(len(fold_of))
    dp = dp_k[fold_of, every]
    dphi = None if dphi_k is None else dphi_k[fold_of, every]
    w = problem.weigh(dp, dphi)
    np.add.at(per_configuration, configuration, np.sum(w**2, axis=1))
    pos_mm, ang_deg = per_pose_errors(dp, dphi)
    return CandidateScore(
        candidate=candidate,
        cost_per_row=float(np.sum(w**2)) / max(len(w), 1),
        rms_mm=float(np.sqrt(np.mean(pos_mm**2))),
        rms_deg=None if ang_deg is None else float(np.sqrt(np.mean(ang_deg**2))),
        configuration_costs=per_configuration,
        effective_parameters=_effective_parameters(lin.A, P),
    )


def _effective_parameters(A: Array, P: Array) -> float:
    r"""Trace of the hat matrix, :math:`\mathrm{tr}\,((A + P)^{-1} A)` (degrees of freedom of the fit)."""
    if A.shape[0] == 0:
        return 0.0
    return float(np.trace(np.linalg.lstsq(A + P, A, rcond=None)[0]))


def _one_standard_error(scores: Sequence[CandidateScore]) -> CandidateScore:
    """The simplest of ``scores`` whose cross-validated cost is within one standard error of the lowest.

    The "one-standard-error rule" (Hastie, Tibshirani, Friedman, The Elements of Statistical
    Learning, 2nd ed., section 7.10): the standard error is that of the mean per-configuration
    difference to the best candidate (a paired comparison over the same held-out poses); among
    the candidates within it, the one with the fewest effective parameters wins.
    """
    best = min(scores, key=lambda s: s.cost_per_row)
    n = len(best.configuration_costs)
    eligible = []
    for s in scores:
        diff = s.configuration_costs - best.configuration_costs
        se = float(np.std(diff, ddof=1) / np.sqrt(n)) if n > 1 else 0.0
        if diff.mean() <= se:
            eligible.append(s)
    return min(eligible, key=lambda s: (s.effective_parameters, s.cost_per_row))


def choose(scores: Sequence[CandidateScore], allow_nominal: bool = True) -> CandidateScore:
    """The candidate to calibrate with.

    Along each model's regularisation path (plain, then ever tighter priors, then the nominal
    model itself) the one-standard-error rule picks the strongest regularisation the data cannot
    tell from the best: a prior is loosened, and the nominal model left, only when held-out poses
    show that it pays. Between the geometric models' picks the lower cross-validated cost wins;
    the compliance block is added only when its pick beats that by more than
    :data:`COMPLIANCE_STANDARD_ERRORS` standard errors (a non-geometric effect must show itself
    clearly in held-out poses: on the simulated stress cases a real compliance showed 3.3-5.4
    standard errors, a spurious one up to 1.4; on the IRB 120, 3.0 and 3.2). Chosen from measurement (docs/method.md,
    "A default that generalises"): on 14 simulated sparse, noisy, compliant, other-region and
    other-day campaigns, never worse than the registered nominal model on validation; plain
    minimum-CV choices were up to 13 % worse. With ``allow_nominal=False`` (the user fixed the
    error model and the prior) the nominal model is scored but never chosen.
    """
    nominal = [s for s in scores if s.candidate.nominal] if allow_nominal else []
    picks: dict[bool, list[CandidateScore]] = {False: [], True: []}
    for key in dict.fromkeys(s.candidate.key for s in scores if not s.candidate.nominal):
        path = [s for s in scores if s.candidate.key == key and not s.candidate.nominal] + nominal
        pick = _one_standard_error(path)
        picks[pick.candidate.compliance].append(pick)
    if not picks[False] and not picks[True]:
        return nominal[0]
    rigid = min(picks[False] or nominal or picks[True], key=lambda s: s.cost_per_row)
    if not picks[True]:
        return rigid
    compliant = min(picks[True], key=lambda s: s.cost_per_row)
    diff = rigid.configuration_costs - compliant.configuration_costs
    se = float(np.std(diff, ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0
    return compliant if diff.mean() > COMPLIANCE_STANDARD_ERRORS * se else rigid


def default_candidates(
    error_models: Sequence[str], priors: Sequence[Prior | None], compliance: Sequence[bool] = (False,)
) -> list[Candidate]:
    """Every error model with every prior (None: plain), with and without compliance, then the nominal model."""
    out = [Candidate(em, prior, compliance=c) for c in compliance for em in error_models for prior in priors]
    return out + [Candidate(error_models[0], None, nominal=True)]


def problems_for(
    base_problem: CalibrationProblem, candidates: Sequence[Candidate], start: Array
) -> tuple[dict[str, CalibrationProblem], dict[str, Array]]:
    """The problem of each candidate's ``key``, and each one's start (same frame and points, zero kinematics).

    Args:
        base_problem: the problem the start belongs to (its compliance block, if any, is the one
            the compliant candidates get).
        candidates: the candidates.
        start: the base problem's start (nominal kinematics, frame and points fitted).
    """
    problems, starts = {}, {}
    frame_and_points = start[base_problem.n_kinematic : base_problem.compliance_block.start]
    for candidate in candidates:
        key = candidate.key
        if key in problems:
            continue
        compliance = base_problem.compliance if candidate.compliance and not candidate.nominal else None
        if key == base_problem.error_model.name + ("+compliance" if base_problem.compliance is not None else ""):
            problem = base_problem
        else:
            problem = CalibrationProblem(
                make_error_model(candidate.error_model, base_problem.error_model.nominal),
                base_problem.measurements,
                base_problem.weighting,
                base_problem.tool_points,
                base_problem.estimate_points,
                base_problem.tracker0,
                base_problem.target_labels,
                compliance=compliance,
            )
        problems[key] = problem
        n_c = problem.n_params - problem.compliance_block.start
        starts[key] = np.concatenate([np.zeros(problem.n_kinematic), frame_and_points, np.zeros(n_c)])
    return problems, starts
