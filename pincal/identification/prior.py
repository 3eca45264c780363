r"""A prior toward the nominal model: maximum a posteriori instead of plain least squares.

With few poses, or poses in a small part of the workspace, some combinations of kinematic
parameters are barely seen by the data; plain least squares then sets them to whatever fits the
noise, and the model predicts new poses worse than the nominal one. A Gaussian prior on every
kinematic error, :math:`\delta p_k \sim N(0, s_k^2)` with :math:`s_k` the prior scale of its unit
(``angle_rad`` for angles, ``length_m`` for lengths), turns the fit into

.. math:: \min_p\ |r(p)|^2 + \sum_k \big(\hat\sigma\, \delta p_k / s_k\big)^2,

the maximum a posteriori estimate when the weighted residuals have standard deviation
:math:`\hat\sigma` (estimated from the plain fit, :func:`residual_sigma`). Directions the data see
well are left as least squares finds them (their curvature dwarfs the prior's); directions they
do not see stay near the nominal model. Only the kinematic block has a prior: reflector points and
the tracker frame are where they are.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.identifiability import FreeParameters
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.lie import Array

#: The range of a prior's scales: from 1 nm to 1 km for lengths [m], from 1 nrad to 10 rad for
#: angles [rad]. Below it the prior rows dwarf the data by 1e9 and more (the least-squares solve
#: fails); above it the prior does nothing.
LENGTH_RANGE_M = (1e-9, 1e3)
ANGLE_RANGE_RAD = (1e-9, 10.0)


def kinematics_in_range(problem: CalibrationProblem, p: ArrayLike) -> bool:
    """``p``'s kinematic errors are finite and within what any calibration gives (the ranges' upper ends)."""
    kinematic = problem.kinematic(np.asarray(p, dtype=float))
    bound = np.where(np.array(problem.error_model.param_units) == "rad", ANGLE_RANGE_RAD[1], LENGTH_RANGE_M[1])
    return bool(np.all(np.abs(kinematic) <= bound))  # NaN fails too


@dataclass(frozen=True)
class Prior:
    """Standard deviations of the kinematic errors a priori.

    Attributes:
        angle_rad: prior standard deviation of every angular parameter [rad], within
            :data:`ANGLE_RANGE_RAD` (1e-9 to 10 rad).
        length_m: prior standard deviation of every length parameter [m], within
            :data:`LENGTH_RANGE_M` (1e-9 to 1e3 m).
    """

    angle_rad: float
    length_m: float

    def __post_init__(self) -> None:
        for name, (lo, hi), unit in (("angle_rad", ANGLE_RANGE_RAD, "rad"), ("length_m", LENGTH_RANGE_M, "m")):
            value = getattr(self, name)
            inside = isinstance(value, numbers.Real) and lo * (1 - 1e-12) <= float(value) <= hi * (1 + 1e-12)
            if isinstance(value, bool) or not inside:
                raise InputError(f"prior {name} {value!r}: expected a number from {lo:g} to {hi:g} {unit}")

    def describe(self) -> str:
        """One line with units."""
        return (
            f"prior N(0, s^2) on every kinematic error, s = {self.length_m * 1e3:g} mm / {self.angle_rad * 1e3:g} mrad"
        )

    def to_dict(self) -> dict[str, float]:
        """JSON-ready dict with the unit in every key."""
        return {"length_mm": self.length_m * 1e3, "angle_mrad": self.angle_rad * 1e3}


def residual_sigma(cost: float, n_residuals: int, n_free: int) -> float:
    r""":math:`\hat\sigma = \sqrt{|r|^2 / (m - n)}` of a plain fit (``m - n`` floored at 1)."""
    return float(np.sqrt(cost / max(n_residuals - n_free, 1)))


class PriorParameters(FreeParameters):
    """Free parameters with the prior's rows appended to the residuals, Jacobian, cost and fitness.

    Args:
        problem: the full problem.
        free: boolean mask of the free parameters.
        base: full parameter vector supplying the fixed values.
        prior: the prior scales.
        sigma: standard deviation of the weighted residuals (:func:`residual_sigma`).
    """

    def __init__(
        self, problem: CalibrationProblem, free: ArrayLike, base: ArrayLike | None, prior: Prior, sigma: float
    ) -> None:
        super().__init__(problem, free, base)
        if not (np.isfinite(sigma) and sigma > 0):
            raise InputError(f"prior: residual sigma must be finite and positive, got {sigma!r}")
        self.prior = prior
        self.sigma = float(sigma)
        kinematic = self.index < problem.n_kinematic
        units = np.array(problem.param_units)[self.index]
        scale = np.where(units == "rad", prior.angle_rad, prior.length_m)
        #: Columns (free-parameter indices) with a prior row, and the weight of each row.
        self.prior_columns = np.flatnonzero(kinematic)
        self.prior_weights = self.sigma / scale[self.prior_columns]

    def prior_residuals(self, q: ArrayLike) -> Array:
        """The prior's rows ``sigma q_k / s_k`` (zero error: the nominal model) for ``(n_free,)`` or ``(P, n_free)``."""
        return self.prior_weights * np.asarray(q, dtype=float)[..., self.prior_columns]

    def residuals(self, q: ArrayLike) -> Array:
        """Weighted residuals, then the prior rows."""
        return np.concatenate([super().residuals(q), self.prior_residuals(q)])

    def jacobian(self, q: ArrayLike) -> tuple[Array, Array]:
        """Residuals and Jacobian with the prior rows (a diagonal block) appended."""
        r, J = super().jacobian(q)
        return self.augment(q, r, J)

    def augment(self, q: ArrayLike, r: Array, J: Array) -> tuple[Array, Array]:
        """The data residuals ``r`` and Jacobian ``J`` at ``q`` (known already) with the prior rows appended."""
        Jp = np.zeros((len(self.prior_columns), self.n_params))
        Jp[np.arange(len(self.prior_columns)), self.prior_columns] = self.prior_weights
        return np.concatenate([r, self.prior_residuals(q)]), np.vstack([J, Jp])

    def cost(self, q: ArrayLike) -> Array:
        """Sum of squares of the weighted residuals and the prior rows."""
        return super().cost(q) + np.sum(self.prior_residuals(q) ** 2, axis=-1)

    def fitness(self, q: ArrayLike) -> Array:
        """Eq. 13 with each prior row counted as one more row: ``f + sum_k |prior_k|``."""
        return super().fitness(q) + np.sum(np.abs(self.prior_residuals(q)), axis=-1)
