"""``pincal.calibrate``: the calibration as a pipeline of named steps.

1. :func:`~pincal.identification.preparation.prepare_problem`: the measurement kind with its
   start values, the registered nominal start, the observable parameters, outliers;
2. :func:`~pincal.identification.selection.choose_model`: every candidate (error model, prior,
   compliance, the nominal model) fitted and cross-validated, one chosen;
3. :func:`~pincal.identification.stages.fit_in_stages`: the paper's global search and LM on it;
4. and 5. :func:`~pincal.identification.build.build_result`: the checks, the uncertainty, the
   gauge, and the :class:`~pincal.identification.result.IdentificationResult`.
"""

from __future__ import annotations

import dataclasses
import time

import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.identification.build import build_result
from pincal.identification.gwo import Progress
from pincal.identification.preparation import prepare_problem
from pincal.identification.prior import Prior
from pincal.identification.result import IdentificationResult
from pincal.identification.selection import choose_model
from pincal.identification.settings import CalibrationRequest, CalibrationSettings
from pincal.identification.stages import fit_in_stages
from pincal.kinematics.compliance import ComplianceSettings
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet
from pincal.threads import numeric_threads


@numeric_threads
def calibrate(
    poe: PoeModel,
    measurements: MeasurementSet,
    method: str = "igwo+lm",
    error_model: str = "auto",
    seed: int = 0,
    validation: MeasurementSet | None = None,
    *,
    prior: Prior | str | None = "auto",
    settings: CalibrationSettings | None = None,
    frame: str = "base",
    tool_points: ArrayLike | None = None,
    estimate_points: bool | None = None,
    sensor_pose: ArrayLike | pin.SE3 | None = None,
    outliers: str | None = None,
    compliance: ComplianceSettings | str | None = "auto",
    progress: Progress | None = None,
) -> IdentificationResult:
    """Identify the kinematic errors of a robot from measurements (the paper's method by default).

    Args:
        poe: the nominal model (e.g. ``PoeModel.from_pinocchio(model, "flange", "shoulder")``).
        measurements: identification rows, in the model's base frame (``frame="base"``), in
            the tracker's own frame (``frame="tracker"``), or fixed targets in the frame of a
            sensor on the tool (``frame="hand"``).
        method: ``"igwo+lm"`` (default), ``"lm"``, ``"igwo"``, ``"gwo"`` or ``"gwo+lm"``.
        error_model: ``"auto"`` (default: whichever of ``"poe42"`` and ``"revolute"`` predicts
            held-out configurations better, by k-fold cross-validation), ``"poe42"`` (the
            paper's 6n + 6 twist coordinates) or ``"revolute"`` (every estimate exactly a URDF).
        seed: seed of the global stage's random generator and of the folds.
        validation: rows to validate on (not used for fitting; same frame), or None.
        prior: ``"auto"`` (default: plain least squares or one of ``settings.priors``, by
            cross-validation, the nominal model among the candidates), None (plain least
            squares, the paper's), or a :class:`Prior` toward the nominal model.
        settings: pack, search box, LM, weighting, outlier, observability and cross-validation
            settings.
        frame: ``"base"``, or ``"tracker"``: the tracker-to-base transform is unknown and
            estimated (a closed-form registration first, then jointly with the kinematics), or
            ``"hand"``: a sensor on the tool reads fixed targets; its mounting and the targets'
            positions (poses, with orientation readings) in the base frame are estimated
            (:mod:`pincal.identification.kinds.hand`).
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m] (the start
            value when estimated); default the tool origin.
        estimate_points: estimate the target points; default True for position-only data.
        sensor_pose: ``frame="hand"``: start value of the tool-from-sensor transform
            (``pin.SE3`` or 4x4 [m], e.g. from the mount's drawing); default a closed-form
            estimate from the rows.
        outliers: None, or ``"reject"``: iterative rejection of rows whose weighted residual
            exceeds ``settings.outlier_threshold`` times the median (listed in the result).
        compliance: a block for the joints' deflection under gravity (:mod:`pincal.kinematics.compliance`):
            ``"auto"`` (default: tried on the cross-validated choice where the data's gravity
            torques vary, kept only when it predicts held-out poses clearly better), None (a
            rigid robot, the paper's), or ``ComplianceSettings`` (always; every joint whose
            torque varies, the URDF's inertias or, without them, the model-free basis). The
            calibrated model then carries it (``result.model.compliance``).
        progress: ``progress(stage, iteration, n_iterations, best)`` after every candidate of
            the model choice (stage ``"cross-validation"``) and every iteration of the global and
            final LM stages (e.g. a progress bar).

    Returns:
        The calibrated model and every stage's numbers (:class:`IdentificationResult`).

    Raises:
        InputError: an argument outside its choices, data the chain cannot read, or too few
            distinct residuals for two per free parameter.
    """
    start = time.perf_counter()
    request = CalibrationRequest.of(method, error_model, prior, compliance, frame, outliers, seed, settings)
    prepared = prepare_problem(
        poe,
        measurements,
        validation,
        request,
        tool_points=tool_points,
        estimate_points=estimate_points,
        sensor_pose=sensor_pose,
    )
    choice = choose_model(prepared, request, progress)
    problem = choice.problem.problem
    validation_problem = None if validation is None else problem.held_out(validation)
    staged = fit_in_stages(choice, request, validation_problem, progress)
    result = build_result(prepared, choice, staged, request, validation_problem, 0.0)
    return dataclasses.replace(result, total_time_s=time.perf_counter() - start)
