"""The steps :func:`pincal.calibrate` is made of: the registered start, outlier rejection, stage records, the gauge.

:func:`registered_nominal` fits the tracker frame and reflector points with the kinematics held
nominal (the start, and the honest "before"); :func:`_reject_outliers` is the fit-and-reject
loop of ``outliers="reject"``; :class:`_Stages` runs and records each stage; :func:`_align_gauge`
re-expresses a tracker-frame solution in the base frame nearest the nominal one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pincal.diagnostics import Diagnostic
from pincal.exceptions import InputError
from pincal.identification.gwo import Progress
from pincal.identification.identifiability import FreeParameters, observable_parameters
from pincal.identification.lm import LmResult, LmSettings, levenberg_marquardt
from pincal.identification.metrics import ErrorStats, error_stats
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.result import StageResult
from pincal.identification.selection import (
    MIN_CONFIGURATIONS_FOR_CV,
)
from pincal.identification.tracker import align_to_nominal, rebase
from pincal.kinematics import lie
from pincal.kinematics.compliance import ComplianceBasis, ComplianceSettings
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet

if TYPE_CHECKING:  # annotations only: from pincal.identification.two_stage imports this module
    from pincal.identification.two_stage import CalibrationSettings


class _Stages:
    """Runs stages on the free parameters and records their numbers."""

    def __init__(self, free: FreeParameters, validation: CalibrationProblem | None):
        self.free = free
        self.problem = free.problem
        self.validation = validation
        self.records: list[StageResult] = []

    def stats(self, q: Array) -> tuple[ErrorStats, ErrorStats | None]:
        p = self.free.expand(q)
        ident = error_stats(*self.problem.errors(p))
        valid = None if self.validation is None else error_stats(*self.validation.errors(p))
        return ident, valid

    def record(self, name: str, q: Array, history: Array, t: float, n_eval: int, n_it: int, note: str) -> StageResult:
        ident, valid = self.stats(q)
        stage = StageResult(
            name=name,
            parameters=self.problem.kinematic(self.free.expand(q)).copy(),
            fitness=float(self.free.fitness(q)),
            cost=float(self.free.cost(q)),
            history=np.asarray(history, dtype=float),
            identification=ident,
            validation=valid,
            wall_time_s=t,
            n_evaluations=n_eval,
            n_iterations=n_it,
            note=note,
        )
        self.records.append(stage)
        return stage

    def lm(self, name: str, x0: Array, settings: LmSettings, progress: Progress | None) -> LmResult:
        res = levenberg_marquardt(self.free.jacobian, self.free.residuals, x0, settings, progress)
        self.record(name, res.x, res.history, res.wall_time_s, res.n_jacobians, res.n_iterations, f"stop: {res.reason}")
        return res


@dataclass(frozen=True)
class RejectedRow:
    """A measurement row left out as an outlier.

    Attributes:
        row: the row's line in its file (``MeasurementSet.rows``).
        index: its index in the measurement set given to :func:`calibrate`.
        position_error_mm: its position error under the fit that rejected it [mm].
        weighted_residual: the norm of its weighted residual (the quantity compared to the threshold).
    """

    row: int
    index: int
    position_error_mm: float
    weighted_residual: float


def _reject_outliers(
    full: CalibrationProblem, free_mask: Array, settings: CalibrationSettings, start: Array
) -> tuple[Array, list[RejectedRow]]:
    """Iterative rejection: fit by LM, drop rows whose weighted residual exceeds the threshold, repeat.

    Args:
        full: the problem on every row.
        free_mask: the parameters to fit.
        settings: threshold, rounds and LM settings.
        start: full parameter vector to start from (and to take the fixed values from).

    Returns the mask of kept rows and the rejected rows of the last round.
    """
    measurements = full.measurements
    keep = np.ones(len(measurements), dtype=bool)
    q = FreeParameters(full, free_mask, start).zero()
    norms = np.zeros(len(measurements))
    for _ in range(settings.max_outlier_rounds):
        free = FreeParameters(full.with_measurements(measurements.subset(keep)), free_mask, start)
        q = levenberg_marquardt(free.jacobian, free.residuals, q, settings.lm).x
        norms = np.linalg.norm(full.weighted_errors(free.expand(q)), axis=1)
        threshold = settings.outlier_threshold * float(np.median(norms[keep]))
        new_keep = norms <= threshold
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    dp, _ = full.errors(FreeParameters(full, free_mask, start).expand(q))
    assert measurements.rows is not None
    rejected = [
        RejectedRow(int(measurements.rows[i]), int(i), float(np.linalg.norm(dp[i]) * 1e3), float(norms[i]))
        for i in np.flatnonzero(~keep)
    ]
    return keep, rejected


def _key(problem: CalibrationProblem) -> str:
    """A problem's candidate key (:attr:`Candidate.key`)."""
    return problem.error_model.name + ("+compliance" if problem.compliance is not None else "")


