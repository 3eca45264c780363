"""Which parameters the data can tell apart: detection of the unobservable ones, and fixing them.

A pose set may leave parameters unobservable: the tool orientation with one reflector, the
reflector point against the tool position, the base frame against an unknown tracker frame,
the scale of data that hold no length (:mod:`pincal.identification.gauge`, which holds a
parameter for each gauge the QR cannot see), or whatever a particular pose set cannot see.
:func:`observable_parameters` finds them from the identification Jacobian with its columns
scaled to unit norm: scanning the columns in a priority order (tracker, target points, then the
kinematic parameters base to tool), a column is kept when its distance to the span of the kept
ones exceeds ``tolerance``; the others are fixed at their start value (nominal) and named in the
report. This is a QR factorisation of the columns taken in a chosen order (|R_jj| is that
distance): the kept set is a maximal independent one, preferring the quantities a tracker
campaign genuinely does not know (where the tracker stands, where the reflectors sit) over
kinematic parameters that are redundant with them.

:class:`FreeParameters` then presents the problem over the free parameters only, with the
interface the optimizers expect (``fitness``, ``residuals``, ``jacobian``, ``cost``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pincal.identification.gauge import Survey, pinned_parameters
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.lie import Array
from pincal.measurements.sets import MeasurementSet

#: A unit-scaled column closer than this to the span of the kept ones is unobservable.
DEFAULT_TOLERANCE = 1e-7


def priority_order(problem: CalibrationProblem) -> Array:
    """Parameter indices in the order they are offered a place: the kind's nuisance, joints, tool, compliance.

    The nuisance parameters come first, in the kind's own order (a tracker frame before the
    reflector points): they are what a campaign genuinely does not know.

    Compliance comes last: a deflection that the geometry can already explain (a torque that
    barely changes over the poses acts as a joint offset) is fixed, not the geometry.
    """
    kin = np.arange(problem.n_kinematic)
    nuisance = problem.nuisance_block.start + np.asarray(problem.kind.priority, dtype=int)
    compliance = np.arange(problem.compliance_block.start, problem.compliance_block.stop)
    return np.concatenate([nuisance, kin, compliance])


def observable_parameters(
    problem: CalibrationProblem,
    p: ArrayLike | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    jacobian: Array | None = None,
    survey: Survey | None = None,
) -> Array:
    """Boolean mask of the parameters the data can identify (True = free).

    Args:
        problem: the calibration problem (its pose set, error model and extra blocks).
        p: where to linearise (default the start, ``problem.zero()``).
        tolerance: distance of a unit column to the span of the kept ones below which it is
            unobservable.
        jacobian: the problem's Jacobian at ``p`` if already computed.
        survey: the gauge survey of this error model and kind if already made
            (:func:`~pincal.identification.gauge.pinned_parameters`).
    """
    p = problem.zero() if p is None else np.asarray(p, dtype=float)
    if jacobian is None:
        _, jacobian = problem.jacobian(p)
    J = jacobian
    pinned = pinned_parameters(problem, p, J, tolerance, survey)
    norms = np.linalg.norm(J, axis=0)
    scale = norms.max() if norms.size else 1.0
    order = priority_order(problem)
    order = order[~np.isin(order, pinned)]  # held at their start: each fixes a gauge the QR cannot see
    seen = norms[order] > 1e-12 * scale  # columns the residuals do not see at all are fixed outright
    columns = order[seen]
    # Unpivoted QR in priority order: |R_jj| is the distance of unit column j to the span of
    # the columns before it (the Gram-Schmidt distance), computed stably by Householder.
    R = np.linalg.qr(J[:, columns] / norms[columns], mode="r")
    free = np.zeros(problem.n_params, dtype=bool)
    # With fewer residuals m than columns, R is (m, n): the columns after the first m lie in
    # the span of those before them (distance 0).
    distance = np.zeros(len(columns))
    diagonal = np.abs(np.diag(R))
    distance[: len(diagonal)] = diagonal
    free[columns] = distance > tolerance
    return free


class FreeParameters:
    """A calibration problem seen through its free parameters (the others fixed at ``base``).

    Args:
        problem: the full problem.
        free: boolean mask of the free parameters.
        base: full parameter vector supplying the fixed values (default the start).
    """

    def __init__(self, problem: CalibrationProblem, free: ArrayLike, base: ArrayLike | None = None) -> None:
        self.problem = problem
        self.free = np.asarray(free, dtype=bool)
        self.base = problem.zero() if base is None else np.array(base, dtype=float)
        self.index = np.flatnonzero(self.free)
        self.n_params = int(self.free.sum())
        self.param_names = tuple(np.array(problem.param_names)[self.index])
        self.param_units = tuple(np.array(problem.param_units)[self.index])

    @property
    def measurements(self) -> MeasurementSet:
        """The problem's measurement rows."""
        return self.problem.measurements

    @property
    def fixed_names(self) -> tuple[str, ...]:
        """Names of the fixed parameters."""
        return tuple(np.array(self.problem.param_names)[~self.free])

    def expand(self, q: ArrayLike) -> Array:
        """Full parameter vector(s) ``(..., B)`` of free ones ``(..., n_free)``."""
        q = np.asarray(q, dtype=float)
        p = np.broadcast_to(self.base, q.shape[:-1] + self.base.shape).copy()
        p[..., self.index] = q
        return p

    def reduce(self, p: ArrayLike) -> Array:
        """The free part of full parameter vector(s)."""
        return np.asarray(p, dtype=float)[..., self.index]

    def zero(self) -> Array:
        """The free part of ``base``."""
        return self.reduce(self.base)

    def fitness(self, q: ArrayLike) -> Array:
        """Eq. 13 of ``(n_free,)`` or ``(P, n_free)`` parameters."""
        return self.problem.fitness(self.expand(q))

    def cost(self, q: ArrayLike) -> Array:
        """Sum of squared weighted residuals."""
        return self.problem.cost(self.expand(q))

    def residuals(self, q: ArrayLike) -> Array:
        """Weighted residual vector."""
        return self.problem.residuals(self.expand(q))

    def jacobian(self, q: ArrayLike) -> tuple[Array, Array]:
        """Residuals and the Jacobian's free columns."""
        r, J = self.problem.jacobian(self.expand(q))
        return r, J[:, self.index]
