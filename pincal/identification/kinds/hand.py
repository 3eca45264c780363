r"""A sensor on the hand: fixed targets measured in the frame of a sensor mounted on the tool.

A scanner or camera on the flange reads, in row j, the position :math:`y_j` [m] of target
:math:`k_j` in the sensor's own frame (optionally the target's orientation :math:`R^s_j` in that
frame). The targets stay where they are. Unknown besides the kinematics: the sensor's mounting
(tool-from-sensor) :math:`M = M_0 \exp(\hat\mu)` (right perturbation of the start :math:`M_0`,
``sensor_pose``; :math:`\mu = (v, \omega)`), and each target's position
:math:`P_k = P_k^0 + \delta P_k` in the base frame (with orientation readings also its orientation
:math:`R_k = R_k^0 \exp(\rho_k)`). With :math:`S_j = T_j M` the sensor's pose, a row's residuals
are the reading minus its prediction, in the sensor's frame:

.. math:: r_j = y_j - S_j^{-1} P_{k_j} \ \ [m], \qquad
          r^{\phi}_j = \log_3\big(R^s_j\,(R_{S_j}^T R_{k_j})^T\big)\ \ [rad].

Their lengths are the base-frame distance from the target's centre to where the model puts the
reading, :math:`|S_j y_j - P_{k_j}|`, and the angle between the read and the fitted orientation:
:meth:`HandSensor.errors` gives those vectors in the base frame (:math:`R_{S_j} r_j`,
:math:`R_{S_j} r^\phi_j`). In the sensor's frame the residuals do not change at all when the base
frame moves (the targets with it), so that the identifiability scan sees the base as the exact
gauge it is (base-frame vectors would turn with it, and a fit with residuals left would seem to
see the base's rotation).

Derivatives, for a spatial twist :math:`\xi = (v, \omega)` of :math:`T_j` (which moves
:math:`S_j` by the same spatial twist): :math:`dr = R_{S_j}^T (v - [P_k]_\times\omega)`,
:math:`dr^\phi = J_r^{-1}(r^\phi) R_{S_j}^T\omega`; for the mounting, :math:`M\exp(J_r(\mu)\,d\mu)`
is the spatial twist :math:`\mathrm{Ad}(S_j) J_r(\mu)\,d\mu` of :math:`S_j`, so its columns are the
chain term times :math:`\mathrm{Ad}(S_j) J_r(\mu)`; for a target, :math:`dr = -R_{S_j}^T d\delta P_k`
and :math:`dr^\phi = -J_r^{-1}(r^\phi) R_{S_j}^T R_k J_r(\rho_k)\,d\rho_k`.

Gauge: the data cannot tell where the base frame is (the targets move with it: :meth:`HandSensor.rebase`),
and a reading is a length, so they fix the scale. The mounting and the kinematics' tool
transform are redundant (only :math:`g_{SH} M` is seen): the identifiability scan offers the
mounting a place first, so that the tool transform stays nominal and the mounting absorbs it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.hand_eye import hand_eye_start, target_means
from pincal.identification.kinds.base import (
    CandidateRows,
    ChainTerm,
    KindLayout,
    Linearisation,
    MeasurementKind,
    ResidualBlock,
    state_array,
)
from pincal.identification.kinds.drawing import Drawing, Feature
from pincal.identification.sensor_poses import candidate_readings, plan_sensor_views
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet

_POSITION = (False, False, False)
_POSE = (False, False, False, True, True, True)
_MOUNT = 6


def as_transform(pose: ArrayLike | pin.SE3, what: str = "sensor_pose") -> Array:
    """A rigid transform ``(4, 4)`` from a ``pin.SE3`` or a 4x4 matrix [m], checked.

    Raises:
        InputError: not a 4x4 rigid transform with finite entries.
    """
    T = pose.homogeneous if isinstance(pose, pin.SE3) else np.array(pose, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-12:
        raise InputError(f"{what}: expected a pin.SE3 or a 4x4 rigid transform [m], got {np.shape(T)}")
    lie.check_rotations(T[None, :3, :3], what)
    return T


class HandSensor(MeasurementKind):
    """Fixed targets read by a sensor on the tool (module docstring); its mounting and the targets estimated.

    Args:
        measurements: the rows: each target's position (and orientation) in the sensor's frame.
        sensor_pose: start value :math:`M_0` of the tool-from-sensor transform (``pin.SE3`` or
            4x4 [m]); default a closed-form estimate from the rows (:meth:`started`), else the identity.
        target_labels: the targets the parameters hold, in order (default those the rows see).
        targets: ``(K, 4, 4)`` start poses of the targets in the base frame (default:
            :meth:`started` computes them on the nominal model).
        pose_targets: the targets have orientations (default: the rows have them). Rows with
            orientations need it; position-only rows may keep it (the predicted-accuracy rows).
    """

    name = "hand"
    fixes_base = False
    fixes_scale = True

    @classmethod
    def options(cls) -> tuple[str, ...]:
        """``sensor_pose``."""
        return ("sensor_pose",)

    def __init__(
        self,
        measurements: MeasurementSet,
        sensor_pose: ArrayLike | pin.SE3 | None = None,
        target_labels: tuple[str, ...] | None = None,
        targets: ArrayLike | None = None,
        pose_targets: bool | None = None,
    ) -> None:
        super().__init__(measurements)
        self._mount_given = sensor_pose is not None
        #: Start value of the tool-from-sensor transform (4x4).
        self.mount0: Array = np.eye(4) if sensor_pose is None else as_transform(sensor_pose)
        #: Labels of the targets whose poses the parameters hold, in order.
        self.target_labels: tuple[str, ...] = (
            measurements.used_labels if target_labels is None else tuple(target_labels)
        )
        K = len(self.target_labels)
        self.pose_targets = measurements.has_orientation if pose_targets is None else bool(pose_targets)
        if measurements.has_orientation and not self.pose_targets:
            raise InputError(f"{measurements.source}: rows with orientations need targets with orientations")
        self._started = targets is not None
        start = np.tile(np.eye(4), (K, 1, 1)) if targets is None else np.array(targets, dtype=float)
        if start.shape != (K, 4, 4):
            raise InputError(f"targets: expected ({K}, 4, 4) start poses, one per target, got {start.shape}")
        #: ``(K, 4, 4)`` start poses of the targets in the base frame.
        self.targets0 = start
        self._index = measurements.target_index(self.target_labels)
        dimension = 6 if measurements.has_orientation else 3
        self._layout = KindLayout.rows(
            len(measurements), dimension, _POSE if dimension == 6 else _POSITION, measurements.weights
        )
        self._per_target = 6 if self.pose_targets else 3
        names = [f"sensor.dv{a} [m]" for a in "xyz"] + [f"sensor.dw{a} [rad]" for a in "xyz"]
        for label in self.target_labels:
            names += [f"target_{label}.d{a} [m]" for a in "xyz"]
            if self.pose_targets:
                names += [f"target_{label}.dw{a} [rad]" for a in "xyz"]
        self._names = tuple(names)

    # ------------------------------------------------------------------ layout
    @property
    def param_names(self) -> tuple[str, ...]:
        """``sensor.dv*``, ``sensor.dw*`` (the mounting), then per target ``target_<label>.d*`` (and ``.dw*``)."""
        return self._names

    @property
    def param_units(self) -> tuple[str, ...]:
        """``"m"`` for translations, ``"rad"`` for rotations."""
        return tuple("rad" if "[rad]" in n else "m" for n in self._names)

    @property
    def layout(self) -> KindLayout:
        """One item per row: 3 position components, then 3 attitude components with orientations."""
        return self._layout

    # ------------------------------------------------------------------ the nuisance quantities
    def _target_block(self, nu: Array) -> Array:
        return nu[..., _MOUNT:].reshape(nu.shape[:-1] + (len(self.target_labels), self._per_target))

    def mount(self, nu: ArrayLike) -> Array:
        r"""Tool-from-sensor transforms ``(..., 4, 4)``: :math:`M_0 \exp(\hat\mu)`."""
        return self.mount0 @ lie.exp6(np.asarray(nu, dtype=float)[..., :_MOUNT])

    def target_positions(self, nu: ArrayLike) -> Array:
        """Target positions ``(..., K, 3)`` in the base frame [m]."""
        return self.targets0[:, :3, 3] + self._target_block(np.asarray(nu, dtype=float))[..., :3]

    def target_rotations(self, nu: ArrayLike) -> Array | None:
        r"""Target orientations ``(..., K, 3, 3)`` in the base frame, :math:`R_k^0 \exp(\rho_k)`; None without."""
        if not self.pose_targets:
            return None
        return self.targets0[:, :3, :3] @ lie.exp3(self._target_block(np.asarray(nu, dtype=float))[..., 3:])

    # ------------------------------------------------------------------ residuals
    def _predict(self, T: Array, nu: Array) -> tuple[Array, Array, Array | None]:
        """Sensor poses ``(..., N, 4, 4)``, residuals in the sensor's frame ``(..., N, 3)``, attitude residuals."""
        S = T @ self.mount(nu)[..., None, :, :]
        Rt = np.swapaxes(S[..., :3, :3], -1, -2)
        P = np.take(self.target_positions(nu), self._index, axis=-2)
        r = self.measurements.positions - np.einsum("...ij,...j->...i", Rt, P - S[..., :3, 3])
        rotations = self.measurements.rotations
        if rotations is None:
            return S, r, None
        Rk = np.take(self.target_rotations(nu), self._index, axis=-3)  # type: ignore[arg-type]
        return S, r, lie.log3(rotations @ np.swapaxes(Rk, -1, -2) @ S[..., :3, :3])

    def errors(self, T: Array, nu: Array) -> tuple[Array, Array | None]:
        """Base frame: ``dp (..., N, 3)`` [m] (:math:`S_j y_j - P_k`), ``dphi (..., N, 3)`` [rad] or None."""
        return self.evaluate(T, nu)[1:]

    def residuals(self, T: Array, nu: Array) -> Array:
        """``(..., N * d)``: each row's residual in the sensor's frame, then (orientations) its attitude residual."""
        _, r, r_phi = self._predict(T, np.asarray(nu, dtype=float))
        e = r if r_phi is None else np.concatenate([r, r_phi], axis=-1)
        return e.reshape(e.shape[:-2] + (-1,))

    def evaluate(self, T: Array, nu: Array) -> tuple[Array, Array, Array | None]:
        """The residual components and the base-frame ``dp``, ``dphi`` from one prediction."""
        S, r, r_phi = self._predict(T, np.asarray(nu, dtype=float))
        R = S[..., :3, :3]
        dp = np.einsum("...ij,...j->...i", R, r)
        dphi = None if r_phi is None else np.einsum("...ij,...j->...i", R, r_phi)
        e = r if r_phi is None else np.concatenate([r, r_phi], axis=-1)
        return e.reshape(e.shape[:-2] + (-1,)), dp, dphi

    def linearise(self, T: Array, nu: Array) -> Linearisation:
        """Residuals and derivatives (module docstring)."""
        nu = np.asarray(nu, dtype=float)
        N = len(self.measurements)
        S, r, r_phi = self._predict(T, nu)
        Rt = np.swapaxes(S[:, :3, :3], 1, 2)
        P = self.target_positions(nu)[self._index]
        d = 3 if r_phi is None else 6
        G = np.zeros((N, d, 6))
        G[:, :3, :3] = Rt
        G[:, :3, 3:] = -Rt @ lie.hat3(P)
        if r_phi is not None:
            Jinv_Rt = lie.right_jacobian3_inv(r_phi) @ Rt
            G[:, 3:, 3:] = Jinv_Rt
        nuisance = np.zeros((N, d, self.n_params))
        nuisance[:, :, :_MOUNT] = G @ lie.adjoint(S) @ lie.right_jacobian6(nu[:_MOUNT])
        block = self._target_block(nu)
        Rk = self.target_rotations(nu)
        for k in range(len(self.target_labels)):
            rows = self._index == k
            start = _MOUNT + self._per_target * k
            nuisance[rows, :3, start : start + 3] = -Rt[rows]
            if r_phi is not None and Rk is not None:
                J = Jinv_Rt[rows] @ Rk[k] @ lie.right_jacobian3(block[k, 3:])
                nuisance[rows, 3:, start + 3 : start + 6] = -J
        e = r if r_phi is None else np.concatenate([r, r_phi], axis=-1)
        blocks = (ResidualBlock(0, N, d, (ChainTerm(None, G),)),)
        return Linearisation(e.reshape(-1), blocks, nuisance.reshape(N * d, self.n_params))

    # ------------------------------------------------------------------ start, gauge, validation
    def _copy(self, measurements: MeasurementSet, labels: tuple[str, ...], targets: Array) -> HandSensor:
        kind = HandSensor(measurements, self.mount0, labels, targets, self.pose_targets)
        kind._mount_given, kind._started = self._mount_given, self._started
        return kind

    def with_measurements(self, measurements: MeasurementSet) -> HandSensor:
        """The same mounting, targets and settings on other rows (of the same targets)."""
        return self._copy(measurements, self.target_labels, self.targets0)

    def started(self, nominal: PoeModel) -> HandSensor:
        """Closed-form start values on the nominal model (:mod:`pincal.identification.hand_eye`).

        The mounting from the rows when no ``sensor_pose`` was given; the targets as the
        weighted means of :math:`T_j M_0 y_j` (their orientations as the rotation means).
        """
        if self._started:
            return self
        m = self.measurements
        T = nominal.forward(m.joints)
        K = len(self.target_labels)
        mount = self.mount0
        if not self._mount_given:
            mount = hand_eye_start(T, m.readings, self._index, K, m.weights, m.rotations)
        positions, rotations = target_means(T, mount, m.readings, self._index, K, m.weights, m.rotations)
        targets = np.tile(np.eye(4), (K, 1, 1))
        targets[:, :3, 3] = positions
        if rotations is not None:
            targets[:, :3, :3] = rotations
        kind = HandSensor(m, mount, self.target_labels, targets, self.pose_targets)
        kind._mount_given = self._mount_given
        return kind

    def rebase(self, nu: Array, X: Array) -> Array:
        r"""Targets moved with the base, :math:`P_k \to X P_k`, :math:`R_k \to R_X R_k` (the mounting unchanged).

        With the tool poses :math:`X T_j` the residuals (sensor frame) are unchanged; the
        base-frame error vectors of :meth:`errors` turn by :math:`R_X`.
        """
        out = np.array(nu, dtype=float)
        block = self._target_block(out)  # a view into out
        block[:, :3] = lie.act(X, self.target_positions(nu)) - self.targets0[:, :3, 3]
        rotations = self.target_rotations(nu)
        if rotations is not None:
            R0 = self.targets0[:, :3, :3]
            block[:, 3:] = lie.log3(np.swapaxes(R0, -1, -2) @ X[:3, :3] @ rotations)
        return out

    def for_validation(self, measurements: MeasurementSet) -> HandSensor:
        """The kind on validation rows: the targets they see (those identification never saw start at the origin)."""
        labels = measurements.used_labels
        known = {label: k for k, label in enumerate(self.target_labels)}
        targets = np.array([self.targets0[known[label]] if label in known else np.eye(4) for label in labels])
        return self._copy(measurements, labels, targets.reshape(len(labels), 4, 4))

    def carry(self, nu: Array, T: Array, validation: MeasurementKind) -> Array:
        """The mounting carried over; targets seen in identification too; the others fitted with the model held.

        A new target's least-squares position (and orientation) with the kinematics and the
        mounting fixed is the weighted mean of where the rows put it.
        """
        if not isinstance(validation, HandSensor):
            raise TypeError("a hand-sensor calibration validates on hand-sensor rows")
        out = np.zeros(validation.n_params)
        out[:_MOUNT] = nu[:_MOUNT]
        own = self._target_block(np.asarray(nu, dtype=float))
        theirs = validation._target_block(out)  # a view into out
        known = {label: k for k, label in enumerate(self.target_labels)}
        new = [k for k, label in enumerate(validation.target_labels) if label not in known]
        for k, label in enumerate(validation.target_labels):
            if label in known:
                theirs[k] = own[known[label]]
        if new:
            m = validation.measurements
            positions, rotations = target_means(
                T, self.mount(nu), m.readings, validation._index, len(validation.target_labels), m.weights, m.rotations
            )
            for k in new:
                theirs[k, :3] = positions[k]
                if rotations is not None:
                    theirs[k, 3:] = lie.log3(rotations[k])
        return out

    def workspace(self, Q: Array) -> HandSensor:
        """Position-only rows at ``Q`` reading the first target's mean reading (same nuisance layout).

        Their residual is the distance from the first target's centre to where the calibrated
        model and mounting put that reading: the quantity validation rows report.
        """
        m = self.measurements
        rows = self._index == 0
        reading = m.readings[rows].mean(axis=0) if np.any(rows) else np.zeros(3)
        probe = MeasurementSet(
            Q,
            np.tile(reading, (len(Q), 1)),
            targets=np.zeros(len(Q), dtype=int),
            target_labels=self.target_labels,
        )
        kind = HandSensor(probe, self.mount0, self.target_labels, self.targets0, self.pose_targets)
        kind._started = True
        return kind

    def state(self, nu: Array) -> dict[str, Any]:
        """The fitted mounting and targets (SI).

        ``sensor_pose`` (4x4 tool-from-sensor [m]), ``target_labels``, ``target_positions``
        ``(K, 3)`` [m] in the base frame and, with orientations, ``target_rotations`` ``(K, 3, 3)``.
        """
        out: dict[str, Any] = {
            "sensor_pose": self.mount(nu),
            "target_labels": self.target_labels,
            "target_positions": np.array(self.target_positions(nu)),
        }
        rotations = self.target_rotations(nu)
        if rotations is not None:
            out["target_rotations"] = np.array(rotations)
        return out

    def describe(self) -> str:
        """What the rows measure."""
        what = "poses" if self.measurements.has_orientation else "positions"
        return f"fixed targets' {what} read by a sensor on the tool (its mounting and the targets estimated)"

    # ------------------------------------------------------------------ drawing, choosing poses
    @classmethod
    def from_state(cls, measurements: MeasurementSet, state: Mapping[str, Any]) -> HandSensor:
        """The kind started at the state's ``sensor_pose``, ``target_positions`` (and ``target_rotations``)."""
        labels = tuple(str(label) for label in state.get("target_labels") or measurements.used_labels)
        targets = np.tile(np.eye(4), (len(labels), 1, 1))
        targets[:, :3, 3] = state_array(state, "target_positions", (len(labels), 3))
        rotations = state.get("target_rotations") is not None
        if rotations:
            targets[:, :3, :3] = state_array(state, "target_rotations", (len(labels), 3, 3))
        mount = state_array(state, "sensor_pose", (4, 4))
        return cls(measurements, mount, labels, targets, rotations)

    def drawing(self, T: Array, nu: Array) -> Drawing:
        """Where the model puts each reading, :math:`S_j y_j`, against its target's centre; the targets as points."""
        nu = np.asarray(nu, dtype=float)
        predicted = lie.act(T @ self.mount(nu), self.measurements.readings)
        centres = self.target_positions(nu)
        features = tuple(Feature(label, "point", centres[k]) for k, label in enumerate(self.target_labels))
        return Drawing(
            predicted,
            centres[self._index],
            np.arange(len(self.measurements)),
            features,
            self._index.copy(),
            expected_label="target",
            expected_name="target centre (fitted)",
            predicted_name="predicted target position",
        )

    @classmethod
    def candidate_options(cls) -> tuple[str, ...]:
        """``targets`` ``(K, 3)`` [m] (base frame), ``sensor_pose`` (4x4 [m]), ``range_m`` [m], ``orientation``."""
        return ("targets", "sensor_pose", "range_m", "orientation")

    @classmethod
    def candidate_rows(
        cls,
        nominal: PoeModel,
        Q: Array,
        targets: ArrayLike | None = None,
        sensor_pose: ArrayLike | pin.SE3 | None = None,
        range_m: float | None = None,
        orientation: bool | None = True,
        **others: Any,
    ) -> CandidateRows:
        """A row per candidate and target it sees (:func:`~pincal.identification.sensor_poses.candidate_readings`).

        ``others`` must be None (:meth:`candidate_settings`).
        """
        cls.candidate_settings(**others)
        mount = np.eye(4) if sensor_pose is None else as_transform(sensor_pose)
        rows, poses, candidate = candidate_readings(nominal, Q, targets, mount, range_m, orientation is not False)
        return CandidateRows(cls(rows, mount, rows.target_labels, poses, orientation is not False), candidate)

    @classmethod
    def candidate_configurations(
        cls,
        nominal: PoeModel,
        n: int,
        rng: np.random.Generator,
        workspace: tuple[Array, Array] | None = None,
        joint_bounds: tuple[Array, Array] | None = None,
        targets: ArrayLike | None = None,
        sensor_pose: ArrayLike | pin.SE3 | None = None,
        range_m: float | None = None,
        orientation: bool | None = True,
        **others: Any,
    ) -> Array:
        """Views of the targets from every side the arm reaches (:mod:`pincal.identification.sensor_poses`)."""
        cls.candidate_settings(**others)
        mount = np.eye(4) if sensor_pose is None else as_transform(sensor_pose)
        return plan_sensor_views(nominal, targets, mount, n, rng, range_m, workspace, joint_bounds)