def _compliance_basis(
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


def _urdf_kinematics(problem: CalibrationProblem, p: Array) -> Array | None:
    """The kinematic parameters of the nearest URDF model of a poe42 estimate (None if the model is a URDF)."""
    if problem.error_model.name != "poe42":
        return None
    from pincal.kinematics.nearest_urdf import nearest_urdf_model

    urdf_poe, _ = nearest_urdf_model(problem.poe(p))
    return problem.error_model.parameters_of(urdf_poe)


def _too_few_for_cv(n_configurations: int) -> Diagnostic:
    return Diagnostic(
        code="no-cross-validation",
        message=(
            "too few configurations to cross-validate the choice of error model and prior; the fit is held near "
            "the nominal model by the tightest prior of the list."
        ),
        evidence=f"{n_configurations} configurations, {MIN_CONFIGURATIONS_FOR_CV} needed",
        fix="measure more configurations, or choose error_model and prior explicitly",
    )


def _free_mask(problem: CalibrationProblem, s: CalibrationSettings, J0: Array) -> Array:
    """The parameters to fit: the observable ones (or all, with ``fix_unobservable=False``)."""
    if not s.fix_unobservable:
        return np.ones(problem.n_params, dtype=bool)
    return observable_parameters(problem, tolerance=s.observability_tolerance, jacobian=J0)


def _data_warnings(*sets: MeasurementSet | None) -> tuple[Diagnostic, ...]:
    """What reading the measurement sets found suspect (each warning once)."""
    seen: dict[Diagnostic, None] = {}
    for mset in sets:
        if mset is not None:
            seen.update(dict.fromkeys(mset.warnings))
    return tuple(seen)


def registered_nominal(problem: CalibrationProblem, settings: LmSettings, start: Array | None = None) -> Array:
    """The nominal kinematics with the tracker frame and reflector points fitted (kinematic errors zero).

    The model a calibration is compared with: the nominal robot under its best registration and
    reflector points, not under their first guess. Without such blocks, the start itself.

    Args:
        problem: the calibration problem.
        settings: Levenberg-Marquardt stopping rules.
        start: full parameter vector to start from (default ``problem.zero()``).
    """
    p0 = problem.zero() if start is None else np.array(start, dtype=float)
    p0[problem.kinematic_block] = 0.0
    p0[problem.compliance_block] = 0.0  # the nominal robot is rigid
    mask = np.ones(problem.n_params, dtype=bool)
    mask[problem.kinematic_block] = False
    mask[problem.compliance_block] = False
    if not mask.any():
        return p0
    free = FreeParameters(problem, mask, p0)
    return free.expand(levenberg_marquardt(free.jacobian, free.residuals, free.zero(), settings).x)


def _align_gauge(problem: CalibrationProblem, p: Array, nominal: PoeModel) -> Array:
    """Re-express a tracker-frame solution in the base frame closest to the nominal one (same predictions)."""
    calibrated = problem.poe(p)
    X = align_to_nominal(calibrated, nominal)
    rebased = rebase(calibrated, X)
    tracker = problem.tracker(p)
    assert tracker is not None and problem.tracker0 is not None
    out = p.copy()
    out[problem.kinematic_block] = problem.error_model.parameters_of(rebased)
    out[problem.tracker_block] = lie.log6(lie.inverse(problem.tracker0) @ tracker @ lie.inverse(X))
    return out
