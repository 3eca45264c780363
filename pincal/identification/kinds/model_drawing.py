"""One model's drawing of a calibration's rows: the identification rows, then the validation rows as predicted."""

from __future__ import annotations

from pincal.identification.kinds.base import MeasurementKind
from pincal.identification.kinds.drawing import Drawing
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet


def model_drawing(kind: MeasurementKind, nu: Array, poe: PoeModel, validation: MeasurementSet | None = None) -> Drawing:
    """One model's drawing of a kind's rows and, after them, of validation rows.

    The validation rows are drawn as a calibration predicts them
    (:class:`~pincal.identification.residuals.HeldOutRows`): the kind on those rows
    (:meth:`~pincal.identification.kinds.base.MeasurementKind.for_validation`), its nuisance
    carried over, what the identification never saw (a new target) fitted with the model held.

    Args:
        kind: the kind on the identification rows.
        nu: its nuisance parameters (this model's fit; zeros for a kind made by ``from_state``).
        poe: the model (``poe.forward`` of the rows' joints gives their tool poses).
        validation: validation rows, or None.
    """
    rows = kind.measurements
    drawing = kind.drawing(poe.forward(rows.joints), nu)
    if validation is None:
        return drawing
    held = kind.for_validation(validation)
    T = poe.forward(validation.joints)
    return drawing.joined(held.drawing(T, kind.carry(nu, T, held)), len(rows))
