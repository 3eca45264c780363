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
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError, ShapeError
from pincal.kinematics import lie
from pincal.kinematics.compliance import ComplianceBasis, GravityDeflection, joint_columns, with_compliance
from pincal.kinematics.error_model import ErrorModel, spatial_jacobian
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.products import poe_forward, poe_forward_soa
from pincal.measurements.sets import MeasurementSet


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
    r"""An error model, the measurements it must explain and the weighting of their residuals.

    The parameter vector is ``[kinematic | target points | tracker | compliance]``:

    - the error model's parameters (``error_model.n_params``);
    - with ``estimate_points``, 3 per target: :math:`t_k = t_k^0 + \delta t_k` [m], the
      measured point of target k in the tool frame;
    - with ``tracker`` (data in the tracker's frame), 6 for the tracker-from-base transform,
      :math:`T_{TB} = T_{TB}^0 \exp(\delta\xi_{TB})` (right perturbation, Pinocchio order);
    - with ``compliance``, its parameters :math:`p_c` [rad]: the chain is evaluated at the
      effective angles :math:`\theta_j + B(\theta_j)\, p_c` (:mod:`pincal.kinematics.compliance`, eq. C1).

    The prediction of row j is :math:`y_j = T_{TB}\, g(\theta_j)\, t_{k_j}` and, for full-pose
    rows, the orientation :math:`R_{TB} R(\theta_j)`; :math:`T_{TB} = I` for base-frame data.

    Args:
        error_model: the parameterisation of the kinematic errors.
        measurements: the rows (base frame, or the tracker's frame when ``tracker`` is given).
        weighting: residual weighting (default eq. 13, k1 = 100 mm^2/rad^2).
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m], in the order of
            ``target_labels`` (the start value when estimated); default the tool origin.
        estimate_points: make the target points parameters.
        tracker: initial tracker-from-base transform :math:`T_{TB}^0` (4x4 or ``pin.SE3``): the
            measurements are in the tracker's frame and the transform is estimated; None for
            base-frame data.
        target_labels: the reflectors the points belong to (default those the rows measure, in
            label order); rows are matched to them by label.
        compliance: the compliance block's basis (deflections under gravity), or None.
    """

    def __init__(
        self,
        error_model: ErrorModel,
        measurements: MeasurementSet,
        weighting: Weighting | None = None,
        tool_points: ArrayLike | None = None,
        estimate_points: bool = False,
        tracker: ArrayLike | pin.SE3 | None = None,
        target_labels: tuple[str, ...] | None = None,
        compliance: ComplianceBasis | None = None,
    ) -> None:
        n = error_model.nominal.n_joints
        if measurements.joints.shape[1] != n:
            raise InputError(
                f"{measurements.source}: {measurements.joints.shape[1]} joint values per row, the chain has {n}"
            )
        chain = error_model.nominal.joint_names
        if measurements.joint_names and tuple(measurements.joint_names) != tuple(chain):
            raise InputError(
                f"{measurements.source}: joints {list(measurements.joint_names)}, the chain's are {list(chain)}"
            )
        if len(measurements) == 0:
            raise InputError(f"{measurements.source}: no measurement rows")
        self.error_model = error_model
        self.measurements = measurements
        self.weighting = weighting or Weighting()
        assert measurements.targets is not None and measurements.weights is not None
        #: Labels of the reflectors whose points the parameters hold, in order.
        self.target_labels: tuple[str, ...] = (
            measurements.used_labels if target_labels is None else tuple(target_labels)
        )
        self.n_targets = len(self.target_labels)
        points = np.zeros((self.n_targets, 3)) if tool_points is None else np.asarray(tool_points, dtype=float)
        if points.shape != (self.n_targets, 3):
            raise InputError(
                f"tool_points: expected ({self.n_targets}, 3) points [m], one per reflector "
                f"{', '.join(self.target_labels)}, got shape {points.shape}"
            )
        self.tool_points = points
        self.estimate_points = bool(estimate_points)
        if isinstance(tracker, pin.SE3):
            tracker = tracker.homogeneous
        self.tracker0: Array | None = None if tracker is None else np.array(tracker, dtype=float).reshape(4, 4)
        self._targets = measurements.target_index(self.target_labels)
        self._row_weights = measurements.weights
        self.Q = measurements.joints
        if measurements.rotations is not None:
            self._rotations_soa = [[measurements.rotations[:, a, b] for b in range(3)] for a in range(3)]
        # Layout of the parameter vector.
        self.n_kinematic = error_model.n_params
        self.n_point_params = 3 * len(points) if self.estimate_points else 0
        self.n_tracker_params = 0 if self.tracker0 is None else 6
        self.n_params = self.n_kinematic + self.n_point_params + self.n_tracker_params
        self.compliance = compliance
        self._compliance_columns = None if compliance is None else compliance.columns(self.Q)  # (N, n, n_c)
        n_rigid = self.n_params
        self.n_params += 0 if compliance is None else compliance.n_params
        self.compliance_block = slice(n_rigid, self.n_params)
        self.kinematic_block = slice(0, self.n_kinematic)
        self.point_block = slice(self.n_kinematic, self.n_kinematic + self.n_point_params)
        self.tracker_block = slice(self.n_kinematic + self.n_point_params, n_rigid)
        names, units = list(error_model.param_names), list(error_model.param_units)
        if self.estimate_points:
            for label in self.target_labels:
                names += [f"target_{label}.d{a} [m]" for a in "xyz"]
                units += ["m"] * 3
        if self.tracker0 is not None:
            names += [f"tracker.dv{a} [m]" for a in "xyz"] + [f"tracker.dw{a} [rad]" for a in "xyz"]
            units += ["m"] * 3 + ["rad"] * 3
        if compliance is not None:
            names += compliance.param_names
            units += compliance.param_units
        #: ``"block.label [unit]"`` per parameter.
        self.param_names: tuple[str, ...] = tuple(names)
        #: ``"rad"`` or ``"m"`` per parameter.
        self.param_units: tuple[str, ...] = tuple(units)

    def with_measurements(self, measurements: MeasurementSet) -> CalibrationProblem:
        """The same problem (error model, weighting, target points, tracker start) on other rows."""
        return CalibrationProblem(
            self.error_model,
            measurements,
            self.weighting,
            self.tool_points,
            self.estimate_points,
            self.tracker0,
            self.target_labels,
            self.compliance,
        )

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

    def zero(self) -> Array:
        """The start: nominal kinematics, the given points, the initial tracker transform."""
        return np.zeros(self.n_params)

    def _check(self, p: ArrayLike) -> Array:
        p = np.asarray(p, dtype=float)
        if p.shape[-1:] != (self.n_params,):
            raise ShapeError("calibration parameters", f"(..., {self.n_params})", p.shape)
        return p

    # ------------------------------------------------------------------ the blocks
    def kinematic(self, p: ArrayLike) -> Array:
        """The error model's part of ``p``."""
        return self._check(p)[..., self.kinematic_block]

    def points(self, p: ArrayLike) -> Array:
        """Target points ``(..., K, 3)`` in the tool frame [m]."""
        p = self._check(p)
        if not self.estimate_points:
            return np.broadcast_to(self.tool_points, p.shape[:-1] + self.tool_points.shape)
        return self.tool_points + p[..., self.point_block].reshape(p.shape[:-1] + (-1, 3))

    def tracker(self, p: ArrayLike) -> Array | None:
        """Tracker-from-base transforms ``(..., 4, 4)``, or None for base-frame data."""
        if self.tracker0 is None:
            return None
        return self.tracker0 @ lie.exp6(self._check(p)[..., self.tracker_block])

    def poe(self, p: ArrayLike) -> PoeModel:
        """The calibrated POE model of one parameter vector (with its deflection under gravity, if any)."""
        poe = self.error_model.poe(self.kinematic(p))
        return poe if self.compliance is None else with_compliance(poe, self.deflection(p))

    def deflection(self, p: ArrayLike) -> GravityDeflection | None:
        """The deflection model of one parameter vector, or None without a compliance block."""
        if self.compliance is None:
            return None
        return self.compliance.model(self._check(p)[self.compliance_block])

    def joints(self, p: ArrayLike) -> Array:
        """Effective joint angles ``(N, n)`` or ``(..., N, n)``: the readings plus the deflections (eq. C1)."""
        if self._compliance_columns is None:
            return self.Q
        c = self._check(p)[..., self.compliance_block]
        return self.Q + np.einsum("nik,...k->...ni", self._compliance_columns, c)

    # ------------------------------------------------------------------ errors
    def predict(self, p: ArrayLike) -> tuple[Array, Array | None]:
        """Predicted points ``(..., N, 3)`` and orientations ``(..., N, 3, 3)`` in the measurement frame."""
        p = self._check(p)
        k = self.kinematic(p)
        T = poe_forward(self.error_model.twists(k), self.error_model.tool(k), self.joints(p))
        pts = np.take(self.points(p), self._targets, axis=-2)
        y = lie.act(T, pts)
        R = T[..., :3, :3]
        X = self.tracker(p)
        if X is not None:
            y = lie.act(X[..., None, :, :], y)
            R = X[..., None, :3, :3] @ R
        return y, (R if self.has_orientation else None)

    def errors(self, p: ArrayLike) -> tuple[Array, Array | None]:
        """Unweighted errors ``dp (..., N, 3)`` [m] and ``dphi (..., N, 3)`` [rad] (None without orientation).

        ``p`` may be ``(B,)`` or ``(P, B)`` (all parameter sets at once).
        """
        y, R = self.predict(p)
        m = self.measurements
        dp = m.positions - y
        if R is None or m.rotations is None:
            return dp, None
        return dp, lie.log3(m.rotations @ np.swapaxes(R, -1, -2))

    def weigh(self, dp: Array, dphi: Array | None) -> Array:
        """Weighted residuals per row, ``(..., N, 6)`` or ``(..., N, 3)``, of errors from :meth:`errors`."""
        s_p, s_phi = self.weighting.scales
        w = self._row_weights[:, None]
        if dphi is None:
            return (s_p * w) * dp
        return np.concatenate([(s_p * w) * dp, (s_phi * w) * dphi], axis=-1)

    def weighted_errors(self, p: ArrayLike) -> Array:
        """Weighted residuals per row, ``(..., N, 6)`` or ``(..., N, 3)``."""
        return self.weigh(*self.errors(p))

    def residuals(self, p: ArrayLike) -> Array:
        """The weighted residual vector ``(N * m,)`` of one parameter vector (row-major)."""
        return self.weighted_errors(p).reshape(-1)

    def fitness(self, p: ArrayLike) -> Array:
        r"""Eq. 13, :math:`f = \sum_j |r_j|`, for ``(B,)`` or ``(P, B)`` parameters.

        The optimizers' hot loop: evaluated on structure-of-arrays poses, and only the angle
        of each orientation error (not its axis) is computed.
        """
        p = self._check(p)
        k = self.kinematic(p)
        R, t = poe_forward_soa(self.error_model.twists(k), self.error_model.tool(k), self.joints(p))
        pts = np.take(self.points(p), self._targets, axis=-2)  # (..., N, 3)
        pt = [pts[..., a] for a in range(3)]
        y = [t[a] + R[a][0] * pt[0] + R[a][1] * pt[1] + R[a][2] * pt[2] for a in range(3)]
        X = self.tracker(p)
        if X is not None:
            Xs = [[X[..., a, b, None] for b in range(4)] for a in range(3)]
            y = [Xs[a][0] * y[0] + Xs[a][1] * y[1] + Xs[a][2] * y[2] + Xs[a][3] for a in range(3)]
            R = [[Xs[a][0] * R[0][b] + Xs[a][1] * R[1][b] + Xs[a][2] * R[2][b] for b in range(3)] for a in range(3)]
        m = self.measurements
        s_p, s_phi = self.weighting.scales
        sq = sum((m.positions[:, a] - y[a]) ** 2 for a in range(3)) * s_p**2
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
        r"""Weighted residual vector and its analytic Jacobian at one parameter vector.

        With :math:`x = g\,t` the predicted point in the base frame and :math:`(J_v, J_w)` the
        spatial Jacobian of the chain (eq. 7): :math:`dx = J_v - [x]_\times J_w` per kinematic
        parameter and :math:`dx = R\, dt` per target point; in the tracker's frame
        :math:`dy = R_{TB}\, dx`, and for the tracker block :math:`dy = R_{TB}(dv - [x]_\times dw)`
        with :math:`(dv, dw) = J_r(\delta\xi_{TB})\, d\delta\xi_{TB}`. Orientation rows take
        :math:`-J_r^{-1}(\delta\phi)` of the spatial rotation of the prediction. A compliance
        parameter k moves the chain like the joints it deflects: its spatial column is
        :math:`\sum_i \mathrm{Ad}(\prod_{l<i} e^{\hat\xi_l\theta_l})\,\xi_i\, B_{ik}(\theta)` at the
        effective angles (the torques' own change with the parameters is neglected,
        :mod:`pincal.kinematics.compliance`).

        Returns:
            ``r`` ``(N * m,)`` and ``J`` ``(N * m, B)`` with ``J = d r / d p``.
        """
        p = self._check(p)
        N = len(self.measurements)
        k = self.kinematic(p)
        Q = self.joints(p)
        T, Js = spatial_jacobian(self.error_model, k, Q)  # (N, 4, 4), (N, 6, Bk)
        if self._compliance_columns is not None:
            # d g / d p_c = sum_i (spatial column of joint i) B_i: the torques are held at the readings.
            Jc = np.einsum("nai,nik->nak", joint_columns(self.error_model.twists(k), Q), self._compliance_columns)
            Js = np.concatenate([Js, Jc], axis=2)
            chain = np.r_[np.arange(self.n_kinematic), np.arange(self.compliance_block.start, self.n_params)]
        else:
            chain = np.arange(self.n_kinematic)
        x = lie.act(T, self.points(p)[self._targets])  # predicted point, base frame
        Jy = np.zeros((N, 3, self.n_params))  # d(prediction)/dp
        Jw = np.zeros((N, 3, self.n_params))  # spatial rotation of the prediction per parameter
        Jy[:, :, chain] = Js[:, :3] - lie.hat3(x) @ Js[:, 3:]
        Jw[:, :, chain] = Js[:, 3:]
        if self.estimate_points:
            for target in range(len(self.tool_points)):
                rows = self._targets == target
                cols = slice(self.n_kinematic + 3 * target, self.n_kinematic + 3 * target + 3)
                Jy[rows, :, cols] = T[rows, :3, :3]
        X = self.tracker(p)
        y, R_pred = x, T[:, :3, :3]
        if X is not None:
            RX = X[:3, :3]
            Jy = np.einsum("ij,njb->nib", RX, Jy)
            Jw = np.einsum("ij,njb->nib", RX, Jw)
            Jx = lie.right_jacobian6(p[self.tracker_block])
            move = np.concatenate([np.broadcast_to(np.eye(3), (N, 3, 3)), -lie.hat3(x)], axis=2)
            Jy[:, :, self.tracker_block] = RX @ (move @ Jx)
            Jw[:, :, self.tracker_block] = RX @ Jx[3:]
            y = lie.act(X, x)
            R_pred = RX @ R_pred
        m = self.measurements
        s_p, s_phi = self.weighting.scales
        w = self._row_weights[:, None, None]
        blocks = [-(s_p * w) * Jy]
        dphi = None
        if m.rotations is not None:
            dphi = lie.log3(m.rotations @ np.swapaxes(R_pred, -1, -2))
            # log3(R_meas R^T exp(-dw)) = dphi - Jr^-1(dphi) dw to first order.
            blocks.append(-(s_phi * w) * (lie.right_jacobian3_inv(dphi) @ Jw))
        J = np.concatenate(blocks, axis=1).reshape(-1, self.n_params)
        return self.weigh(m.positions - y, dphi).reshape(-1), J

    def jacobian_matrix(self, p: ArrayLike) -> Array:
        """Only the Jacobian ``(N * m, B)`` of :meth:`jacobian` (for solvers that ask for it separately)."""
        return self.jacobian(p)[1]
