"""Step 1 of a calibration: the problem it starts from.

:func:`prepare_problem` builds the measurement kind (:func:`~pincal.identification.kinds.make_kind`)
with closed-form start values on the nominal model (a tracker registration, reflector points), the
compliance block's basis where one is asked for or may pay, the *registered nominal* start (the
nominal kinematics with the kind's nuisance parameters fitted: the start, and the honest "before"),
the parameters the data can identify, and, with ``outliers="reject"``, the rows kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.diagnostics import Diagnostic
from pincal.exceptions import InputError
from pincal.identification.gauge import Survey, follows, survey
from pincal.identification.identifiability import FreeParameters, observable_parameters
from pincal.identification.kinds import KINDS, make_kind
from pincal.identification.lm import LmSettings, levenberg_marquardt
from pincal.identification.outliers import RejectedRow, reject_outliers
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.settings import CalibrationRequest
from pincal.kinematics.compliance import ComplianceBasis, ComplianceSettings
from pincal.kinematics.error_model import ErrorModel, make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.limits import CHAIN_JOINTS, ROWS
from pincal.measurements.sets import MeasurementSet


@dataclass(frozen=True, eq=False)
class PreparedProblem:
    """What every later step starts from.

    Attributes:
        nominal: the nominal model.
        problem: the rigid problem of the first error model on the identification rows (its
            kind carries the start values).
        start: its registered nominal parameters (kinematic errors zero, nuisance fitted).
        observable: mask of the parameters the identification rows can identify at the start.
        jacobian: the problem's Jacobian at ``start`` (reused by the model choice).
        residuals: its weighted residuals there.
        basis: the compliance block's basis the candidates may use, or None.
        identification: the identification rows (outliers removed).
        validation: the validation rows, or None.
        rejected: rows rejected as outliers.
        warnings: what reading the data found suspect.
    """

    nominal: PoeModel
    problem: CalibrationProblem
    start: Array
    observable: Array
    jacobian: Array
    residuals: Array
    basis: ComplianceBasis | None
    identification: MeasurementSet
    validation: MeasurementSet | None
    rejected: tuple[RejectedRow, ...]
    warnings: tuple[Diagnostic, ...]
    _error_models: dict[str, ErrorModel] = field(default_factory=dict, repr=False)
    _surveys: dict[str, Survey | None] = field(default_factory=dict, repr=False)

    def error_model(self, name: str) -> ErrorModel:
        """The error model ``name`` of the nominal model, built once per calibration (the candidates share it)."""
        if name == self.problem.error_model.name:
            return self.problem.error_model
        if name not in self._error_models:
            self._error_models[name] = make_error_model(name, self.nominal)
        return self._error_models[name]

    def survey(self, problem: CalibrationProblem, p: Array, J: Array | None = None) -> Survey | None:
        """The gauge survey of ``problem``'s error model and kind, made once (at the first point asked), or None.

        None for a kind whose nuisance follows neither a base move nor a scale (its data fix
        both). Which directions are unobservable is the kind's and the error model's, not the
        point's (:mod:`pincal.identification.gauge`): every scan and the result's gauge share it.
        ``J``: the problem's Jacobian at ``p``, if computed.
        """
        name = problem.error_model.name
        if name not in self._surveys:
            found = None
            if follows(problem, p):
                found = survey(problem, p, problem.jacobian(p)[1] if J is None else J)
            self._surveys[name] = found
        return self._surveys[name]

    def free_mask(self, problem: CalibrationProblem, request: CalibrationRequest, p: Array, J: Array) -> Array:
        """:func:`free_mask` at ``p`` with this calibration's survey of the error model."""
        return free_mask(problem, request, p, J, self.survey(problem, p, J))


def registered_nominal(problem: CalibrationProblem, settings: LmSettings, start: ArrayLike | None = None) -> Array:
    """The nominal kinematics with the kind's nuisance parameters fitted (kinematic errors zero, rigid).

    The model a calibration is compared with: the nominal robot under its best registration,
    reflector points or targets, not under their first guess. Without nuisance parameters, the
    start itself.

    Args:
        problem: the calibration problem.
        settings: Levenberg-Marquardt stopping rules.
        start: full parameter vector to start from (default ``problem.zero()``).
    """
    p0 = problem.zero() if start is None else np.array(start, dtype=float)
    p0[problem.kinematic_block] = 0.0
    p0[problem.compliance_block] = 0.0  # the nominal robot is rigid
    mask = np.zeros(problem.n_params, dtype=bool)
    mask[problem.nuisance_block] = True
    if not mask.any():
        return p0
    free = FreeParameters(problem, mask, p0)
    return free.expand(levenberg_marquardt(free.jacobian, free.residuals, free.zero(), settings).x)


def free_mask(
    problem: CalibrationProblem,
    request: CalibrationRequest,
    start: Array,
    jacobian: Array,
    found: Survey | None = None,
) -> Array:
    """The parameters to fit: the observable ones (or all, with ``fix_unobservable=False``); ``found``: the survey."""
    s = request.settings
    if not s.fix_unobservable:
        return np.ones(problem.n_params, dtype=bool)
    return observable_parameters(problem, start, s.observability_tolerance, jacobian=jacobian, survey=found)


