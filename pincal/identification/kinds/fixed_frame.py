r"""Readings of the tool in a fixed frame: the robot's base frame, or a laser tracker's own.

Row j measures target :math:`k_j` (a reflector on the tool, or the tool origin) at the point
:math:`t_{k}` of the tool frame, and for full-pose rows the tool's orientation:

.. math:: \delta p_j = y_j - X\,T_j\,t_{k_j} \ \ [m], \qquad
          \delta\phi_j = \log_3\big(R_j^{meas}\,(R_X R_j)^T\big)\ \ [rad],

with :math:`X = I` in the base frame (:class:`BaseFrame`) and the tracker-from-base transform
:math:`X = X_0 \exp(\delta\xi_X)` (right perturbation, estimated) in the tracker's frame
(:class:`TrackerFrame`). Not the linear part of :math:`\log_6(g^{meas} g^{-1})` that the paper
uses, which differs from the position error by :math:`p\times\delta\phi` (docs/method.md).

Nuisance parameters: with ``estimate_points``, :math:`t_k = t_k^0 + \delta t_k` [m] per target;
in the tracker frame also :math:`\delta\xi_X` (6). Derivatives, for a spatial twist
:math:`\xi = (v, \omega)` of :math:`T_j` and :math:`x = T_j t`:
:math:`d\,\delta p = -R_X (v - [x]_\times\omega)`, :math:`d\,\delta\phi = -J_r^{-1}(\delta\phi)\,R_X\,\omega`;
for the point :math:`d\,\delta p = -R_X R_j\, d\delta t`; for the tracker, with
:math:`(dv, d\omega) = J_r(\delta\xi_X)\,d\delta\xi_X`, :math:`d\,\delta p = -R_X (dv - [x]_\times d\omega)`
and :math:`d\,\delta\phi = -J_r^{-1}(\delta\phi) R_X\, d\omega`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.kinds.base import (
    CandidateRows,
    ChainTerm,
    KindLayout,
    Linearisation,
    MeasurementKind,
    ResidualBlock,
    state_array,
)
from pincal.identification.kinds.drawing import Drawing
from pincal.identification.tracker import initial_registration, point_estimates
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet

#: A reflector's (or a probe's) point lies within this distance of the tool frame [m].
MAX_TOOL_POINT_M = 10.0

_POSITION = (False, False, False)
_POSE = (False, False, False, True, True, True)


class BaseFrame(MeasurementKind):
    """Tool points (and orientations) measured in the robot's base frame.

    Args:
        measurements: the rows.
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m], in the order of
            ``target_labels`` (the start value when estimated); default the tool origin.
        estimate_points: make the target points nuisance parameters.
        target_labels: the targets the points belong to (default those the rows measure, in
            label order); rows are matched to them by label.
    """

    name = "base"

    @classmethod
    def options(cls) -> tuple[str, ...]:
        """``tool_points`` and ``estimate_points``."""
        return ("tool_points", "estimate_points")

    def __init__(
        self,
        measurements: MeasurementSet,
        tool_points: ArrayLike | None = None,
        estimate_points: bool = False,
        target_labels: tuple[str, ...] | None = None,
    ) -> None:
        super().__init__(measurements)
        if not measurements.has_readings:
            raise InputError(
                f"{measurements.source}: rows without a reading (touch probe, ball bar) have no point to measure in "
                f"the {self.name} frame: use frame 'probe' (--frame probe), or 'ball-bar' for pairs only"
            )
        #: Labels of the targets whose points the parameters hold, in order.
        self.target_labels: tuple[str, ...] = (
            measurements.used_labels if target_labels is None else tuple(target_labels)
        )
        n_targets = len(self.target_labels)
        points = np.zeros((n_targets, 3)) if tool_points is None else np.asarray(tool_points, dtype=float)
        if points.shape != (n_targets, 3):
            raise InputError(
                f"tool_points: expected ({n_targets}, 3) points [m], one per reflector "
                f"{', '.join(self.target_labels)}, got shape {points.shape}"
            )
        if not np.all(np.abs(points) <= MAX_TOOL_POINT_M):  # NaN fails too
            raise InputError(
                f"tool_points: expected finite points within {MAX_TOOL_POINT_M:g} m of the tool frame, "
                f"got {points.tolist()}"
            )
        self.tool_points = points
        self._points_given = tool_points is not None
        self.estimate_points = bool(estimate_points)
        self._targets = measurements.target_index(self.target_labels)
        if measurements.rotations is not None:
            self._rotations_soa = [[measurements.rotations[:, a, b] for b in range(3)] for a in range(3)]
        dimension = 6 if measurements.has_orientation else 3
        self._layout = KindLayout.rows(
            len(measurements), dimension, _POSE if dimension == 6 else _POSITION, measurements.weights
        )
        names: list[str] = []
        if self.estimate_points:
            for label in self.target_labels:
                names += [f"target_{label}.d{a} [m]" for a in "xyz"]
        self._names = tuple(names)

    # ------------------------------------------------------------------ layout
    @property
    def param_names(self) -> tuple[str, ...]:
        """``target_<label>.d<axis> [m]`` per estimated point coordinate (then the tracker's, if any)."""
        return self._names

    @property
    def param_units(self) -> tuple[str, ...]:
        """``"m"`` for the points (``"m"`` then ``"rad"`` for the tracker's twist)."""
        return tuple("rad" if ".dw" in n else "m" for n in self._names)

    @property
    def layout(self) -> KindLayout:
        """One item per row: 3 position components, then 3 attitude components for full poses."""
        return self._layout

    @property
    def n_point_params(self) -> int:
        """3 per target with ``estimate_points``, else 0."""
        return 3 * len(self.tool_points) if self.estimate_points else 0

    # ------------------------------------------------------------------ the nuisance quantities
    def points(self, nu: ArrayLike) -> Array:
        """Target points ``(..., K, 3)`` in the tool frame [m]."""
        nu = np.asarray(nu, dtype=float)
        if not self.estimate_points:
            return np.broadcast_to(self.tool_points, nu.shape[:-1] + self.tool_points.shape)
        return self.tool_points + nu[..., : self.n_point_params].reshape(nu.shape[:-1] + (-1, 3))

    def frame(self, nu: ArrayLike) -> Array | None:
        """The measurement-from-base transform ``(..., 4, 4)``; None in the base frame."""
        return None

    # ------------------------------------------------------------------ residuals
    def _predict(self, T: Array, nu: Array) -> tuple[Array, Array]:
        pts = np.take(self.points(nu), self._targets, axis=-2)  # (..., N, 3)
        y = lie.act(T, pts)
        R = T[..., :3, :3]
        X = self.frame(nu)
        if X is not None:
            y = lie.act(X[..., None, :, :], y)
            R = X[..., None, :3, :3] @ R
        return y, R

    def errors(self, T: Array, nu: Array) -> tuple[Array, Array | None]:
        """``dp (..., N, 3)`` [m] and ``dphi (..., N, 3)`` [rad] (None without orientation)."""
        y, R = self._predict(T, np.asarray(nu, dtype=float))
        m = self.measurements
        dp = m.readings - y
        if m.rotations is None:
            return dp, None
        return dp, lie.log3(m.rotations @ np.swapaxes(R, -1, -2))

    def residuals(self, T: Array, nu: Array) -> Array:
        """``(..., N * d)``: each row's ``dp`` then (full pose) ``dphi``."""
        return self.evaluate(T, nu)[0]

    def evaluate(self, T: Array, nu: Array) -> tuple[Array, Array, Array | None]:
        """The residual components and ``dp``, ``dphi`` from one prediction."""
        dp, dphi = self.errors(T, nu)
        e = dp if dphi is None else np.concatenate([dp, dphi], axis=-1)
        return e.reshape(e.shape[:-2] + (-1,)), dp, dphi

    def error_norms_soa(self, R: list[list[Array]], t: list[Array], nu: Array) -> tuple[Array, Array | None]:
        """Position error lengths and attitude error angles from the pose components (no 4x4 matrix, no log3)."""
        nu = np.asarray(nu, dtype=float)
        pts = np.take(self.points(nu), self._targets, axis=-2)  # (..., N, 3)
        pt = [pts[..., a] for a in range(3)]
        y = [t[a] + R[a][0] * pt[0] + R[a][1] * pt[1] + R[a][2] * pt[2] for a in range(3)]
        X = self.frame(nu)
        if X is not None:
            Xs = [[X[..., a, b, None] for b in range(4)] for a in range(3)]
            y = [Xs[a][0] * y[0] + Xs[a][1] * y[1] + Xs[a][2] * y[2] + Xs[a][3] for a in range(3)]
            R = [[Xs[a][0] * R[0][b] + Xs[a][1] * R[1][b] + Xs[a][2] * R[2][b] for b in range(3)] for a in range(3)]
        m = self.measurements
        position = np.sqrt(sum((m.readings[:, a] - y[a]) ** 2 for a in range(3)))
        if m.rotations is None:
            return position, None
        Rm = self._rotations_soa
        # M = R_meas R^T: its trace and skew part give the angle of the attitude error.
        trace = sum(Rm[a][b] * R[a][b] for a in range(3) for b in range(3))
        skew = [sum(Rm[j][c] * R[i][c] - Rm[i][c] * R[j][c] for c in range(3)) for i, j in ((1, 2), (2, 0), (0, 1))]
        sin_norm = 0.5 * np.sqrt(skew[0] ** 2 + skew[1] ** 2 + skew[2] ** 2)
        return position, np.arctan2(sin_norm, np.clip(0.5 * (trace - 1.0), -1.0, 1.0))

    def linearise(self, T: Array, nu: Array) -> Linearisation:
        """Residuals and derivatives (module docstring)."""
        nu = np.asarray(nu, dtype=float)
        N = len(self.measurements)
        points = self.points(nu)
        x = lie.act(T, points[self._targets])  # predicted point, base frame
        X = self.frame(nu)
        RX = np.eye(3) if X is None else X[:3, :3]
        move = np.concatenate([np.broadcast_to(np.eye(3), (N, 3, 3)), -lie.hat3(x)], axis=2)  # [I, -[x]]
        G_pos = -(RX @ move)  # (N, 3, 6)
        nuisance = np.zeros((N, self._layout.item_offsets[1], self.n_params))
        if self.estimate_points:
            for target in range(len(points)):
                rows = self._targets == target
                nuisance[rows, :3, 3 * target : 3 * target + 3] = -(RX @ T[rows, :3, :3])
        dp, dphi = self.errors(T, nu)
        G = G_pos
        if dphi is not None:
            Jinv = lie.right_jacobian3_inv(dphi)
            G_rot = np.zeros((N, 3, 6))
            G_rot[:, :, 3:] = -(Jinv @ RX)
            G = np.concatenate([G_pos, G_rot], axis=1)
        if X is not None:
            self._tracker_columns(nuisance, nu, x, RX, None if dphi is None else Jinv)
        e = dp if dphi is None else np.concatenate([dp, dphi], axis=-1)
        d = e.shape[-1]
        block = ResidualBlock(0, N, d, (ChainTerm(None, G),))
        return Linearisation(e.reshape(-1), (block,), nuisance.reshape(N * d, self.n_params))

    def _tracker_columns(self, nuisance: Array, nu: Array, x: Array, RX: Array, Jinv: Array | None) -> None:
        """The tracker block's columns (none in the base frame)."""

    # ------------------------------------------------------------------ start, gauge, state
    def with_measurements(self, measurements: MeasurementSet) -> BaseFrame:
        """The same points and settings on other rows."""
        return BaseFrame(measurements, self.tool_points, self.estimate_points, self.target_labels)

    def started(self, nominal: PoeModel) -> BaseFrame:
        """Estimated points start from their linear least-squares estimate on the nominal model."""
        if not self.estimate_points or self._points_given:
            return self
        points = point_estimates(nominal, self.measurements, None, self.target_labels)
        return BaseFrame(self.measurements, points, True, self.target_labels)

    def workspace(self, Q: Array) -> BaseFrame:
        """Position-only rows of the first target at ``Q`` (same points, same tracker start)."""
        probe = MeasurementSet(
            Q, np.zeros((len(Q), 3)), targets=np.zeros(len(Q), dtype=int), target_labels=self.target_labels[:1]
        )
        return self.with_measurements(probe)

    def state(self, nu: Array) -> dict[str, Any]:
        """``tool_points`` ``(K, 3)`` [m] and ``target_labels``."""
        return {"tool_points": np.array(self.points(nu)), "target_labels": self.target_labels}

    def describe(self) -> str:
        """What the rows measure."""
        what = "poses" if self.measurements.has_orientation else "points"
        return f"tool {what} measured in the robot's base frame"

    # ------------------------------------------------------------------ drawing, choosing poses
    @classmethod
    def from_state(cls, measurements: MeasurementSet, state: Mapping[str, Any]) -> BaseFrame:
        """The kind with the state's ``tool_points`` (not estimated; missing: the tool origin) and ``target_labels``."""
        labels = tuple(str(label) for label in state.get("target_labels") or measurements.used_labels)
        points = np.zeros((len(labels), 3))
        if state.get("tool_points") is not None:
            points = state_array(state, "tool_points", (len(labels), 3))
        return cls._on_rows(measurements, points, False, labels, state)

    @classmethod
    def _on_rows(
        cls,
        measurements: MeasurementSet,
        points: Array,
        estimate: bool,
        labels: tuple[str, ...] | None,
        state: Mapping[str, Any],
    ) -> BaseFrame:
        return BaseFrame(measurements, points, estimate, labels)

    def drawing(self, T: Array, nu: Array) -> Drawing:
        """Each row's predicted tool point against its measured point, both in the base frame (no fixed feature)."""
        nu = np.asarray(nu, dtype=float)
        predicted = lie.act(T, self.points(nu)[self._targets])
        X = self.frame(nu)
        measured = self.measurements.readings
        if X is not None:
            measured = lie.act(lie.inverse(X), measured)
        return Drawing(predicted, measured, np.arange(len(self.measurements)))

    @classmethod
    def candidate_options(cls) -> tuple[str, ...]:
        """``orientation`` (full poses, default True) and ``tool_points`` (``(K, 3)`` [m], default the tool origin)."""
        return ("orientation", "tool_points")

    @classmethod
    def candidate_rows(
        cls,
        nominal: PoeModel,
        Q: Array,
        orientation: bool | None = True,
        tool_points: ArrayLike | None = None,
        **others: Any,
    ) -> CandidateRows:
        """One row per candidate and reflector, as the nominal model predicts it.

        As :func:`pincal.calibrate` does, position-only rows estimate the reflector points.
        ``others`` must be None (:meth:`candidate_settings`).
        """
        cls.candidate_settings(**others)
        orientation = orientation is not False
        points = np.zeros((1, 3)) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1, 3)
        K = len(points)
        T = np.repeat(nominal.forward(Q), K, axis=0)
        targets = np.tile(np.arange(K), len(Q))
        positions = lie.act(T, points[targets])
        mset = MeasurementSet(
            np.repeat(Q, K, axis=0),
            positions,
            T[:, :3, :3] if orientation else None,
            targets=targets,
            joint_names=nominal.joint_names,
            source="simulated: noise-free readings of the nominal model at candidate configurations",
        )
        kind = cls._on_rows(mset, points, not orientation, None, {"tracker": np.eye(4)})
        return CandidateRows(kind, np.repeat(np.arange(len(Q)), K))


