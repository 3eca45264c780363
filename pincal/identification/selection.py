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
from dataclasses import dataclass

import numpy as np

from ..error_model import make_error_model
from ..identifiability import FreeParameters, observable_parameters
from ..lie import Array
from ..measurements import MeasurementSet
from ..metrics import per_pose_errors
from ..residuals import CalibrationProblem
from .lm import LmSettings, levenberg_marquardt
from .prior import Prior, PriorParameters, residual_sigma

#: Fewer configurations than this and no cross-validation is run (the folds would be too small).
MIN_CONFIGURATIONS_FOR_CV = 8


@dataclass(frozen=True)
class Candidate:
    """A way to calibrate: an error model with or without a prior, or the nominal kinematics.

    Attributes:
        error_model: ``"poe42"`` or ``"revolute"`` (ignored when ``nominal``).
        prior: the prior toward the nominal model, or None for plain least squares.
        nominal: no kinematic fit at all (the nominal model, frame and points fitted).
    """

    error_model: str
    prior: Prior | None = None
    nominal: bool = False

    @property
    def name(self) -> str:
        """``"poe42"``, ``"revolute, prior 1 mm / 1 mrad"`` or ``"nominal"``."""
        if self.nominal:
            return "nominal"
        if self.prior is None:
            return self.error_model
        return f"{self.error_model}, prior {self.prior.length_m * 1e3:g} mm / {self.prior.angle_rad * 1e3:g} mrad"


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
    """

    scores: tuple[CandidateScore, ...]
    chosen: Candidate
    n_folds: int
    n_configurations: int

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
                f"{self.n_folds}-fold cross-validation by configuration ({self.n_configurations} configurations): "
                "each candidate fitted on the other folds predicts the held-out rows"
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
        problems: the calibration problem of each error model named by a candidate, on all rows.
        starts: per error model, the start (nominal kinematics with frame and points fitted).
        candidates: what to compare.
        settings: Levenberg-Marquardt stopping rules (for the plain fits).
        k: folds (at most the number of configurations).
        seed: seed of the fold assignment.
        observability_tolerance: tolerance of the unobservable-parameter scan (None: keep all).
        start_jacobians: per error model, the Jacobian at its start if already computed.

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
        # The nominal model: only the frame and reflector points move (kinematic columns dropped).
        frame_mask = mask.copy()
        frame_mask[problem.kinematic_block] = False
        frame_mask[problem.compliance_block] = False  # and rigid
        frame_only = FreeParameters(problem, frame_mask, start)
        at_start[name] = _Linearised.at(frame_only, frame_only.zero(), r0, J0[:, frame_only.index])

    scores = []
    for candidate in candidates:
        name = candidate.error_model
        lin = at_start[name] if candidate.nominal else plain[name]
        weights = np.zeros(lin.fitted.n_params)
        if candidate.prior is not None and not candidate.nominal:
            prior = PriorParameters(
                lin.fitted.problem, lin.fitted.free, lin.fitted.base, candidate.prior, max(sigmas[name], 1e-12)
            )
            weights[prior.prior_columns] = prior.prior_weights**2
        scores.append(_score(candidate, lin, weights, held_out))
    return Selection(scores=tuple(scores), chosen=choose(scores).candidate, n_folds=k, n_configurations=n_conf)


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
    configuration = problem.measurements.configuration_ids
    per_configuration = np.zeros(int(configuration.max()) + 1)
    cost, n_rows, dp_all, dphi_all = 0.0, 0, [], []
    for test in held_out:
        rows = np.repeat(test, m)
        J_f, r_f = lin.J[rows], lin.r[rows]
        step = _solve(lin.A - J_f.T @ J_f + P, -(lin.g - J_f.T @ r_f) - pull)
        p = fitted.expand(lin.q + step)
        check = problem.with_measurements(problem.measurements.subset(test))
        dp, dphi = check.errors(p)
        w = check.weighted_errors(p)
        np.add.at(per_configuration, configuration[test], np.sum(w**2, axis=1))
        cost += float(np.sum(w**2))
        n_rows += len(w)
        dp_all.append(dp)
        if dphi is not None:
            dphi_all.append(dphi)
    pos_mm, ang_deg = per_pose_errors(np.vstack(dp_all), np.vstack(dphi_all) if dphi_all else None)
    return CandidateScore(
        candidate=candidate,
        cost_per_row=cost / max(n_rows, 1),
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


def choose(scores: Sequence[CandidateScore]) -> CandidateScore:
    """The candidate to calibrate with.

    Along each error model's regularisation path (plain, then ever tighter priors, then the
    nominal model itself) the one-standard-error rule picks the strongest regularisation the
    data cannot tell from the best: a prior is loosened, and the nominal model left, only when
    held-out poses show that it pays. Between the error models' picks, the lower cross-validated
    cost wins. Chosen from measurement (README, "A default that generalises"): on 14 simulated
    sparse, noisy, compliant, other-region and other-day campaigns, never worse than the
    registered nominal model on validation; plain minimum-CV choices were up to 13 % worse.
    """
    nominal = [s for s in scores if s.candidate.nominal]
    picks = []
    for name in dict.fromkeys(s.candidate.error_model for s in scores if not s.candidate.nominal):
        path = [s for s in scores if s.candidate.error_model == name and not s.candidate.nominal] + nominal
        picks.append(_one_standard_error(path))
    if not picks:
        return nominal[0]
    return min(picks, key=lambda s: s.cost_per_row)


def default_candidates(error_models: Sequence[str], priors: Sequence[Prior | None]) -> list[Candidate]:
    """Every error model with every prior (None: plain), then the nominal model."""
    out = [Candidate(em, prior) for em in error_models for prior in priors]
    return out + [Candidate(error_models[0], None, nominal=True)]


def problems_for(
    base_problem: CalibrationProblem, error_models: Sequence[str], start: Array
) -> tuple[dict[str, CalibrationProblem], dict[str, Array]]:
    """The same problem under each error model, and each one's start (same frame and points, zero kinematics)."""
    problems, starts = {}, {}
    extra = start[base_problem.n_kinematic :]
    for name in error_models:
        if name == base_problem.error_model.name:
            problem = base_problem
        else:
            problem = CalibrationProblem(
                make_error_model(name, base_problem.error_model.nominal),
                base_problem.measurements,
                base_problem.weighting,
                base_problem.tool_points,
                base_problem.estimate_points,
                base_problem.tracker0,
                base_problem.target_labels,
                compliance=base_problem.compliance,
            )
        problems[name] = problem
        starts[name] = np.concatenate([np.zeros(problem.n_kinematic), extra])
    return problems, starts
