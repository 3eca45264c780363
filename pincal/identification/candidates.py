r"""The ways to calibrate a calibration compares, and each one's fit on every identification row.

A :class:`Candidate` is an error model with or without a prior toward the nominal model, rigid
or with the joint-compliance block, or the nominal kinematics themselves (only the measurement
kind's nuisance parameters fitted). Candidates that share an error model and a compliance block
share a *problem* (:class:`CandidateProblem`: its parameters, start and observable mask).

:func:`fit_candidates` fits every candidate of one problem along its regularisation path: plain
least squares from the start, then the priors from the tightest to the widest, each
Levenberg-Marquardt run started from whichever fit already made (the start, plain, the previous
prior) has the lowest cost under its own prior (a known residual and Jacobian there, so no
evaluation is repeated). Each :class:`CandidateFit` keeps the residuals and Jacobian at its own
solution: what its cross-validation folds start from (:mod:`pincal.identification.cross_validation`).

A prior's scale is the weighted-residual sigma of the plain fit,
:math:`\hat\sigma = \sqrt{|r|^2/(m - n)}`, never below the settings' floor
(:attr:`~pincal.identification.settings.CalibrationSettings.residual_sigma_floor`): an exact fit
says nothing of the noise.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pincal.identification.identifiability import FreeParameters
from pincal.identification.lm import LmResult, LmSettings, levenberg_marquardt
from pincal.identification.prior import Prior, PriorParameters, residual_sigma
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.lie import Array

#: A Gauss-Newton step (or a fold's step) whose exact cost differs from its linear model by more
#: than this fraction is not trusted: Levenberg-Marquardt takes over.
LINEARITY_TOLERANCE = 1e-3
#: ``LmResult.reason`` of a fit made by one Gauss-Newton step (:func:`gauss_newton_fit`).
GAUSS_NEWTON = "one Gauss-Newton step (linear)"


@dataclass(frozen=True)
class Candidate:
    """A way to calibrate: an error model with or without a prior, or the nominal kinematics.

    Attributes:
        error_model: ``"poe42"`` or ``"revolute"`` (ignored when ``nominal``).
        prior: the prior toward the nominal model, or None for plain least squares.
        nominal: no kinematic fit at all (the nominal model, the kind's nuisance parameters fitted).
        compliance: with the joint-compliance block (:mod:`pincal.kinematics.compliance`).
    """

    error_model: str
    prior: Prior | None = None
    nominal: bool = False
    compliance: bool = False

    @property
    def key(self) -> str:
        """The problem the candidate is fitted in: ``"poe42"`` or ``"poe42+compliance"``."""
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

    @property
    def urdf_exact(self) -> bool:
        """A URDF holds the candidate's model exactly (a rigid revolute fit, or the nominal model)."""
        return self.nominal or (self.error_model == "revolute" and not self.compliance)


@dataclass(frozen=True, eq=False)
class CandidateProblem:
    """The problem a group of candidates is fitted in.

    Attributes:
        problem: the calibration problem (error model, kind, compliance block) on the identification rows.
        start: its start (kinematic errors zero, the registered nuisance parameters, rigid).
        observable: mask of the parameters the rows can identify (scanned at ``point``).
        jacobian: the problem's Jacobian at ``point``.
        point: where the Jacobian and the scan were taken: the start, or a fit already made
            that a block is tried on (None: the start).
        residuals_at_point: the weighted residuals there (None: not computed yet).
    """

    problem: CalibrationProblem
    start: Array
    observable: Array
    jacobian: Array
    point: Array | None = None
    residuals_at_point: Array | None = None

    @property
    def at_start(self) -> bool:
        """The Jacobian and the scan are the start's."""
        return self.point is None

    @property
    def residuals_at_start(self) -> Array:
        """The weighted residuals at the start."""
        if self.at_start and self.residuals_at_point is not None:
            return self.residuals_at_point
        return self.problem.residuals(self.start)


@dataclass(frozen=True, eq=False)
class CandidateFit:
    """A candidate fitted on every identification row, and its linearisation at the solution.

    Attributes:
        candidate: the candidate.
        free: the parameterisation (a :class:`PriorParameters` for a prior).
        plain: the same free parameters without prior rows.
        q: the free parameters at the solution.
        residuals: ``(R,)`` weighted data residuals at ``q`` (no prior rows).
        jacobian: ``(R, n_free)`` their Jacobian.
        lm: the Levenberg-Marquardt run (None for the nominal model, which only refits nothing).
        sigma: the residual sigma the prior was scaled by (None without a prior).
    """

    candidate: Candidate
    free: FreeParameters
    plain: FreeParameters
    q: Array
    residuals: Array
    jacobian: Array
    lm: LmResult | None
    sigma: float | None = None

    @property
    def problem(self) -> CalibrationProblem:
        """The candidate's calibration problem."""
        return self.free.problem

    @property
    def prior_weights(self) -> Array:
        """``(n_free,)`` weight of each free parameter's prior row (0 without one)."""
        w = np.zeros(self.free.n_params)
        if isinstance(self.free, PriorParameters):
            w[self.free.prior_columns] = self.free.prior_weights
        return w

    @property
    def parameters(self) -> Array:
        """The whole parameter vector of the solution."""
        return self.free.expand(self.q)


def strength(prior: Prior) -> tuple[float, float]:
    """Sort key of priors from the tightest (smallest standard deviations) to the widest."""
    return (prior.length_m, prior.angle_rad)


def fit_candidates(
    cp: CandidateProblem,
    candidates: Sequence[Candidate],
    settings: LmSettings,
    sigma_floor: float,
    *,
    sigma: float | None = None,
    start_from: Array | None = None,
) -> dict[Candidate, CandidateFit]:
    """Fit every candidate of one problem (module docstring): plain, then priors tightest first; the nominal model.

    Args:
        cp: the problem, its start and its observable parameters.
        candidates: candidates of this problem (and the nominal model, if wanted).
        settings: Levenberg-Marquardt stopping rules.
        sigma_floor: the smallest residual sigma a prior is scaled by (weighted units).
        sigma: the priors' residual sigma when already known (then no plain fit is made unless
            a plain candidate is asked for).
        start_from: a whole parameter vector to start from as well (e.g. the same candidate
            fitted rigid or on a sample; a shorter vector is padded with zeros: compliance last).

    Returns:
        The fit of each candidate.
    """
    problem = cp.problem
    plain = FreeParameters(problem, cp.observable, cp.start)
    fits: dict[Candidate, CandidateFit] = {}
    for candidate in candidates:
        if candidate.nominal:
            fits[candidate] = nominal_fit(candidate, cp, cp.residuals_at_start)
    fitted = [c for c in candidates if not c.nominal]
    if not fitted:
        return fits
    # Known (q, data residuals, data Jacobian): where each LM run may start without an evaluation.
    if cp.at_start:
        known: list[tuple[Array, Array, Array]] = [(plain.zero(), cp.residuals_at_start, cp.jacobian[:, plain.index])]
    else:
        assert cp.point is not None
        r_point = cp.residuals_at_point if cp.residuals_at_point is not None else problem.residuals(cp.point)
        known = [(plain.reduce(cp.point), r_point, cp.jacobian[:, plain.index])]
    if start_from is not None:
        p = cp.start.copy()
        n = min(len(start_from), problem.n_params)
        p[:n] = start_from[:n]
        q_from = plain.reduce(p)
        known.append((q_from, *plain.jacobian(q_from)))
    if sigma is None or any(c.prior is None for c in fitted):
        q0, r_start, J_start = min(known, key=lambda k: float(k[1] @ k[1]))
        # From a fit already made (a block tried on it) one Gauss-Newton step may do; from the start, LM.
        step = (
            None if not np.any(q0) else gauss_newton_fit(Candidate("", None), plain, plain, q0, r_start, J_start, None)
        )
        if step is not None:
            res = step.lm
            assert res is not None
        else:
            res = levenberg_marquardt(plain.jacobian, plain.residuals, q0, settings, at_start=(r_start, J_start))
        known.append((res.x, res.residuals, res.jacobian))
        if sigma is None:
            sigma = max(residual_sigma(res.cost, problem.n_residuals, plain.n_params), sigma_floor)
        for candidate in fitted:
            if candidate.prior is None:
                fits[candidate] = CandidateFit(candidate, plain, plain, res.x, res.residuals, res.jacobian, res)
    n_data = problem.n_residuals
    for candidate in sorted((c for c in fitted if c.prior is not None), key=lambda c: strength(c.prior)):  # type: ignore[arg-type]
        assert candidate.prior is not None
        free = PriorParameters(problem, cp.observable, cp.start, candidate.prior, sigma)
        # Start from the known point of lowest cost under this prior (no new evaluation).
        costs = [float(r @ r) + float(np.sum(free.prior_residuals(q) ** 2)) for q, r, _ in known]
        q0, r_start, J_start = known[int(np.argmin(costs))]
        fit = gauss_newton_fit(candidate, free, plain, q0, r_start, J_start, sigma)
        if fit is None:  # not linear enough there: Levenberg-Marquardt
            at_start = free.augment(q0, r_start, J_start)
            run = levenberg_marquardt(free.jacobian, free.residuals, q0, settings, at_start=at_start)
            fit = CandidateFit(candidate, free, plain, run.x, run.residuals[:n_data], run.jacobian[:n_data], run, sigma)
        fits[candidate] = fit
        known.append((fit.q, fit.residuals, fit.jacobian))
    return fits


def gauss_newton_fit(
    candidate: Candidate,
    free: FreeParameters,
    plain: FreeParameters,
    q0: Array,
    r0: Array,
    J0: Array,
    sigma: float | None,
) -> CandidateFit | None:
    r"""One Gauss-Newton step of a candidate's problem from a known linearisation, if the residuals are linear there.

    With the prior weights :math:`W` (zero without a prior), the step solves
    :math:`(J^T J + W^2)\,\delta = -(J^T r + W^2 q_0)`: the exact optimum when the residuals
    are linear in the parameters. It is kept when the residuals' exact cost at
    :math:`q_0 + \delta` is within :data:`LINEARITY_TOLERANCE` of the linear model's (one
    residual evaluation instead of a Levenberg-Marquardt run, which would only confirm it);
    else None. The fit's Jacobian is the one at :math:`q_0`.
    """
    start = time.perf_counter()
    w = np.zeros(free.n_params)
    if isinstance(free, PriorParameters):
        w[free.prior_columns] = free.prior_weights
    H = J0.T @ J0
    H[np.diag_indices_from(H)] += w * w
    delta = solve_normal(H, -(J0.T @ r0 + w * w * q0))
    q1 = q0 + delta
    r1 = plain.residuals(q1)
    predicted = float(np.sum((r0 + J0 @ delta) ** 2))
    actual = float(r1 @ r1)
    prior_cost = float(np.sum((w * q1) ** 2))
    if abs(actual - predicted) > LINEARITY_TOLERANCE * max(actual + prior_cost, 1e-300):
        return None
    r_aug, J_aug = free.augment(q1, r1, J0) if isinstance(free, PriorParameters) else (r1, J0)
    run = LmResult(
        x=q1,
        cost=actual + prior_cost,
        history=np.array([float(r0 @ r0) + float(np.sum((w * q0) ** 2)), actual + prior_cost]),
        n_iterations=1,
        n_jacobians=0,
        n_residuals=1,
        reason=GAUSS_NEWTON,
        jacobian=J_aug,
        residuals=r_aug,
        wall_time_s=time.perf_counter() - start,
    )
    return CandidateFit(candidate, free, plain, q1, r1, J0, run, sigma)


def polished(fit: CandidateFit, settings: LmSettings) -> CandidateFit:
    """A fit made by a Gauss-Newton step, refined by Levenberg-Marquardt with the Jacobian at its own solution.

    The chosen candidate's fit is the result's LM probe: it ends where Levenberg-Marquardt stops.
    """
    if fit.lm is None or fit.lm.reason != GAUSS_NEWTON:
        return fit
    run = levenberg_marquardt(fit.free.jacobian, fit.free.residuals, fit.q, settings)
    n_data = fit.problem.n_residuals
    return CandidateFit(
        fit.candidate, fit.free, fit.plain, run.x, run.residuals[:n_data], run.jacobian[:n_data], run, fit.sigma
    )


def solve_normal(H: Array, b: Array) -> Array:
    """``H x = b`` for a symmetric positive (semi-)definite ``H``: Cholesky, least squares where it fails."""
    if not len(b):
        return np.zeros(0)
    try:
        L = np.linalg.cholesky(H)
        return np.asarray(np.linalg.solve(L.T, np.linalg.solve(L, b)), dtype=float)
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.lstsq(H, b, rcond=None)[0], dtype=float)


def solve_normal_batched(H: Array, b: Array) -> Array:
    """:func:`solve_normal` of ``(K, B, B)`` systems ``H`` and ``(K, B)`` right-hand sides: one Cholesky call for all.

    Where a Cholesky factorisation fails, every system is solved by :func:`solve_normal` (the same answers).
    """
    if not b.shape[-1]:
        return np.zeros(b.shape)
    try:
        L = np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return np.array([solve_normal(Hk, bk) for Hk, bk in zip(H, b, strict=True)])
    y = np.linalg.solve(L, b[..., None])
    return np.asarray(np.linalg.solve(np.swapaxes(L, -1, -2), y)[..., 0], dtype=float)


def nominal_fit(candidate: Candidate, cp: CandidateProblem, r0: Array) -> CandidateFit:
    """The nominal model: kinematics and compliance fixed at zero, the nuisance free (fitted at the start already)."""
    problem = cp.problem
    mask = cp.observable.copy()
    mask[problem.kinematic_block] = False
    mask[problem.compliance_block] = False
    free = FreeParameters(problem, mask, cp.start)
    J = cp.jacobian if cp.at_start else problem.jacobian(cp.start)[1]
    return CandidateFit(candidate, free, free, free.zero(), r0, J[:, free.index], None)
