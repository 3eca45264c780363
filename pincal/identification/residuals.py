r"""A calibration problem: a kinematic chain and a kind of measurement, its residuals, Jacobian and eq. 13.

The chain (an :class:`~pincal.kinematics.error_model.ErrorModel` of the nominal POE model,
optionally with a joint-compliance block) gives the tool pose of every row,
:math:`T_j = g(\theta_j + B(\theta_j) p_c;\ p_k)` (eq. 1, eq. C1), with its spatial Jacobian
(eq. 7). The measurement kind (:mod:`pincal.identification.kinds`) turns the poses into residuals
with its own nuisance parameters: a tracker frame, reflector points, a sensor's mounting, fixed
targets. The parameter vector is ``[kinematic | nuisance | compliance]``.

Weighted residual of item m: :math:`r_m = w_m\,(s_p\,e_m^{pos},\ s_\phi\,e_m^{att})`, with the item
weight :math:`w_m` and the scales of :class:`Weighting` (lengths and angles). The paper's
fitness (eq. 13) is :math:`f = \sum_m |r_m|`; Levenberg-Marquardt minimises :math:`\sum_m |r_m|^2`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError, ShapeError
from pincal.identification.kinds.base import MeasurementKind
from pincal.identification.kinds.fixed_frame import BaseFrame
from pincal.kinematics.compliance import ComplianceBasis, GravityDeflection, with_compliance
from pincal.kinematics.error_model import ErrorModel, chain_jacobian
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
    r"""An error model, the measurements it must explain (through their kind) and the weighting.

    The parameter vector is ``[kinematic | nuisance | compliance]``:

    - the error model's parameters (``error_model.n_params``);
    - the measurement kind's nuisance parameters (``kind.n_params``: reflector points, a tracker
      frame, a sensor's mounting, fixed targets; :mod:`pincal.identification.kinds`);
    - with ``compliance``, its parameters :math:`p_c` [rad]: the chain is evaluated at the
      effective angles :math:`\theta_j + B(\theta_j)\, p_c` (:mod:`pincal.kinematics.compliance`, eq. C1).

    Args:
        error_model: the parameterisation of the kinematic errors.
        measurements: the measurement kind (e.g. :class:`~pincal.identification.kinds.TrackerFrame`),
            or a :class:`~pincal.measurements.MeasurementSet` of tool origins or poses in the base frame.
        weighting: residual weighting (default eq. 13, k1 = 100 mm^2/rad^2).
        compliance: the compliance block's basis (deflections under gravity), or None.
    """

    def __init__(
        self,
        error_model: ErrorModel,
        measurements: MeasurementKind | MeasurementSet,
        weighting: Weighting | None = None,
        *,
        compliance: ComplianceBasis | None = None,
    ) -> None:
        kind = measurements if isinstance(measurements, MeasurementKind) else BaseFrame(measurements)
        rows = kind.measurements
        n = error_model.nominal.n_joints
        if rows.joints.shape[1] != n:
            raise InputError(f"{rows.source}: {rows.joints.shape[1]} joint values per row, the chain has {n}")
        chain = error_model.nominal.joint_names
        if rows.joint_names and tuple(rows.joint_names) != tuple(chain):
            raise InputError(f"{rows.source}: joints {list(rows.joint_names)}, the chain's are {list(chain)}")
        if len(rows) == 0:
            raise InputError(f"{rows.source}: no measurement rows")
        self.error_model = error_model
        self.kind = kind
        self.weighting = weighting or Weighting()
        self.compliance = compliance
        self.Q = rows.joints
        self._compliance_columns = None if compliance is None else compliance.columns(self.Q)  # (N, n, n_c)
        # Layout of the parameter vector.
        self.n_kinematic = error_model.n_params
        n_rigid = self.n_kinematic + kind.n_params
        self.n_params = n_rigid + (0 if compliance is None else compliance.n_params)
        self.kinematic_block = slice(0, self.n_kinematic)
        self.nuisance_block = slice(self.n_kinematic, n_rigid)
        self.compliance_block = slice(n_rigid, self.n_params)
        self._chain_columns = np.r_[np.arange(self.n_kinematic), np.arange(n_rigid, self.n_params)]
        names = list(error_model.param_names) + list(kind.param_names)
        units = list(error_model.param_units) + list(kind.param_units)
        if compliance is not None:
            names += compliance.param_names
            units += compliance.param_units
        #: ``"block.label [unit]"`` per parameter.
        self.param_names: tuple[str, ...] = tuple(names)
        #: ``"rad"`` or ``"m"`` per parameter.
        self.param_units: tuple[str, ...] = tuple(units)
        layout = kind.layout
        s_p, s_phi = self.weighting.scales
        #: ``(R,)`` weight of every residual component: the length or angle scale times the item's weight.
        self.component_scales = (
            np.where(layout.component_angles, s_phi, s_p) * layout.item_weights[layout.component_item]
        )
        self._item_starts = layout.item_offsets[:-1]

    # ------------------------------------------------------------------ variants
    @property
    def measurements(self) -> MeasurementSet:
        """The rows."""
        return self.kind.measurements

    def with_measurements(self, measurements: MeasurementSet) -> CalibrationProblem:
        """The same problem (error model, kind and its start values, weighting, compliance) on other rows."""
        if measurements is self.measurements:
            return self
        return CalibrationProblem(
            self.error_model, self.kind.with_measurements(measurements), self.weighting, compliance=self.compliance
        )

    def with_kind(self, kind: MeasurementKind) -> CalibrationProblem:
        """The same chain and weighting with another measurement kind (e.g. :meth:`MeasurementKind.started`)."""
        return CalibrationProblem(self.error_model, kind, self.weighting, compliance=self.compliance)

    def with_chain(self, error_model: ErrorModel, compliance: ComplianceBasis | None) -> CalibrationProblem:
        """The same measurements and weighting with another error model and compliance block."""
        return CalibrationProblem(error_model, self.kind, self.weighting, compliance=compliance)

    # ------------------------------------------------------------------ sizes
    @property
    def has_orientation(self) -> bool:
        """The residuals include attitude components (full-pose data)."""
        return self.kind.has_orientation

    @property
    def n_residuals(self) -> int:
        """Length of the residual vector."""
        return self.kind.layout.n_components

    @property
    def n_distinct_residuals(self) -> int:
        """Residual components of the items that differ in configuration or target (repeated poses add no geometry)."""
        layout = self.kind.layout
        ids = self.measurements.configuration_ids[layout.item_rows]  # (M, r)
        targets = np.asarray(self.measurements.targets)[layout.item_rows]
        _, first = np.unique(np.concatenate([ids, targets], axis=1), axis=0, return_index=True)
        return int(np.diff(layout.item_offsets)[first].sum())

    @property
    def n_items(self) -> int:
        """Number of residual items (rows, or pairs of rows)."""
        return self.kind.layout.n_items

    def zero(self) -> Array:
        """The start: nominal kinematics, the kind's start values, a rigid robot."""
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

    def nuisance(self, p: ArrayLike) -> Array:
        """The measurement kind's part of ``p``."""
        return self._check(p)[..., self.nuisance_block]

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

    def poses(self, p: ArrayLike) -> Array:
        """Tool poses ``(..., N, 4, 4)`` in the base frame (eq. 1), for ``(B,)`` or ``(P, B)`` parameters."""
        p = self._check(p)
        k = self.kinematic(p)
        return poe_forward(self.error_model.twists(k), self.error_model.tool(k), self.joints(p))

    def state(self, p: ArrayLike) -> dict[str, object]:
        """The measurement kind's fitted quantities (tracker frame, points, mounting, targets) of one ``p``."""
        return self.kind.state(self.nuisance(p))

    # ------------------------------------------------------------------ errors
    def errors(self, p: ArrayLike) -> tuple[Array, Array | None]:
        """Per item, the position error vector ``(..., M, 3)`` [m] and attitude error ``(..., M, 3)`` [rad] or None.

        ``p`` may be ``(B,)`` or ``(P, B)`` (all parameter sets at once).
        """
        return self.kind.errors(self.poses(p), self.nuisance(p))

    def evaluate(self, p: ArrayLike) -> tuple[Array, Array, Array | None]:
        """Weighted residual components ``(..., R)`` and the error vectors of :meth:`errors`, from one evaluation."""
        e, dp, dphi = self.kind.evaluate(self.poses(p), self.nuisance(p))
        return self.component_scales * e, dp, dphi

    def weighted(self, p: ArrayLike) -> Array:
        """The weighted residual components ``(..., R)``."""
        return self.component_scales * self.kind.residuals(self.poses(p), self.nuisance(p))

    def residuals(self, p: ArrayLike) -> Array:
        """The weighted residual vector ``(R,)`` of one parameter vector."""
        return self.weighted(p)

    def item_norms(self, p: ArrayLike) -> Array:
        """The norm of each item's weighted residual, ``(..., M)``."""
        r = self.weighted(p)
        return np.sqrt(np.add.reduceat(r * r, self._item_starts, axis=-1))

    def fitness(self, p: ArrayLike) -> Array:
        r"""Eq. 13, :math:`f = \sum_m |r_m|`, for ``(B,)`` or ``(P, B)`` parameters (the optimizers' hot loop)."""
        return self.item_weighted_norms(p).sum(axis=-1)

    def error_norms(self, p: ArrayLike) -> tuple[Array, Array | None]:
        """Per item, the position error's length [m] and the attitude error's angle [rad] (or None), ``(..., M)``.

        What eq. 13 and the metrics need, for ``(B,)`` or ``(P, B)`` parameters, without the error vectors.
        """
        p = self._check(p)
        k = self.kinematic(p)
        R, t = poe_forward_soa(self.error_model.twists(k), self.error_model.tool(k), self.joints(p))
        return self.kind.error_norms_soa(R, t, self.nuisance(p))

    def item_weighted_norms(self, p: ArrayLike) -> Array:
        """``(..., M)`` norm of each item's weighted residual, from :meth:`error_norms`."""
        s_p, s_phi = self.weighting.scales
        position, angle = self.error_norms(p)
        squares = (s_p * position) ** 2 if angle is None else (s_p * position) ** 2 + (s_phi * angle) ** 2
        return self.kind.layout.item_weights * np.sqrt(squares)

    def cost(self, p: ArrayLike) -> Array:
        r"""Least-squares cost :math:`\sum_m |r_m|^2` for ``(B,)`` or ``(P, B)`` parameters."""
        r = self.weighted(p)
        return np.einsum("...i,...i->...", r, r)

    # ------------------------------------------------------------------ Jacobian
    def jacobian(self, p: ArrayLike) -> tuple[Array, Array]:
        r"""Weighted residual vector and its analytic Jacobian at one parameter vector.

        The chain's spatial Jacobian (eq. 7) :math:`J_s` per row, extended by the compliance
        columns (a compliance parameter moves the chain like the joints it deflects:
        :math:`\sum_i \mathrm{Ad}(\prod_{l<i} e^{\hat\xi_l\theta_l})\,\xi_i\, B_{ik}(\theta)` at the
        effective angles, the torques held at the readings), is mapped through the kind's
        derivative with respect to each row's tool pose; the kind gives the nuisance columns.

        Returns:
            ``r`` ``(R,)`` and ``J`` ``(R, B)`` with ``J = d r / d p``.
        """
        p = self._check(p)
        T, Js, C = chain_jacobian(self.error_model, self.kinematic(p), self.joints(p))
        if self._compliance_columns is not None:
            Js = np.concatenate([Js, np.einsum("nai,nik->nak", C, self._compliance_columns)], axis=2)
        lin = self.kind.linearise(T, self.nuisance(p))
        J = np.empty((self.n_residuals, self.n_params))
        n_chain = Js.shape[2]
        for block in lin.blocks:
            acc = np.zeros((block.n_items, block.dimension, n_chain))
            for term in block.terms:
                rows = Js if term.rows is None else Js[term.rows]
                acc += np.einsum("mdk,mkb->mdb", term.G, rows)
            J[block.start : block.stop, self._chain_columns] = acc.reshape(-1, n_chain)
        if lin.coupling is not None:  # a rank-one term that reads every row
            u, v = lin.coupling
            J[:, self._chain_columns] += np.outer(u, np.einsum("nk,nkb->b", v, Js))
        J[:, self.nuisance_block] = lin.nuisance
        J *= self.component_scales[:, None]
        return self.component_scales * lin.residuals, J

    def held_out(self, measurements: MeasurementSet) -> HeldOutRows:
        """This problem's predictions of other rows (a validation set), with the fitted nuisance carried over."""
        return HeldOutRows(self, measurements)

    def jacobian_matrix(self, p: ArrayLike) -> Array:
        """Only the Jacobian ``(R, B)`` of :meth:`jacobian` (for solvers that ask for it separately)."""
        return self.jacobian(p)[1]


