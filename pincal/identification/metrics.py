r"""Accuracy metrics: ACPE and ACAE (eqs. 14-15) with max and RMS, per set and per pose.

For pose j, the position error is :math:`|\delta p_j|` (the distance between measured and
predicted tool point) and the attitude error :math:`|\delta\phi_j|`, the angle of
:math:`R_j^{meas} R_j^T` (see :mod:`pincal.identification.residuals`). ACPE is their mean in mm (eq. 14), ACAE
the mean attitude error in degrees (eq. 15). Positions and angles are never mixed in a number.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.kinematics.lie import Array, act, log3
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


@dataclass(frozen=True)
class ErrorStats:
    """Summary of the position and attitude errors of a set of poses.

    Attributes:
        n: number of rows.
        acpe_mm: mean position error [mm] (eq. 14).
        max_mm: largest position error [mm].
        rms_mm: root mean square position error [mm].
        acae_deg: mean attitude error [deg] (eq. 15); None for position-only data.
        max_deg: largest attitude error [deg]; None for position-only data.
        rms_deg: root mean square attitude error [deg]; None for position-only data.
    """

    n: int
    acpe_mm: float
    max_mm: float
    rms_mm: float
    acae_deg: float | None = None
    max_deg: float | None = None
    rms_deg: float | None = None

    def to_dict(self) -> dict[str, float | int | None]:
        """JSON-ready dict with the unit in every key."""
        return asdict(self)

    def __str__(self) -> str:
        text = f"ACPE {self.acpe_mm:.4f} mm (max {self.max_mm:.4f}, RMS {self.rms_mm:.4f})"
        if self.acae_deg is not None:
            text += f", ACAE {self.acae_deg:.4f} deg (max {self.max_deg:.4f}, RMS {self.rms_deg:.4f})"
        return text + f", n = {self.n}"


def error_stats(dp: ArrayLike, dphi: ArrayLike | None = None) -> ErrorStats:
    """Statistics of position errors ``dp (N, 3)`` [m] and attitude errors ``dphi (N, 3)`` [rad]."""
    pos_mm = np.linalg.norm(np.asarray(dp, dtype=float), axis=-1) * 1e3
    stats = dict(
        n=int(pos_mm.size),
        acpe_mm=float(pos_mm.mean()),
        max_mm=float(pos_mm.max()),
        rms_mm=float(np.sqrt(np.mean(pos_mm**2))),
    )
    if dphi is not None:
        ang_deg = np.degrees(np.linalg.norm(np.asarray(dphi, dtype=float), axis=-1))
        stats.update(
            acae_deg=float(ang_deg.mean()),
            max_deg=float(ang_deg.max()),
            rms_deg=float(np.sqrt(np.mean(ang_deg**2))),
        )
    return ErrorStats(**stats)  # type: ignore[arg-type]


def pose_errors(
    poe: PoeModel,
    measurements: MeasurementSet,
    tool_points: ArrayLike | None = None,
    target_labels: tuple[str, ...] | None = None,
) -> tuple[Array, Array | None]:
    """Errors of a model on a measurement set: ``dp (N, 3)`` [m] and ``dphi (N, 3)`` [rad] or None.

    Args:
        poe: the model to evaluate (nominal or calibrated).
        measurements: rows in the model's base frame.
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m]; default the
            tool origin.
        target_labels: the reflector of each row of ``tool_points`` (e.g. a result's
            ``target_labels``); default the set's own ``target_labels``.
    """
    T = poe.forward(measurements.joints)
    labels = measurements.target_labels if target_labels is None else tuple(target_labels)
    index = measurements.target_index(labels)
    points = np.zeros((len(labels), 3)) if tool_points is None else np.asarray(tool_points, dtype=float)
    dp = measurements.readings - act(T, points[index])
    if measurements.rotations is None:
        return dp, None
    return dp, log3(measurements.rotations @ np.swapaxes(T[:, :3, :3], -1, -2))


def per_pose_errors(dp: ArrayLike, dphi: ArrayLike | None = None) -> tuple[Array, Array | None]:
    """Per-row position error [mm] and attitude error [deg] (None without orientation)."""
    pos_mm = np.linalg.norm(np.asarray(dp, dtype=float), axis=-1) * 1e3
    if dphi is None:
        return pos_mm, None
    return pos_mm, np.degrees(np.linalg.norm(np.asarray(dphi, dtype=float), axis=-1))


def evaluate(
    poe: PoeModel,
    measurements: MeasurementSet,
    tool_points: ArrayLike | None = None,
    target_labels: tuple[str, ...] | None = None,
) -> ErrorStats:
    """ACPE/ACAE (eqs. 14-15) with max and RMS of a model on a measurement set (arguments of :func:`pose_errors`)."""
    return error_stats(*pose_errors(poe, measurements, tool_points, target_labels))
