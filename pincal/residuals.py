r"""Residuals of a calibration problem, their Jacobian, and the paper's fitness (eq. 13).

Per measurement row j the model predicts the tool pose :math:`g_j = g(\theta_j; p)` (eq. 1)
and the residual is

.. math:: \delta p_j = p_j^{meas} - g_j\, t_j \ \ [m], \qquad
          \delta\phi_j = \log_3\big(R_j^{meas} (R_j)^T\big)\ \ [rad],

with :math:`t_j` the measured point in the tool frame (the tool origin unless reflector points
are given). Not the linear part of :math:`\log_6(g^{meas} g^{-1})` that the paper uses, which
differs from the position error by :math:`p \times \delta\phi` (method.md section 5).

Weighted residual: :math:`r_j = w_j\,(s_p\,\delta p_j,\ s_\phi\,\delta\phi_j)` with the row
weight :math:`w_j` and the scales of :class:`Weighting`. The paper's fitness (eq. 13) is
:math:`f = \sum_j |r_j|`; Levenberg-Marquardt minimises :math:`\sum_j |r_j|^2`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from . import lie
from .error_model import ErrorModel, spatial_jacobian
from .exceptions import InputError
from .lie import Array
from .measurements import MeasurementSet
from .poe import poe_forward, poe_forward_soa


@dataclass(frozen=True)
class Weighting:
    """How position and orientation residuals are weighed against each other.

    By default eq. 13's :math:`k_1 = 100` [mm^2/rad^2]: positions count in mm and orientations
    in rad, so that 1 rad weighs as 10 mm (the paper states no units; this is pincal's reading,
    method.md section 6). Alternatively give both standard deviations of the measurements; each
    residual is then divided by its sigma (dimensionless).

    Attributes:
        k1_mm2_per_rad2: eq. 13's :math:`k_1` [mm^2/rad^2].
        sigma_position_m: position standard deviation per axis [m], or None.
        sigma_orientation_rad: orientation standard deviation per axis [rad], or None.
    """

    k1_mm2_per_rad2: float = 100.0
    sigma_position_m: float | None = None
    sigma_orientation_rad: float | None = None

    def __post_init__(self) -> None:
        if (self.sigma_position_m is None) != (self.sigma_orientation_rad is None):
            raise InputError("give both sigma_position_m and sigma_orientation_rad, or neither")
        for name in ("k1_mm2_per_rad2", "sigma_position_m", "sigma_orientation_rad"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise InputError(f"weighting {name} must be finite and positive, got {value!r}")

    @property
    def scales(self) -> tuple[float, float]:
        """``(s_p [1/m], s_phi [1/rad])`` multiplying position and orientation residuals."""
        if self.sigma_position_m is not None and self.sigma_orientation_rad is not None:
            return 1.0 / self.sigma_position_m, 1.0 / self.sigma_orientation_rad
        return 1e3, float(np.sqrt(self.k1_mm2_per_rad2))

    def describe(self) -> str:
        """One line stating the weighting and its units."""
        if self.sigma_position_m is not None and self.sigma_orientation_rad is not None:
            return (
                f"residuals divided by sigma_p = {self.sigma_position_m * 1e3:g} mm and "
                f"sigma_phi = {np.degrees(self.sigma_orientation_rad):g} deg"
            )
        return f"eq. 13 with k1 = {self.k1_mm2_per_rad2:g} mm^2/rad^2 (positions in mm, orientations in rad)"


class CalibrationProblem:
    """An error model, the measurements it must explain and the weighting of their residuals.

    Args:
        error_model: the parameterisation of the kinematic errors.
        measurements: rows in the base frame of the error model's nominal chain.
        weighting: residual weighting (default eq. 13, k1 = 100 mm^2/rad^2).
        tool_points: ``(K, 3)`` measured point per target id in the tool frame [m]; default
            the tool origin for every target.
    """

    def __init__(
        self,
        error_model: ErrorModel,
        measurements: MeasurementSet,
        weighting: Weighting | None = None,
        tool_points: ArrayLike | None = None,
    ) -> None:
        n = error_model.nominal.n_joints
        if measurements.joints.shape[1] != n:
            raise InputError(
                f"{measurements.source}: {measurements.joints.shape[1]} joint values per row, the chain has {n}"
            )
        if len(measurements) == 0:
            raise InputError(f"{measurements.source}: no measurement rows")
        self.error_model = error_model
        self.measurements = measurements
        self.weighting = weighting or Weighting()
        assert measurements.targets is not None and measurements.weights is not None
        n_targets = int(measurements.targets.max()) + 1
        points = np.zeros((n_targets, 3)) if tool_points is None else np.asarray(tool_points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < n_targets:
            raise InputError(f"tool_points: expected ({n_targets}, 3) points [m], got shape {points.shape}")
        self.tool_points = points
        self._points = points[measurements.targets]  # (N, 3) per row
        self._row_weights = measurements.weights
        self.Q = measurements.joints
        self._points_soa = [self._points[:, a] for a in range(3)]
        if measurements.rotations is not None:
            self._rotations_soa = [[measurements.rotations[:, a, b] for b in range(3)] for a in range(3)]

    # ------------------------------------------------------------------ sizes
    @property
    def has_orientation(self) -> bool:
        """Full-pose data (6 residuals per row) or position only (3)."""
        return self.measurements.has_orientation

    @property
    def residuals_per_row(self) -> int:
        """6 for full-pose rows, 3 for position-only rows."""
        return 6 if self.has_orientation else 3

    @property
    def n_residuals(self) -> int:
        """Length of the residual vector."""
        return len(self.measurements) * self.residuals_per_row

    # ------------------------------------------------------------------ errors
    def errors_of_poses(self, T: ArrayLike) -> tuple[Array, Array | None]:
        """Unweighted errors of model tool poses ``(..., N, 4, 4)``: ``dp`` [m] and ``dphi`` [rad]."""
        T = np.asarray(T, dtype=float)
        m = self.measurements
        predicted = lie.act(T, self._points)
        dp = m.positions - predicted
        if m.rotations is None:
            return dp, None
        dphi = lie.log3(m.rotations @ np.swapaxes(T[..., :3, :3], -1, -2))
        return dp, dphi

    def errors(self, p: ArrayLike) -> tuple[Array, Array | None]:
        """Unweighted errors ``dp (..., N, 3)`` [m] and ``dphi (..., N, 3)`` [rad] (None without orientation).

        ``p`` may be ``(B,)`` or ``(P, B)`` (all parameter sets at once).
        """
        p = np.asarray(p, dtype=float)
        T = poe_forward(self.error_model.twists(p), self.error_model.tool(p), self.Q)
        return self.errors_of_poses(T)

    def _weigh(self, dp: Array, dphi: Array | None) -> Array:
        s_p, s_phi = self.weighting.scales
        w = self._row_weights[:, None]
        if dphi is None:
            return (s_p * w) * dp
        return np.concatenate([(s_p * w) * dp, (s_phi * w) * dphi], axis=-1)

    def weighted_errors(self, p: ArrayLike) -> Array:
        """Weighted residuals per row, ``(..., N, 6)`` or ``(..., N, 3)``."""
        return self._weigh(*self.errors(p))

    def residuals(self, p: ArrayLike) -> Array:
        """The weighted residual vector ``(N * m,)`` of one parameter vector (row-major)."""
        return self.weighted_errors(p).reshape(-1)

    def fitness(self, p: ArrayLike) -> Array:
        r"""Eq. 13, :math:`f = \sum_j |r_j|`, for ``(B,)`` or ``(P, B)`` parameters.

        The optimizers' hot loop: evaluated on structure-of-arrays poses, and only the angle
        of each orientation error (not its axis) is computed.
        """
        p = np.asarray(p, dtype=float)
        R, t = poe_forward_soa(self.error_model.twists(p), self.error_model.tool(p), self.Q)
        m = self.measurements
        s_p, s_phi = self.weighting.scales
        pt = self._points_soa
        sq = 0.0
        for a in range(3):
            predicted = t[a] + R[a][0] * pt[0] + R[a][1] * pt[1] + R[a][2] * pt[2]
            sq = sq + (m.positions[:, a] - predicted) ** 2
        sq = sq * s_p**2
        if m.rotations is not None:
            Rm = self._rotations_soa
            # M = R_meas R^T: trace and skew part give the angle of the orientation error.
            trace = sum(Rm[a][b] * R[a][b] for a in range(3) for b in range(3))
            skew = [sum(Rm[j][c] * R[i][c] - Rm[i][c] * R[j][c] for c in range(3)) for i, j in ((1, 2), (2, 0), (0, 1))]
            sin_norm = 0.5 * np.sqrt(skew[0] ** 2 + skew[1] ** 2 + skew[2] ** 2)
            angle = np.arctan2(sin_norm, np.clip(0.5 * (trace - 1.0), -1.0, 1.0))
            sq = sq + (s_phi * angle) ** 2
        return (self._row_weights * np.sqrt(sq)).sum(axis=-1)

    def cost(self, p: ArrayLike) -> Array:
        r"""Least-squares cost :math:`\sum_j |r_j|^2` for ``(B,)`` or ``(P, B)`` parameters."""
        r = self.weighted_errors(p)
        return np.einsum("...ij,...ij->...", r, r)

    # ------------------------------------------------------------------ Jacobian
    def jacobian(self, p: ArrayLike) -> tuple[Array, Array]:
        """Weighted residual vector and its analytic Jacobian at one parameter vector.

        Returns:
            ``r`` ``(N * m,)`` and ``J`` ``(N * m, B)`` with ``J = d r / d p``.
        """
        p = self.error_model._check(p)
        T, Js = spatial_jacobian(self.error_model, p, self.Q)  # (N, 4, 4), (N, 6, B)
        dp, dphi = self.errors_of_poses(T)
        point = lie.act(T, self._points)
        # Spatial twist (dv, dw) moves a base-frame point x by dv + dw x x = dv - [x] dw.
        J_point = Js[:, :3] - lie.hat3(point) @ Js[:, 3:]
        s_p, s_phi = self.weighting.scales
        w = self._row_weights[:, None, None]
        blocks = [-(s_p * w) * J_point]
        if dphi is not None:
            # log3(R_meas R^T exp(-dw)) = dphi - Jr^-1(dphi) dw to first order.
            blocks.append(-(s_phi * w) * (lie.right_jacobian3_inv(dphi) @ Js[:, 3:]))
        J = np.concatenate(blocks, axis=1).reshape(-1, self.error_model.n_params)
        return self._weigh(dp, dphi).reshape(-1), J

    def jacobian_matrix(self, p: ArrayLike) -> Array:
        """Only the Jacobian ``(N * m, B)`` of :meth:`jacobian` (for solvers that ask for it separately)."""
        return self.jacobian(p)[1]
