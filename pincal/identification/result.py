"""What a calibration returns: the calibrated model, each stage's numbers, a JSON-ready report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.diagnostics import Diagnostic, format_warnings
from pincal.identification.metrics import ErrorStats
from pincal.identification.observability import ObservabilityIndices
from pincal.identification.residuals import Weighting
from pincal.kinematics.error_model import ErrorModel
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.tables import format_table
from pincal.measurements.sets import MeasurementSet

PAPER_ROWS = ("dw_x [rad]", "dw_y [rad]", "dw_z [rad]", "dv_x [mm]", "dv_y [mm]", "dv_z [mm]")


@dataclass(frozen=True, eq=False)
class StageResult:
    """One stage of a calibration (a global search or a Levenberg-Marquardt run).

    Attributes:
        name: ``"lm-probe"`` (LM from the nominal model, seeding the pack), ``"gwo"``,
            ``"igwo"`` or ``"lm"``.
        parameters: the stage's estimate.
        fitness: eq. 13 on the identification set.
        cost: sum of squared weighted residuals on the identification set.
        history: best eq. 13 fitness per iteration (global stages) or least-squares cost per
            accepted step (LM), starting with the initial value.
        identification: errors on the identification set after the stage.
        validation: errors on the validation set after the stage (None without one).
        wall_time_s: elapsed time [s].
        n_evaluations: fitness evaluations (global) or Jacobian evaluations (LM).
        n_iterations: iterations run.
        note: how it stopped.
    """

    name: str
    parameters: Array
    fitness: float
    cost: float
    history: Array
    identification: ErrorStats
    validation: ErrorStats | None
    wall_time_s: float
    n_evaluations: int
    n_iterations: int
    note: str

    @property
    def history_kind(self) -> str:
        """``"fitness"`` (eq. 13) for global stages, ``"cost"`` (sum of squares) for LM."""
        return "cost" if self.name.startswith("lm") else "fitness"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "name": self.name,
            "fitness_eq13": self.fitness,
            "cost": self.cost,
            "identification": self.identification.to_dict(),
            "validation": None if self.validation is None else self.validation.to_dict(),
            "wall_time_s": self.wall_time_s,
            "n_evaluations": self.n_evaluations,
            "n_iterations": self.n_iterations,
            "note": self.note,
            "history_kind": self.history_kind,
            "history": [float(h) for h in self.history],
        }


@dataclass(frozen=True, eq=False)
class UrdfModel:
    """What a URDF can hold exactly, fitted for export when the calibrated model is not a URDF.

    A poe42 model's joint gains and pitches, and a compliance block, have no place in a URDF. Its
    nearest URDF drops them and keeps what is left of a fit that used them; a rigid revolute fit
    is the best a URDF alone can do. The model choice scores every revolute candidate anyway:
    the one-standard-error pick among them (and the nominal model) is this model, written to
    ``calibrated.urdf``; the sidecar beside it restores the calibrated model.

    Attributes:
        candidate: the candidate it is (``"revolute, prior 1 mm / 1 mrad"``, or ``"nominal"``).
        model: the model (a rigid chain of pure revolute and prismatic joints).
        error_model: its parameterisation (``revolute``).
        parameters: its kinematic parameters (names in ``error_model.param_names``).
        identification: its errors on the identification rows.
        validation: its errors on the validation rows, or None.
        kept_share: the share of the calibrated model's improvement over the nominal model it
            keeps (mean position error, validation rows, else identification rows), or None when
            there was none to keep.
    """

    candidate: str
    model: PoeModel
    error_model: ErrorModel
    parameters: Array
    identification: ErrorStats
    validation: ErrorStats | None
    kept_share: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``report.json`` ``urdf``)."""
        return {
            "meaning": (
                "the URDF-exact model written to calibrated.urdf (the calibrated model is not one: its sidecar "
                "restores it); the cross-validated choice among the rigid revolute candidates"
            ),
            "candidate": self.candidate,
            "error_model": self.error_model.name,
            "parameters": {
                "names": list(self.error_model.param_names),
                "values": [float(x) for x in self.parameters],
            },
            "identification": self.identification.to_dict(),
            "validation": None if self.validation is None else self.validation.to_dict(),
            "kept_share": self.kept_share,
        }

    def summary(self, result_after: ErrorStats, before: ErrorStats, where: str) -> str:
        """One line: what ``calibrated.urdf`` keeps of the improvement on ``where``."""
        stats = self.validation if where == "validation" and self.validation is not None else self.identification
        share = "" if self.kept_share is None else f", {self.kept_share:.0%} of the improvement"
        return (
            f"calibrated.urdf alone ({self.candidate}): {where} ACPE {stats.acpe_mm:.4f} mm{share} "
            f"(calibrated model {result_after.acpe_mm:.4f} mm, nominal {before.acpe_mm:.4f} mm); "
            "with its sidecar (pincal.load_calibrated) the calibrated model"
        )


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """The outcome of :func:`pincal.calibrate`.

    Attributes:
        model: the calibrated :class:`~pincal.kinematics.poe.PoeModel` (``model.to_pinocchio()`` for Pinocchio).
        nominal: the model the calibration started from.
        error_model: the parameterisation used (``error_model.name``: ``"poe42"`` or ``"revolute"``).
        parameters: the identified parameter vector (SI; names in ``error_model.param_names``).
        method: ``"igwo+lm"``, ``"lm"``, ``"igwo"``, ``"gwo"`` or ``"gwo+lm"``.
        seed: seed of the global stage.
        weighting: residual weighting.
        stages: every stage run, in order.
        chosen: name of the stage whose estimate is the result.
        identification_before: nominal model on the identification set, with the tracker frame
            and reflector points fitted to it (kinematics held nominal).
        identification_after: calibrated model on the identification set.
        validation_before: nominal model on the validation set, under that fitted frame and
            those points (None without a validation set).
        validation_after: calibrated model on the validation set (None without one).
        observability: O1..O5 of the identification poses under the error model.
        identification: the identification measurements (without rejected outliers).
        validation: the validation measurements, or None.
        total_time_s: wall time of the whole calibration [s].
        frame: ``"base"`` or ``"tracker"`` (the frame of the measurements).
        problem: the calibration problem of the identification rows (all parameter blocks).
        full_parameters: the whole parameter vector (kinematic, target points, tracker).
        free: boolean mask of the parameters identified (False: fixed as unobservable).
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m] (estimated or given).
        tracker: the tracker-from-base transform (4x4), or None for base-frame data.
        rejected: rows rejected as outliers.
        uncertainty: parameter standard deviations and the predicted workspace accuracy.
        target_labels: the reflectors' labels as in the data, one per row of ``tool_points``.
        nominal_parameters: the whole parameter vector of the "before" model (kinematic errors
            zero, tracker frame and points fitted).
        warnings: what may be wrong with this result (:class:`~pincal.diagnostics.Diagnostic`).
        selection: the cross-validated comparison of error models and priors, or None.
        prior: the prior toward the nominal model of the fit, or None (plain least squares).
        urdf: the URDF-exact model written to ``calibrated.urdf`` when :attr:`model` is not one
            (:class:`UrdfModel`), or None (the calibrated model is a URDF, or no revolute
            candidate was compared).
        kind_state: the measurement kind's fitted quantities by name (``MeasurementKind.state``,
            SI: a tracker frame, reflector points, a sensor's mounting, fixed targets); empty
            when unknown.
        gauge: which directions (base frame, scale) the data leave unobservable and how they
            were fixed (:class:`~pincal.identification.gauge.Gauge`), or None.
        features: the fitted features of rows without a reading, by label (kind, geometry in the
            base frame, radius or length, rows), or None.
    """

    model: PoeModel
    nominal: PoeModel
    error_model: ErrorModel
    parameters: Array
    method: str
    seed: int
    weighting: Weighting
    stages: tuple[StageResult, ...]
    chosen: str
    identification_before: ErrorStats
    identification_after: ErrorStats
    validation_before: ErrorStats | None
    validation_after: ErrorStats | None
    observability: ObservabilityIndices
    identification: MeasurementSet
    validation: MeasurementSet | None
    total_time_s: float
    frame: str = "base"
    problem: Any = None
    full_parameters: Array | None = None
    free: Array | None = None
    tool_points: Array | None = None
    tracker: Array | None = None
    rejected: tuple[Any, ...] = ()
    uncertainty: Any = None
    target_labels: tuple[str, ...] = ()
    nominal_parameters: Array | None = None
    warnings: tuple[Diagnostic, ...] = ()
    selection: Any = None
    prior: Any = None
    urdf: UrdfModel | None = None
    kind_state: dict[str, Any] = field(default_factory=dict)
    gauge: Any = None
    features: dict[str, Any] | None = None

    # ------------------------------------------------------------------ layouts
    def paper_table(self) -> Array:
        """Identified errors in the paper's Table 2 layout, ``(6, n + 1)`` (rows: dw [rad], dv [mm])."""
        return self.error_model.to_paper_table(self.parameters)

    def stage(self, name: str) -> StageResult:
        """The stage called ``name``."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"no stage {name!r}; stages: {[s.name for s in self.stages]}")

    @property
    def fixed_parameters(self) -> tuple[str, ...]:
        """Names of the parameters fixed as unobservable by this data."""
        if self.free is None or self.problem is None:
            return ()
        return tuple(n for n, f in zip(self.problem.param_names, self.free, strict=True) if not f)

    @property
    def timing_s(self) -> dict[str, float]:
        """Wall time per stage and in total [s]."""
        out = {s.name: s.wall_time_s for s in self.stages}
        out["total"] = self.total_time_s
        return out

    # ------------------------------------------------------------------ reports
    def report(self) -> dict[str, Any]:
        """A JSON-ready dict of everything the calibration found (schema: docs/reference/report-json.md)."""
        from pincal._version import __version__

        def stats(s: ErrorStats | None) -> dict[str, Any] | None:
            return None if s is None else s.to_dict()

        columns = [f"xi_{i + 1}" for i in range(self.nominal.n_joints)] + ["xi_SH"]
        ident, valid = self.identification, self.validation
        return {
            "pincal_version": __version__,
            "pinocchio_version": pin.__version__,
            "method": self.method,
            "error_model": self.error_model.name,
            "n_parameters": self.error_model.n_params,
            "seed": self.seed,
            "chosen_stage": self.chosen,
            "robot": {
                "base_frame": self.nominal.base_frame,
                "tool_frame": self.nominal.tool_frame,
                "joint_names": list(self.nominal.joint_names),
            },
            "data": {
                "identification_source": ident.source,
                "validation_source": None if valid is None else valid.source,
                "simulated": ident.is_simulated and (valid is None or valid.is_simulated),
                "orientation": ident.has_orientation,
            },
            "weighting": self.weighting.describe(),
            "identification": {"before": stats(self.identification_before), "after": stats(self.identification_after)},
            "validation": {"before": stats(self.validation_before), "after": stats(self.validation_after)},
            "stages": [s.to_dict() for s in self.stages],
            "observability": self.observability.to_dict(),
            "frame": self.frame,
            "kind_state": json_ready(self.kind_state),
            "kind_state_nominal": json_ready(self._nominal_kind_state()),
            "fixed_parameters": list(self.fixed_parameters),
            "target_labels": list(self.target_labels),
            "target_points_m": None if self.tool_points is None else self.tool_points.tolist(),
            "tracker_from_base": None if self.tracker is None else np.asarray(self.tracker).tolist(),
            "outliers": {
                "rejected": [
                    {"row": r.row, "index": r.index, "position_error_mm": r.position_error_mm} for r in self.rejected
                ],
                "n_rejected": len(self.rejected),
            },
            "uncertainty": self._uncertainty_report(),
            "parameters": {
                "names": list(self.error_model.param_names),
                "units": list(self.error_model.param_units),
                "values": [float(x) for x in self.parameters],
                "paper_table": {
                    "rows": list(PAPER_ROWS),
                    "columns": columns,
                    "values": self.paper_table().tolist(),
                },
            },
            "timing_s": self.timing_s,
            "prior": None if self.prior is None else self.prior.to_dict(),
            "cross_validation": None if self.selection is None else self.selection.to_dict(),
            "warnings": [w.to_dict() for w in self.warnings],
            "compliance": _compliance_report(self.model),
            "urdf": None if self.urdf is None else self.urdf.to_dict(),
            "gauge": None if self.gauge is None else self.gauge.to_dict(),
            "features": self.features,
        }

    def _nominal_kind_state(self) -> dict[str, Any] | None:
        """The kind's quantities fitted with the nominal kinematics (the "before" model), or None when unknown."""
        if self.problem is None or self.nominal_parameters is None:
            return None
        return self.problem.state(self.nominal_parameters)

    def _uncertainty_report(self) -> dict[str, Any] | None:
        """The report's ``"uncertainty"``: the parameters' standard deviations, or what a kept nominal model is."""
        if self.chosen == "nominal":
            held_out = None if self.selection is None else self.selection.chosen_score.rms_mm
            return {
                "kept_nominal": True,
                "meaning": (
                    "no kinematic parameter was fitted (the nominal model was kept): there is no parameter "
                    "uncertainty to propagate; the nominal model's accuracy on held-out configurations is the "
                    "cross-validated RMS position error"
                ),
                "cross_validated_rms_mm": held_out,
            }
        if self.uncertainty is None or self.problem is None:
            return None
        return self.uncertainty.to_dict(self.problem.param_names)

    def table(self) -> str:
        """The paper-style table: ACPE/ACAE of the nominal model and after each stage."""

        def cells(s: ErrorStats | None) -> list[str]:
            if s is None:
                return ["-", "-"]
            return [f"{s.acpe_mm:.4f}", "-" if s.acae_deg is None else f"{s.acae_deg:.4f}"]

        registered = self.problem is not None and self.problem.n_params > self.problem.n_kinematic
        nominal = "nominal (frame/points fitted)" if registered else "nominal model"
        rows = [[nominal, *cells(self.identification_before), *cells(self.validation_before), "", ""]]
        for s in self.stages:
            mark = " *" if s.name == self.chosen else ""
            row = [s.name + mark, *cells(s.identification), *cells(s.validation), f"{s.wall_time_s:.3f}", s.note]
            rows.append(row)
        n_id = len(self.identification)
        n_va = 0 if self.validation is None else len(self.validation)
        simulated = " (SIMULATED data)" if self.identification.is_simulated else ""
        fit = "" if self.prior is None else f", {self.prior.describe()}"
        if self.chosen == "nominal":
            fit = ", kinematics kept nominal"
        title = (
            f"pincal {self.method}, error model {self.error_model.describe()}"
            f"{fit}, {n_id} identification / {n_va} validation rows{simulated}"
        )
        headers = ["stage", "ident ACPE [mm]", "ident ACAE [deg]", "valid ACPE [mm]", "valid ACAE [deg]"]
        headers += ["time [s]", ""]
        footer = f"* the result ({self.chosen}); total {self.total_time_s:.3f} s"
        footer += f"; weighting: {self.weighting.describe()}"
        if self.model.compliance is not None:
            footer += f"\njoint compliance of {', '.join(self.model.compliance.compliant_joints)} ({_URDF_NOTE})"
        if self.selection is not None:
            footer += "\n" + self.cross_validation_text()
        if self.urdf is not None:
            where = "validation" if self.validation_after is not None else "identification"
            after = self.validation_after if self.validation_after is not None else self.identification_after
            before = self.validation_before if self.validation_before is not None else self.identification_before
            footer += "\n" + self.urdf.summary(after, before, where)
        if self.gauge is not None and self.gauge.describe():
            footer += "\n" + self.gauge.describe()
        text = format_table(headers, rows, title=title) + "\n" + footer
        if self.warnings:
            text += "\n" + format_warnings(self.warnings)
        return text

    def cross_validation_text(self) -> str:
        """One line: the cross-validated error of the chosen fit beside the nominal model's."""
        if self.selection is None:
            return "no cross-validation (too few configurations)"
        chosen = self.selection.chosen_score
        text = (
            f"cross-validated RMS position error ({self.selection.n_folds} folds by configuration): "
            f"{chosen.rms_mm:.4g} mm ({chosen.candidate.name})"
        )
        nominal = [s for s in self.selection.scores if s.candidate.nominal]
        if nominal and not chosen.candidate.nominal:
            text += f", nominal model {nominal[0].rms_mm:.4g} mm"
        return text

    def paper_table_text(self, truth: Array | None = None) -> str:
        """The identified errors in the paper's Table 2 layout, optionally beside a known truth."""
        table = self.paper_table()
        columns = [f"xi_{i + 1}" for i in range(self.nominal.n_joints)] + ["xi_SH"]
        rows = []
        for r, label in enumerate(PAPER_ROWS):
            rows.append([label, *(f"{x:+.3e}" for x in table[r])])
            if truth is not None:
                rows.append(["  truth", *(f"{x:+.3e}" for x in np.asarray(truth)[r])])
        return format_table(["", *columns], rows, title="identified errors (paper Table 2 layout)")


def json_ready(value: Any) -> Any:
    """``value`` with numpy arrays and numbers as lists and floats, tuples as lists (for ``report.json``)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


_URDF_NOTE = "the URDF cannot hold it: the sidecar keeps it and pincal.load_calibrated restores it"


def _compliance_report(model: PoeModel) -> dict[str, Any] | None:
    """The report's ``"compliance"`` entry (the sidecar's, and where it lives), or None for a rigid model."""
    if model.compliance is None:
        return None
    return {**model.compliance.to_dict(), "urdf": _URDF_NOTE}
