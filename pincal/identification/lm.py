r"""Levenberg-Marquardt on the weighted residuals with the analytic Jacobian (method.md section 8).

Minimises :math:`F(p) = |r(p)|^2`. Each iteration solves the damped normal equations

.. math:: (J^T J + \mu\, D)\, h = -J^T r, \qquad D = \mathrm{diag}(J^T J) \text{ (floored)},

(Marquardt's scaling, so that the step does not depend on the parameters' units), accepts the
step when the gain ratio :math:`\rho = (F(p) - F(p + h)) / (h^T(\mu D h - J^T r))` is positive
and updates :math:`\mu` by Nielsen's rule (:math:`\mu \leftarrow \mu \max(1/3, 1 - (2\rho - 1)^3)`
on success, :math:`\mu \leftarrow \nu\mu,\ \nu \leftarrow 2\nu` on failure). A rejected step
costs one residual evaluation, an accepted one a residual-and-Jacobian evaluation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array

#: ``jacobian(p) -> (r, J)`` and ``residuals(p) -> r``.
JacobianFunction = Callable[[Array], tuple[Array, Array]]
ResidualFunction = Callable[[Array], Array]


@dataclass(frozen=True)
class LmSettings:
    """Stopping rules and damping of Levenberg-Marquardt.

    Attributes:
        max_iterations: iteration budget (accepted and rejected steps both count).
        ftol: stop when an accepted step lowers the cost by less than this fraction, or when a
            step whose predicted reduction is below it fails.
        xtol: stop when the step is shorter than ``xtol * (|p| + xtol)``.
        gtol: stop when the scaled gradient ``max |J^T r| / sqrt(D)`` falls below ``gtol * |r|``.
        tau: initial damping ``mu`` (relative to ``diag(J^T J)``; small: start near Gauss-Newton).
    """

    max_iterations: int = 100
    ftol: float = 1e-10
    xtol: float = 1e-12
    gtol: float = 1e-12
    tau: float = 1e-6

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise InputError(f"max_iterations must be >= 1, got {self.max_iterations}")


@dataclass(frozen=True, eq=False)
class LmResult:
    """Outcome of a Levenberg-Marquardt run.

    Attributes:
        x: the estimate.
        cost: :math:`|r(x)|^2`.
        history: cost at the start and after each accepted step.
        n_iterations: iterations (accepted and rejected steps).
        n_jacobians: residual-and-Jacobian evaluations.
        n_residuals: residual-only evaluations.
        reason: why it stopped (``"ftol"``, ``"xtol"``, ``"gtol"`` or ``"max_iterations"``).
        jacobian: ``J`` at ``x`` (for uncertainty and observability); when the last step lowered
            the cost by less than ``ftol`` it is the Jacobian one step before ``x`` (the step too
            small to change it), not evaluated again.
        residuals: ``r`` at ``x``.
        wall_time_s: elapsed time [s].
    """

    x: Array
    cost: float
    history: Array
    n_iterations: int
    n_jacobians: int
    n_residuals: int
    reason: str
    jacobian: Array
    residuals: Array
    wall_time_s: float

    @property
    def converged(self) -> bool:
        """True unless the iteration budget ran out."""
        return self.reason != "max_iterations"


def levenberg_marquardt(
    jacobian: JacobianFunction,
    residuals: ResidualFunction,
    x0: ArrayLike,
    settings: LmSettings | None = None,
    progress: Callable[[str, int, int, float], None] | None = None,
    at_start: tuple[Array, Array] | None = None,
) -> LmResult:
    """Minimise ``|r(x)|^2`` from ``x0``.

    Args:
        jacobian: ``x -> (r, J)``.
        residuals: ``x -> r`` (used for trial steps).
        x0: start.
        settings: stopping rules.
        progress: ``progress("lm", iteration, max_iterations, cost)`` after each iteration.
        at_start: ``(r, J)`` at ``x0`` when the caller has them already (not counted in
            ``n_jacobians``); None evaluates ``jacobian(x0)``.
    """
    start = time.perf_counter()
    s = settings or LmSettings()
    x = np.array(x0, dtype=float)
    r, J = jacobian(x) if at_start is None else at_start
    n_jac, n_res = (1 if at_start is None else 0), 0
    cost = float(r @ r)
    history = [cost]
    JtJ, g = J.T @ J, J.T @ r
    diag = _floored_diagonal(JtJ)
    mu = s.tau  # dimensionless: the damping is mu * diag(J^T J) (Marquardt scaling)
    nu = 2.0
    reason = "max_iterations"
    it = 0
    for it in range(1, s.max_iterations + 1):
        if not len(x):  # nothing to fit
            reason, it = "gtol", 0
            break
        if np.max(np.abs(g) / np.sqrt(diag)) <= s.gtol * max(np.sqrt(cost), 1e-300):
            reason = "gtol"
            break
        h = _solve_damped(JtJ, diag, mu, g)
        if np.linalg.norm(h) <= s.xtol * (np.linalg.norm(x) + s.xtol):
            reason = "xtol"
            break
        predicted = float(h @ (mu * diag * h - g))
        x_new = x + h
        r_new = residuals(x_new)
        n_res += 1
        cost_new = float(r_new @ r_new)
        rho = (cost - cost_new) / predicted if predicted > 0 else -1.0
        if rho > 0 and cost - cost_new <= s.ftol * cost:
            # Converged: the step changed the cost by less than ftol, and the Jacobian there would
            # differ from the one at hand by as little; it is not evaluated again.
            x, r, cost = x_new, r_new, cost_new
            history.append(cost)
            if progress is not None:
                progress("lm", it, s.max_iterations, cost)
            reason = "ftol"
            break
        if rho > 0:
            x = x_new
            r, J = jacobian(x)
            n_jac += 1
            decrease = cost - cost_new
            cost = float(r @ r)
            history.append(cost)
            JtJ, g = J.T @ J, J.T @ r
            diag = np.maximum(diag, _floored_diagonal(JtJ))
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if progress is not None:
                progress("lm", it, s.max_iterations, cost)
            if decrease <= s.ftol * history[-2]:
                reason = "ftol"
                break
        elif predicted <= s.ftol * cost:
            # A rejected step that promised less than ftol: the optimum up to rounding (MINPACK's
            # test on the predicted reduction); damping more would only compare rounding errors.
            reason = "ftol"
            break
        else:
            mu *= nu
            nu *= 2.0
            if progress is not None:
                progress("lm", it, s.max_iterations, cost)
    return LmResult(
        x=x,
        cost=cost,
        history=np.array(history),
        n_iterations=it,
        n_jacobians=n_jac,
        n_residuals=n_res,
        reason=reason,
        jacobian=J,
        residuals=r,
        wall_time_s=time.perf_counter() - start,
    )


def _floored_diagonal(JtJ: Array) -> Array:
    """diag(J^T J) with zero (unobservable) columns raised so that the damped system stays regular."""
    d = np.diag(JtJ).copy()
    return np.maximum(d, 1e-12 * max(float(d.max(initial=0.0)), 1e-300))


def _solve_damped(JtJ: Array, diag: Array, mu: float, g: Array) -> Array:
    A = JtJ + mu * np.diag(diag)
    try:
        # Cholesky A = L L^T (fails unless A is positive definite), then L y = g and L^T x = y.
        # numpy's, not scipy.linalg's: importing scipy.linalg costs more than all these solves.
        L = np.linalg.cholesky(A)
        return np.asarray(-np.linalg.solve(L.T, np.linalg.solve(L, g)), dtype=float)
    except np.linalg.LinAlgError:
        return np.asarray(-np.linalg.lstsq(A, g, rcond=None)[0], dtype=float)