class TrackerFrame(BaseFrame):
    """Tool points (and orientations) measured in a tracker's own frame, whose placement is estimated.

    Args:
        measurements: the rows, in the tracker's frame.
        tool_points: as :class:`BaseFrame`.
        estimate_points: as :class:`BaseFrame`.
        target_labels: as :class:`BaseFrame`.
        tracker: start value :math:`X_0` of the tracker-from-base transform (4x4 or ``pin.SE3``);
            default the identity (:meth:`started` registers it on the nominal model).
    """

    name = "tracker"
    fixes_base = False

    def __init__(
        self,
        measurements: MeasurementSet,
        tool_points: ArrayLike | None = None,
        estimate_points: bool = False,
        target_labels: tuple[str, ...] | None = None,
        tracker: ArrayLike | pin.SE3 | None = None,
    ) -> None:
        super().__init__(measurements, tool_points, estimate_points, target_labels)
        if isinstance(tracker, pin.SE3):
            tracker = tracker.homogeneous
        self.tracker0: Array = np.eye(4) if tracker is None else np.array(tracker, dtype=float).reshape(4, 4)
        self._registered = tracker is not None
        self._names = (
            self._names + tuple(f"tracker.dv{a} [m]" for a in "xyz") + tuple(f"tracker.dw{a} [rad]" for a in "xyz")
        )

    @property
    def priority(self) -> np.ndarray:
        """The tracker's six parameters first, then the points (as the scan has always preferred)."""
        n = self.n_point_params
        return np.r_[np.arange(n, n + 6), np.arange(n)]

    def frame(self, nu: ArrayLike) -> Array:
        r"""Tracker-from-base transforms ``(..., 4, 4)``: :math:`X_0 \exp(\delta\xi_X)`."""
        nu = np.asarray(nu, dtype=float)
        return self.tracker0 @ lie.exp6(nu[..., self.n_point_params : self.n_point_params + 6])

    def _tracker_columns(self, nuisance: Array, nu: Array, x: Array, RX: Array, Jinv: Array | None) -> None:
        N = len(x)
        cols = slice(self.n_point_params, self.n_point_params + 6)
        Jx = lie.right_jacobian6(nu[cols])
        move = np.concatenate([np.broadcast_to(np.eye(3), (N, 3, 3)), -lie.hat3(x)], axis=2)
        nuisance[:, :3, cols] = -(RX @ (move @ Jx))
        if Jinv is not None:
            nuisance[:, 3:, cols] = -(Jinv @ (RX @ Jx[3:]))

    def with_measurements(self, measurements: MeasurementSet) -> TrackerFrame:
        """The same points, tracker start and settings on other rows."""
        kind = TrackerFrame(measurements, self.tool_points, self.estimate_points, self.target_labels, self.tracker0)
        kind._registered = self._registered
        return kind

    def started(self, nominal: PoeModel) -> TrackerFrame:
        """A closed-form registration (Kabsch, alternated with linear point estimates) on the nominal model."""
        if self._registered:
            return self
        X0, points = initial_registration(
            nominal, self.measurements, self.tool_points, self.estimate_points, labels=self.target_labels
        )
        return TrackerFrame(self.measurements, points, self.estimate_points, self.target_labels, X0)

    def rebase(self, nu: Array, X: Array) -> Array:
        r"""The tracker transform :math:`X_{TB} X^{-1}` (points unchanged: they live in the tool frame)."""
        out = np.array(nu, dtype=float)
        cols = slice(self.n_point_params, self.n_point_params + 6)
        out[cols] = lie.log6(lie.inverse(self.tracker0) @ self.frame(nu) @ lie.inverse(X))
        return out

    def state(self, nu: Array) -> dict[str, Any]:
        """``tool_points``, ``target_labels`` and ``tracker`` (4x4 tracker-from-base)."""
        return {**super().state(nu), "tracker": self.frame(nu)}

    def describe(self) -> str:
        """What the rows measure."""
        what = "poses" if self.measurements.has_orientation else "points"
        return f"tool {what} measured in a tracker's frame (its placement estimated)"

    @classmethod
    def _on_rows(
        cls,
        measurements: MeasurementSet,
        points: Array,
        estimate: bool,
        labels: tuple[str, ...] | None,
        state: Mapping[str, Any],
    ) -> TrackerFrame:
        """The kind with the state's ``tracker`` (4x4 tracker-from-base) as its registered start."""
        return TrackerFrame(measurements, points, estimate, labels, state_array(state, "tracker", (4, 4)))
