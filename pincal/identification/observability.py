r"""Observability indices O1..O5 of a pose set under an error model (paper Table 3).

From the singular values :math:`s_1 \ge \dots \ge s_L` of the identification Jacobian over m
poses (method.md section 10):

.. math:: O_1 = \frac{(s_1\cdots s_L)^{1/L}}{\sqrt m},\quad O_2 = \frac{s_L}{s_1},\quad
          O_3 = s_L,\quad O_4 = \frac{s_L^2}{s_1},\quad O_5 = \frac{1}{\sum_i 1/s_i}.

The Jacobian is that of the weighted residuals (:class:`~pincal.identification.residuals.CalibrationProblem`,
default eq. 13 weighting: positions in mm, orientations in rad times :math:`\sqrt{k_1}`), taken
at the nominal parameters. Column scaling, stated in every result:

- ``"unit"`` (default): each column divided by its 2-norm, so that the indices do not depend
  on the parameters' units; O1 of a well-spread pose set is then of order 1 / sqrt(6) per pose.
- ``"none"``: columns as they are, per SI parameter unit (rad or m) of the residual's mm.

The paper does not state its scaling, so its values (O1 ~ 2.93, O2 ~ 1.4e-6, ...) are not
comparable number for number.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array
from pincal.measurements.sets import MeasurementSet


class JacobianSource(Protocol):
    """What the indices need: a start, a Jacobian and the rows (a CalibrationProblem or a FreeParameters view)."""

    @property
    def measurements(self) -> MeasurementSet:
        """The identification rows."""
        ...

    def zero(self) -> Array:
        """The parameter vector to linearise at (the start)."""
        ...

    def jacobian(self, p: ArrayLike) -> tuple[Array, Array]:
        """Weighted residuals and their Jacobian at ``p``."""
        ...


SCALINGS = ("unit", "none")


@dataclass(frozen=True)
class ObservabilityIndices:
    """O1..O5 of a scaled identification Jacobian, with what was used to compute them.

    Attributes:
        O1: geometric mean of the singular values over sqrt(m).
        O2: inverse condition number s_L / s_1.
        O3: smallest singular value s_L.
        O4: noise amplification index s_L^2 / s_1.
        O5: 1 / sum(1 / s_i).
        singular_values: all singular values, descending.
        rank: numerical rank (singular values above s_1 * L * eps).
        n_poses: m, the number of measurement rows.
        scaling: the column scaling, ``"unit"`` or ``"none"``.
    """

    O1: float
    O2: float
    O3: float
    O4: float
    O5: float
    singular_values: Array
    rank: int
    n_poses: int
    scaling: str

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "O1": self.O1,
            "O2": self.O2,
            "O3": self.O3,
            "O4": self.O4,
            "O5": self.O5,
            "rank": self.rank,
            "n_parameters": int(len(self.singular_values)),
            "n_poses": self.n_poses,
            "scaling": self.scaling,
            "singular_values": [float(s) for s in self.singular_values],
        }


def indices_from_singular_values(s: ArrayLike, n_poses: int, scaling: str) -> ObservabilityIndices:
    """O1..O5 from singular values (any order) of a Jacobian over ``n_poses`` rows."""
    s = np.sort(np.asarray(s, dtype=float))[::-1]
    L = len(s)
    rank = int(np.sum(s > s[0] * L * np.finfo(float).eps)) if s[0] > 0 else 0
    s_min = float(s[-1]) if rank == L else 0.0
    with np.errstate(divide="ignore"):
        O1 = float(np.exp(np.mean(np.log(s)))) / np.sqrt(n_poses) if rank == L else 0.0
        O5 = float(1.0 / np.sum(1.0 / s)) if rank == L else 0.0
    return ObservabilityIndices(
        O1=O1,
        O2=s_min / float(s[0]),
        O3=s_min,
        O4=s_min**2 / float(s[0]),
        O5=O5,
        singular_values=s,
        rank=rank,
        n_poses=n_poses,
        scaling=scaling,
    )


def scaled_jacobian(problem: JacobianSource, p: ArrayLike | None = None, scaling: str = "unit") -> Array:
    """The identification Jacobian at ``p`` (default the start) with its columns scaled.

    ``problem`` may also be a :class:`~pincal.identification.identifiability.FreeParameters` view (the
    Jacobian of the free parameters only).
    """
    if scaling not in SCALINGS:
        raise InputError(f"unknown column scaling {scaling!r}; choose one of {', '.join(SCALINGS)}")
    p = problem.zero() if p is None else np.asarray(p, dtype=float)
    _, J = problem.jacobian(p)
    return _unit_columns(J) if scaling == "unit" else J


#: A column below this fraction of the largest is numerically zero (rounding of an exact cancellation).
ZERO_COLUMN = 1e-12


def _unit_columns(J: Array) -> Array:
    """Columns divided by their norms; numerically zero columns (:data:`ZERO_COLUMN`) set to zero."""
    norms = np.linalg.norm(J, axis=0)
    seen = norms > ZERO_COLUMN * (norms.max() if norms.size else 1.0)
    return np.where(seen, J / np.where(seen, norms, 1.0), 0.0)


def observability(problem: JacobianSource, p: ArrayLike | None = None, scaling: str = "unit") -> ObservabilityIndices:
    """O1..O5 of the problem's pose set under its error model (method.md section 10).

    Args:
        problem: error model, measurements (only their joint values and targets matter) and weighting.
        p: parameters at which to linearise; default the nominal model.
        scaling: column scaling, ``"unit"`` (default) or ``"none"``.
    """
    J = scaled_jacobian(problem, p, scaling)
    s = np.linalg.svd(J, compute_uv=False)
    return indices_from_singular_values(s, len(problem.measurements), scaling)


def observability_of_jacobian(J: ArrayLike, n_poses: int, scaling: str = "unit") -> ObservabilityIndices:
    """O1..O5 of an identification Jacobian already at hand (its columns scaled as ``scaling`` says)."""
    if scaling not in SCALINGS:
        raise InputError(f"unknown column scaling {scaling!r}; choose one of {', '.join(SCALINGS)}")
    J = np.asarray(J, dtype=float)
    if scaling == "unit":
        J = _unit_columns(J)
    return indices_from_singular_values(np.linalg.svd(J, compute_uv=False), n_poses, scaling)
