"""A calibration's models, as the output writers need them, and the guard of their outputs.

:func:`models_of` gives the calibrated and nominal models of a result (an
``IdentificationResult``, a result folder's ``LoadedCalibration`` or a bare ``PoeModel``);
:func:`urdf_model_of` the URDF-exact fit a calibration exports when its own model is not one;
:func:`model_deviation` the tool pose difference of two models of one chain; :func:`check_outputs`
the one guard every writer runs on its outputs (:func:`pincal.files.check_output_file`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pincal.exceptions import InputError, PincalError
from pincal.files import check_output_file, resolved
from pincal.identification.metrics import ErrorStats, error_stats
from pincal.kinematics import lie
from pincal.kinematics.poe import PoeModel


class ExportError(PincalError):
    """The written URDF does not reproduce the model it was made from (a bug: please report it)."""


def models_of(result: Any) -> tuple[PoeModel, PoeModel, str | None]:
    """``(calibrated, nominal, error model name)`` of a result.

    Args:
        result: an :class:`~pincal.identification.IdentificationResult`, a
            :class:`~pincal.output.result_files.LoadedCalibration` (both have ``model``,
            ``nominal`` and ``error_model``) or a calibrated :class:`PoeModel`, whose nominal
            is rebuilt from its source Pinocchio model and whose error model is unknown (None).
    """
    if isinstance(result, PoeModel):
        nominal = PoeModel.from_pinocchio(result.model, result.tool_frame, result.base_frame, locked=result.locked_q)
        return result, nominal, None
    calibrated, source = getattr(result, "model", None), getattr(result, "nominal", None)
    if not isinstance(calibrated, PoeModel) or not isinstance(source, PoeModel):
        raise InputError(
            f"expected an IdentificationResult, a LoadedCalibration or a PoeModel, got {type(result).__name__}"
        )
    error_model = getattr(result, "error_model", None)
    return calibrated, source, getattr(error_model, "name", None)


def urdf_model_of(result: Any) -> PoeModel | None:
    """The URDF-exact model a result exports when its calibrated model is not one, or None.

    :attr:`IdentificationResult.urdf <pincal.identification.result.IdentificationResult.urdf>`
    (its ``model``), or :attr:`LoadedCalibration.urdf_model
    <pincal.output.result_files.LoadedCalibration.urdf_model>`; None for a bare PoeModel.
    """
    urdf = getattr(result, "urdf", None)
    if urdf is not None and isinstance(getattr(urdf, "model", None), PoeModel):
        return urdf.model
    model = getattr(result, "urdf_model", None)
    return model if isinstance(model, PoeModel) else None


def model_deviation(a: PoeModel, b: PoeModel, n_samples: int = 1000, seed: int = 0) -> ErrorStats:
    """Tool pose differences of two models of one chain on random configurations inside ``a``'s limits."""
    Q = a.random_configurations(n_samples, rng=seed)
    Ta, Tb = a.forward(Q), b.forward(Q)
    dphi = lie.log3(Ta[:, :3, :3] @ np.swapaxes(Tb[:, :3, :3], -1, -2))
    return error_stats(Ta[:, :3, 3] - Tb[:, :3, 3], dphi)


def check_outputs(outputs: list[Path], inputs: list[Path], overwrite: bool) -> None:
    """The guard of every output (:func:`pincal.files.check_output_file`), and two different outputs."""
    if len({resolved(out, "output") for out in outputs}) < len(outputs):
        raise InputError(f"the outputs {', '.join(map(str, outputs))} must be different files")
    for out in outputs:
        check_output_file(out, overwrite, inputs, option="output")
