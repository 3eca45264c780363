r"""k-fold cross-validation of a candidate fit by configuration, from the candidate's own solution.

The question a calibration must answer on real data is not "which model fits these rows best"
(the richest always does) but "which model predicts poses it has not seen". The identification
items are split into ``k`` folds by *configuration*: the rows of one pose (one per reflector)
share their joint values, and items that read one configuration (or, for a ball bar, either of
its two) are held out together, so that a held-out configuration is a truly new pose.

Each candidate's fold fits start from its own fit on every row (its prior, its compliance
block; :mod:`pincal.identification.candidates`): with the normal equations
:math:`A = J^T J`, :math:`g = J^T r` at its solution :math:`q_c`, a fold's share
:math:`A_f, g_f` and the prior weights :math:`P` (zero for plain least squares), the fit without
the fold is the Gauss-Newton step

.. math:: (A - A_f + P)\,\delta = -(g - g_f) - P q_c,

and the held-out rows are then predicted exactly (not linearly) at :math:`q_c + \delta`. The same
evaluation gives the training rows' exact cost; where it differs from the step's quadratic
model by more than :data:`LINEARITY_TOLERANCE` (the fold moves the solution into the
non-linear range: few poses, a weakly held direction), the fold is refitted by
Levenberg-Marquardt on its training rows from there. A candidate costs a few small linear solves
and one batched evaluation of its ``k`` estimates: linear in the number of poses.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pincal.identification.candidates import LINEARITY_TOLERANCE, Candidate, CandidateFit, solve_normal_batched
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.lie import Array

#: Fewer configurations than this and no cross-validation is run (the folds would be too small).
MIN_CONFIGURATIONS_FOR_CV = 8


@dataclass(frozen=True, eq=False)
class CandidateScore:
    """A candidate's cross-validated prediction error.

    Attributes:
        candidate: the candidate.
        cost_per_row: held-out weighted sum of squares per item (what is compared).
        rms_mm: RMS position error of the held-out items [mm].
        rms_deg: RMS attitude error of the held-out items [deg], or None without attitudes.
        configuration_costs: ``(C,)`` held-out weighted sum of squares of each group of items
            (a configuration with every item that reads it).
        effective_parameters: trace of the fit's hat matrix: the number of parameters the
            data effectively fit (the free ones for plain least squares, fewer with a prior).
        n_refitted: folds refitted by Levenberg-Marquardt (non-linear range).
    """

    candidate: Candidate
    cost_per_row: float
    rms_mm: float
    rms_deg: float | None
    configuration_costs: Array
    effective_parameters: float
    n_refitted: int = 0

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
            "folds_refitted": self.n_refitted,
        }


def item_groups(problem: CalibrationProblem) -> np.ndarray:
    """``(M,)`` group of each item: items that read a common configuration share a group, numbered 0, 1, ..."""
    ids = problem.measurements.configuration_ids
    item_rows = problem.kind.layout.item_rows
    configurations = ids[item_rows]  # (M, r)
    n_conf = int(ids.max()) + 1 if len(ids) else 0
    parent = np.arange(n_conf)

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = int(parent[a])
        return a

    for m in range(configurations.shape[0] if configurations.shape[1] > 1 else 0):  # union-find over an item's rows
        a = root(int(configurations[m, 0]))
        for c in configurations[m, 1:]:
            b = root(int(c))
            if a != b:
                parent[b] = a
    roots = np.array([root(int(c)) for c in configurations[:, 0]], dtype=int)
    _, groups = np.unique(roots, return_inverse=True)
    return groups.astype(int)


def folds_of_groups(groups: np.ndarray, k: int, seed: int = 0) -> list[np.ndarray]:
    """``k`` boolean masks of held-out items; every group in exactly one fold, fold sizes (in groups) within one."""
    n_groups = int(groups.max()) + 1 if len(groups) else 0
    order = np.random.default_rng(seed).permutation(n_groups)
    fold_of = np.empty_like(order)
    fold_of[order] = np.arange(len(order)) % k
    return [fold_of[groups] == f for f in range(k)]


def cross_validate(
    fit: CandidateFit, held_out: list[np.ndarray], groups: np.ndarray, settings: LmSettings
) -> CandidateScore:
    """The held-out error of each fold's fit of one candidate (module docstring).

    Args:
        fit: the candidate's fit on every identification row.
        held_out: per fold, the boolean mask of held-out items.
        groups: ``(M,)`` group of each item (for the per-group costs).
        settings: Levenberg-Marquardt stopping rules of the refits.
    """
    return cross_validate_all([fit], held_out, groups, settings)[0]


def cross_validate_all(
    fits: list[CandidateFit], held_out: list[np.ndarray], groups: np.ndarray, settings: LmSettings
) -> list[CandidateScore]:
    """:func:`cross_validate` of several candidates of one problem, their fold estimates evaluated in one pass.

    Candidates whose fits share a Jacobian (Gauss-Newton steps from one linearisation) share its
    per-fold normal equations too.
    """
    if not fits:
        return []
    problem = fits[0].problem
    layout = problem.kind.layout
    component_masks = [mask[layout.component_item] for mask in held_out]
    normals: dict[int, tuple[Array, list[Array], list[Array]]] = {}
    all_estimates, plans = [], []
    for fit in fits:
        J = fit.jacobian
        if id(J) not in normals:  # the fold Gram matrices of this Jacobian (and its held-out rows)
            held_J = [J[comp] for comp in component_masks]
            normals[id(J)] = (J.T @ J, [Jc.T @ Jc for Jc in held_J], held_J)
        A, folds_A, held_J = normals[id(J)]
        r, q, w = fit.residuals, fit.q, fit.prior_weights
        P = w * w
        g = J.T @ r
        H = A[None] - np.array(folds_A)  # (k, B, B): each fold's training rows' normal matrix
        diagonal = np.arange(len(A))
        H[:, diagonal, diagonal] += P
        b = np.array([-(g - Jc.T @ r[comp]) - P * q for comp, Jc in zip(component_masks, held_J, strict=True)])
        estimates = q + solve_normal_batched(H, b).reshape(len(held_out), -1)
        plans.append((fit, estimates, A, P))
        all_estimates.append(fit.free.expand(estimates))
    squares_all, position_all, angle_all = _item_squares(problem, np.concatenate(all_estimates))
    k = len(held_out)
    return [
        _score(
            fit,
            estimates,
            A,
            P,
            squares_all[i * k : (i + 1) * k],
            position_all[i * k : (i + 1) * k],
            None if angle_all is None else angle_all[i * k : (i + 1) * k],
            component_masks,
            held_out,
            groups,
            settings,
        )
        for i, (fit, estimates, A, P) in enumerate(plans)
    ]


def _item_squares(problem: CalibrationProblem, p: Array) -> tuple[Array, Array, Array | None]:
    """Squared weighted norm of every item, its position error [m] and attitude angle [rad], ``(..., M)``."""
    s_p, s_phi = problem.weighting.scales
    position, angle = problem.error_norms(p)
    squares = (s_p * position) ** 2 if angle is None else (s_p * position) ** 2 + (s_phi * angle) ** 2
    return squares * problem.kind.layout.item_weights**2, position, angle


def _score(
    fit: CandidateFit,
    estimates: Array,
    A: Array,
    P: Array,
    squares: Array,
    position: Array,
    angle: Array | None,
    component_masks: list[np.ndarray],
    held_out: list[np.ndarray],
    groups: np.ndarray,
    settings: LmSettings,
) -> CandidateScore:
    """One candidate's score from its fold estimates evaluated (refitting the folds outside the linear range)."""
    problem = fit.problem
    layout = problem.kind.layout
    r, J, q, w = fit.residuals, fit.jacobian, fit.q, fit.prior_weights
    squares, position = squares.copy(), position.copy()
    angle = None if angle is None else angle.copy()
    n_refitted = 0
    for f, (comp, items) in enumerate(zip(component_masks, held_out, strict=True)):
        train = ~comp
        delta = estimates[f] - q
        linear = r + J @ delta  # every row's linearised residual (no copy of the training rows' Jacobian)
        predicted = float(np.sum(linear[train] ** 2))
        actual = float(squares[f, ~items].sum())
        if abs(actual - predicted) > LINEARITY_TOLERANCE * max(actual + float(np.sum((w * estimates[f]) ** 2)), 1e-300):
            estimates[f] = _refit(fit, train, estimates[f], settings)
            sq, pos, ang = _item_squares(problem, fit.free.expand(estimates[f]))
            squares[f], position[f] = sq, pos
            if angle is not None and ang is not None:
                angle[f] = ang
            n_refitted += 1
    fold_of_item = np.argmax(np.array(held_out), axis=0)
    items = np.arange(layout.n_items)
    item_costs = squares[fold_of_item, items]
    pos_mm = position[fold_of_item, items] * 1e3
    ang_deg = None if angle is None else np.degrees(angle[fold_of_item, items])
    return CandidateScore(
        candidate=fit.candidate,
        cost_per_row=float(item_costs.sum()) / max(layout.n_items, 1),
        rms_mm=float(np.sqrt(np.mean(pos_mm**2))),
        rms_deg=None if ang_deg is None else float(np.sqrt(np.mean(ang_deg**2))),
        configuration_costs=np.bincount(groups, weights=item_costs, minlength=int(groups.max()) + 1).astype(float),
        effective_parameters=effective_parameters(A, P),
        n_refitted=n_refitted,
    )