class HeldOutRows:
    """A calibration problem's predictions of rows it was not fitted to (validation rows).

    The chain (kinematics and compliance) is the problem's; the measurement kind takes the
    validation rows (:meth:`MeasurementKind.for_validation`) and carries the fitted nuisance
    parameters over (:meth:`MeasurementKind.carry`), fitting with the model held fixed what the
    identification rows never saw (a new fixed target).

    Args:
        problem: the problem the parameters belong to.
        measurements: the rows to predict.
    """

    def __init__(self, problem: CalibrationProblem, measurements: MeasurementSet) -> None:
        self.problem = problem
        self.target = problem.with_kind(problem.kind.for_validation(measurements))

    @property
    def measurements(self) -> MeasurementSet:
        """The rows predicted."""
        return self.target.measurements

    def parameters(self, p: ArrayLike) -> Array:
        """The validation problem's parameter vector of the problem's ``p`` (one vector)."""
        p = self.problem._check(p)
        target = self.target
        pv = np.zeros(target.n_params)
        pv[target.kinematic_block] = self.problem.kinematic(p)
        pv[target.compliance_block] = p[self.problem.compliance_block]
        nu = self.problem.nuisance(p)
        pv[target.nuisance_block] = self.problem.kind.carry(nu, target.poses(pv), target.kind)
        return pv

    def errors(self, p: ArrayLike) -> tuple[Array, Array | None]:
        """Per item, the position error vector ``(M, 3)`` [m] and attitude error or None, at the problem's ``p``."""
        return self.target.errors(self.parameters(p))
