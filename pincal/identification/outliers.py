"""Rejection of gross errors (``outliers="reject"``): fit, drop the items far above the median, repeat.

An item is a row (a reading) or, for kinds whose residual reads several rows (a ball bar's pair),
those rows together; a rejected item drops all of its rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pincal.identification.identifiability import FreeParameters
from pincal.identification.lm import levenberg_marquardt
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.settings import CalibrationSettings
from pincal.kinematics.lie import Array


@dataclass(frozen=True)
class RejectedRow:
    """A measurement row left out as an outlier.

    Attributes:
        row: the row's line in its file (``MeasurementSet.rows``).
        index: its index in the measurement set given to :func:`pincal.calibrate`.
        position_error_mm: the position error of its item under the fit that rejected it [mm].
        weighted_residual: the norm of its item's weighted residual (the quantity compared to the threshold).
    """

    row: int
    index: int
    position_error_mm: float
    weighted_residual: float


def reject_outliers(
    full: CalibrationProblem, free_mask: Array, settings: CalibrationSettings, start: Array
) -> tuple[Array, list[RejectedRow]]:
    """Iterative rejection: fit by LM, drop items whose weighted residual exceeds the threshold, repeat.

    Args:
        full: the problem on every row.
        free_mask: the parameters to fit.
        settings: threshold (a multiple of the median item norm), rounds and LM settings.
        start: full parameter vector to start from (and to take the fixed values from).

    Returns:
        The mask of kept rows, and the rejected rows of the last round.
    """
    measurements = full.measurements
    item_rows = full.kind.layout.item_rows
    keep_items = np.ones(len(item_rows), dtype=bool)
    q = FreeParameters(full, free_mask, start).zero()
    norms = np.zeros(len(item_rows))

    def rows_of(items: Array) -> Array:
        keep = np.zeros(len(measurements), dtype=bool)
        keep[np.unique(item_rows[items])] = True
        return keep

    for _ in range(settings.max_outlier_rounds):
        free = FreeParameters(full.with_measurements(measurements.subset(rows_of(keep_items))), free_mask, start)
        q = levenberg_marquardt(free.jacobian, free.residuals, q, settings.lm).x
        norms = full.item_norms(free.expand(q))
        threshold = settings.outlier_threshold * float(np.median(norms[keep_items]))
        new_keep = norms <= threshold
        if np.array_equal(new_keep, keep_items):
            break
        keep_items = new_keep
    dp, _ = full.errors(FreeParameters(full, free_mask, start).expand(q))
    assert measurements.rows is not None
    rejected = [
        RejectedRow(int(measurements.rows[i]), int(i), float(np.linalg.norm(dp[m]) * 1e3), float(norms[m]))
        for m in np.flatnonzero(~keep_items)
        for i in np.unique(item_rows[m])  # a row once, even where an item repeats it (a point beside pairs)
    ]
    return rows_of(keep_items), rejected
