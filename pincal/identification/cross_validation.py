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

from dataclasses import dataclass

import numpy as np

from pincal.identification.candidates import LINEARITY_TOLERANCE, Candidate, CandidateFit, solve_normal
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.metrics import per_pose_errors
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


def item_groups(problem: CalibrationProblem) -> Array:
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


def folds_of_groups(groups: Array, k: int, seed: int = 0) -> list[Array]:
    """``k`` boolean masks of held-out items; every group in exactly one fold, fold sizes (in groups) within one."""
    n_groups = int(groups.max()) + 1 if len(groups) else 0
    order = np.random.default_rng(seed).permutation(n_groups)
    fold_of = np.empty_like(order)
    fold_of[order] = np.arange(len(order)) % k
    return [fold_of[groups] == f for f in range(k)]


def cross_validate(fit: CandidateFit, held_out: list[Array], groups: Array, settings: LmSettings) -> CandidateScore:
    """The held-out error of each fold's fit of one candidate (module docstring).

    Args:
        fit: the candidate's fit on every identification row.
        held_out: per fold, the boolean mask of held-out items.
        groups: ``(M,)`` group of each item (for the per-group costs).
        settings: Levenberg-Marquardt stopping rules of the refits.
    """
    problem = fit.problem
    layout = problem.kind.layout
    component_item = layout.component_item
    r, J, q = fit.residuals, fit.jacobian, fit.q
    w = fit.prior_weights
    P = w * w
    A, g = J.T @ J, J.T @ r
    steps = []
    component_masks = [mask[component_item] for mask in held_out]
    for comp in component_masks:
        J_f, r_f = J[comp], r[comp]
        H = A - J_f.T @ J_f
        H[np.diag_indices_from(H)] += P
        steps.append(solve_normal(H, -(g - J_f.T @ r_f) - P * q))
    estimates = q + np.array(steps).reshape(len(held_out), -1)
    weighted, dp, dphi = problem.evaluate(fit.free.expand(estimates))
    n_refitted = 0
    for f, comp in enumerate(component_masks):
        train = ~comp
        delta = estimates[f] - q
        predicted = float(np.sum((r[train] + J[train] @ delta) ** 2))
        actual = float(np.sum(weighted[f, train] ** 2))
        if abs(actual - predicted) > LINEARITY_TOLERANCE * max(actual + float(np.sum((w * estimates[f]) ** 2)), 1e-300):
            estimates[f] = _refit(fit, train, estimates[f], settings)
            weighted[f], dp[f], dphi_f = problem.evaluate(fit.free.expand(estimates[f]))
            if dphi is not None:
                dphi[f] = dphi_f
            n_refitted += 1
    fold_of_item = np.argmax(np.array(held_out), axis=0)
    every = np.arange(len(component_item))
    chosen = weighted[fold_of_item[component_item], every]
    item_costs = np.add.reduceat(chosen * chosen, layout.item_offsets[:-1])
    items = np.arange(layout.n_items)
    pos_mm, ang_deg = per_pose_errors(dp[fold_of_item, items], None if dphi is None else dphi[fold_of_item, items])
    return CandidateScore(
        candidate=fit.candidate,
        cost_per_row=float(item_costs.sum()) / max(layout.n_items, 1),
        rms_mm=float(np.sqrt(np.mean(pos_mm**2))),
        rms_deg=None if ang_deg is None else float(np.sqrt(np.mean(ang_deg**2))),
        configuration_costs=np.bincount(groups, weights=item_costs, minlength=int(groups.max()) + 1).astype(float),
        effective_parameters=effective_parameters(A, P),
        n_refitted=n_refitted,
    )


def _refit(fit: CandidateFit, train: Array, x0: Array, settings: LmSettings) -> Array:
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

    return levenberg_marquardt(jacobian, residuals, x0, settings).x


def effective_parameters(A: Array, P: Array) -> float:
    r"""Trace of the hat matrix, :math:`\mathrm{tr}\,((A + P)^{-1} A)` (degrees of freedom of the fit)."""
    if A.shape[0] == 0:
        return 0.0
    H = A.copy()
    H[np.diag_indices_from(H)] += P
    return float(np.trace(np.linalg.lstsq(H, A, rcond=None)[0]))