#: A fold's refit stops when an accepted step lowers its cost by less than this fraction (LM's
#: ``ftol`` for the refits, not the fits'). On an ill-conditioned plain fit LM otherwise crawls
#: along a flat valley for tens of iterations more; the scores stay within 0.34 % of exact
#: refits (tests/test_cross_validation.py), as with ``ftol`` 1e-10, and the SIMULATED
#: TIAGo-like calibration takes 0.80 s instead of 0.95 s.
REFIT_FTOL = 1e-6


def _refit(fit: CandidateFit, train: np.ndarray, x0: Array, settings: LmSettings) -> Array:
    """Levenberg-Marquardt on the training components only (with the candidate's prior rows), from ``x0``."""
    w = fit.prior_weights
    prior_rows = np.flatnonzero(w)
    Jp = np.zeros((len(prior_rows), len(w)))
    Jp[np.arange(len(prior_rows)), prior_rows] = w[prior_rows]

    def residuals(x: Array) -> Array:
        return np.concatenate([fit.plain.residuals(x)[train], w[prior_rows] * x[prior_rows]])

    def jacobian(x: Array) -> tuple[Array, Array]:
        r, J = fit.plain.jacobian(x)
        return np.concatenate([r[train], w[prior_rows] * x[prior_rows]]), np.vstack([J[train], Jp])

    return levenberg_marquardt(
        jacobian, residuals, x0, dataclasses.replace(settings, ftol=max(settings.ftol, REFIT_FTOL))
    ).x


def effective_parameters(A: Array, P: Array) -> float:
    r"""Trace of the hat matrix, :math:`\mathrm{tr}\,((A + P)^{-1} A)` (degrees of freedom of the fit)."""
    if A.shape[0] == 0:
        return 0.0
    H = A.copy()
    H[np.diag_indices_from(H)] += P
    try:
        return float(np.trace(np.linalg.solve(H, A)))
    except np.linalg.LinAlgError:  # singular (a parameter no row and no prior holds)
        return float(np.trace(np.linalg.lstsq(H, A, rcond=None)[0]))