def compliance_basis(
    poe: PoeModel, compliance: ComplianceSettings | str | None, measurements: MeasurementSet
) -> ComplianceBasis | None:
    """The compliance block's basis: asked for, or (``"auto"``) wherever the data's torques vary."""
    if compliance is None:
        return None
    if isinstance(compliance, str):
        try:
            basis = ComplianceBasis(poe, ComplianceSettings(), measurements.joints)
        except InputError:  # no joint whose gravity torque varies over these poses
            return None
        return basis if basis.n_params else None
    return ComplianceBasis(poe, compliance, measurements.joints)


def data_warnings(identification: MeasurementSet, validation: MeasurementSet | None) -> tuple[Diagnostic, ...]:
    """What reading the measurement sets found suspect (each warning once), and validation rows that identify too."""
    seen: dict[Diagnostic, None] = {}
    for mset in (identification, validation):
        if mset is not None:
            seen.update(dict.fromkeys(mset.warnings))
    if validation is not None:
        shared = _shared_rows(identification, validation)
        if shared:
            seen[
                Diagnostic(
                    code="validation-is-identification",
                    message=(
                        "validation rows are also identification rows: their errors measure the fit, not the "
                        "prediction of new poses."
                    ),
                    evidence=f"{shared} of {len(validation)} validation rows equal identification rows",
                    fix="validate on configurations measured apart (another file, or --split N on one file)",
                )
            ] = None
    return tuple(seen)


def _shared_rows(a: MeasurementSet, b: MeasurementSet) -> int:
    """Rows of ``b`` whose joints and reading (or, without readings, feature label) equal a row of ``a``."""

    def keys(m: MeasurementSet) -> list[bytes]:
        if m.positions is None:
            labels = [m.target_labels[k] for k in np.asarray(m.targets).tolist()]
            return [np.round(q, 12).tobytes() + label.encode() for q, label in zip(m.joints, labels, strict=True)]
        return [np.round(np.r_[q, y], 12).tobytes() for q, y in zip(m.joints, m.positions, strict=True)]

    seen = set(keys(a))
    return sum(key in seen for key in keys(b))


def check_inputs(poe: PoeModel, measurements: MeasurementSet, validation: MeasurementSet | None) -> None:
    """What :func:`pincal.calibrate` is given, checked before any work: types and sizes (:mod:`pincal.limits`).

    Raises:
        InputError: a model or a set of another type, or a chain or row count above its limit.
    """
    if not isinstance(poe, PoeModel):
        raise InputError(f"poe: expected a PoeModel (PoeModel.from_pinocchio(model, tool)), got {type(poe).__name__}")
    for name, mset in (("measurements", measurements), ("validation", validation)):
        if mset is None and name == "validation":
            continue
        if not isinstance(mset, MeasurementSet):
            raise InputError(f"{name}: expected a MeasurementSet, got {type(mset).__name__}")
    CHAIN_JOINTS.check(poe.n_joints, f"the chain {poe.base_frame} -> {poe.tool_frame}")
    ROWS.check(len(measurements) + (0 if validation is None else len(validation)), measurements.source)


def prepare_problem(
    poe: PoeModel,
    measurements: MeasurementSet,
    validation: MeasurementSet | None,
    request: CalibrationRequest,
    *,
    tool_points: ArrayLike | None = None,
    estimate_points: bool | None = None,
    sensor_pose: ArrayLike | pin.SE3 | None = None,
) -> PreparedProblem:
    """Build the start of a calibration (module docstring).

    Args:
        poe: the nominal model.
        measurements: identification rows.
        validation: validation rows, or None.
        request: the checked arguments.
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m] (start values).
        estimate_points: estimate the target points (default: for position-only data, in the
            kinds that take it).
        sensor_pose: start value of a sensor's mounting on the tool (``frame="hand"``; 4x4 or ``pin.SE3``).
    """
    s = request.settings
    check_inputs(poe, measurements, validation)
    estimate = estimate_points
    if estimate is None and "estimate_points" in KINDS[request.frame].options():
        estimate = not measurements.has_orientation
    options = {"tool_points": tool_points, "estimate_points": estimate, "sensor_pose": sensor_pose}
    kind = make_kind(request.frame, measurements, **options).started(poe)
    basis = compliance_basis(poe, request.compliance, measurements)
    problem = CalibrationProblem(make_error_model(request.error_models[0], poe), kind, s.weighting)
    start = registered_nominal(problem, s.lm)
    rejected: tuple[RejectedRow, ...] = ()
    identification = measurements
    if request.outliers == "reject":
        _, J = problem.jacobian(start)
        keep, rows = reject_outliers(problem, free_mask(problem, request, start, J), s, start)
        rejected = tuple(rows)
        identification = measurements.subset(keep)
        problem = problem.with_measurements(identification)
        start = registered_nominal(problem, s.lm, start)
    r0, J0 = problem.jacobian(start)
    found = survey(problem, start, J0) if follows(problem, start) else None
    prepared = PreparedProblem(
        nominal=poe,
        problem=problem,
        start=start,
        observable=free_mask(problem, request, start, J0, found),
        jacobian=J0,
        residuals=r0,
        basis=basis,
        identification=identification,
        validation=validation,
        rejected=rejected,
        warnings=data_warnings(measurements, validation),
    )
    prepared._surveys[problem.error_model.name] = found
    return prepared
