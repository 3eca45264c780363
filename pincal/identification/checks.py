"""Is the calibration's result trustworthy? The checks behind ``IdentificationResult.warnings``.

Each check compares numbers the calibration already has and, when the result may be wrong,
returns a :class:`~pincal.diagnostics.Diagnostic` with its evidence and the likely fix:

- ``worse-than-nominal``: the calibrated model predicts validation rows, or held-out
  configurations (cross-validation), worse than the registered nominal model;
- ``kept-nominal``: cross-validation found no fitted model that predicts new poses better than
  the nominal kinematics, so the result stays at the nominal model;
- ``position-attitude-tradeoff``: position gets worse while attitude improves, or the reverse;
- ``predicted-accuracy``: the accuracy predicted over the workspace from the parameters'
  uncertainty is worse than the fit's own residual or than the nominal model's error (the
  parameters are poorly determined by these poses);
- ``urdf-loses-improvement``: the URDF alone (without the sidecar's gains, pitches and
  compliance) keeps less than half of the improvement.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pincal.diagnostics import Diagnostic
from pincal.identification.metrics import ErrorStats, error_stats
from pincal.identification.residuals import CalibrationProblem
from pincal.identification.selection import Selection
from pincal.kinematics.lie import Array

#: Two mean errors closer than this (relative) are equal: a kept nominal model is not "worse".
RELATIVE_TOLERANCE = 1e-6
#: ... or closer than this [mm].
ABSOLUTE_TOLERANCE_MM = 1e-6


def exceeds(after: float, before: float) -> bool:
    """``after`` above ``before`` by more than the comparison tolerance (rounding is not a change)."""
    return after > before + max(RELATIVE_TOLERANCE * abs(before), ABSOLUTE_TOLERANCE_MM)


def _fmt(stats: ErrorStats) -> str:
    text = f"{stats.acpe_mm:.4g} mm"
    if stats.acae_deg is not None:
        text += f" / {stats.acae_deg:.4g} deg"
    return text


def worse_than_nominal(before: ErrorStats | None, after: ErrorStats | None, where: str) -> Diagnostic | None:
    """The calibrated model's mean position error on ``where`` above the nominal model's."""
    if before is None or after is None or not exceeds(after.acpe_mm, before.acpe_mm):
        return None
    return Diagnostic(
        code="worse-than-nominal",
        message=f"the calibrated model predicts the {where} worse than the nominal model.",
        evidence=f"{where}: mean position error {before.acpe_mm:.4g} mm before, {after.acpe_mm:.4g} mm after",
        fix=(
            "measure more configurations spread over the workspace, check the data's frame and units, "
            "or keep the nominal model"
        ),
    )


def tradeoff(before: ErrorStats | None, after: ErrorStats | None, where: str) -> Diagnostic | None:
    """Position worse while attitude better, or the reverse."""
    if before is None or after is None or before.acae_deg is None or after.acae_deg is None:
        return None
    position_worse = exceeds(after.acpe_mm, before.acpe_mm)
    attitude_worse = exceeds(after.acae_deg, before.acae_deg)
    position_better = exceeds(before.acpe_mm, after.acpe_mm)
    attitude_better = exceeds(before.acae_deg, after.acae_deg)
    if not ((position_worse and attitude_better) or (attitude_worse and position_better)):
        return None
    worse, better = ("position", "attitude") if position_worse else ("attitude", "position")
    return Diagnostic(
        code="position-attitude-tradeoff",
        message=f"on the {where}, {worse} gets worse while {better} improves.",
        evidence=f"{where}: {_fmt(before)} before, {_fmt(after)} after (mean position / attitude error)",
        fix=(
            "the weighting trades one for the other: give the measurement sigmas "
            "(Weighting(sigma_position_m=..., sigma_orientation_rad=...)) or check the orientation data"
        ),
    )


def cross_validation_checks(selection: Selection | None) -> list[Diagnostic]:
    """``kept-nominal`` and ``worse-than-nominal`` (cross-validated) from the model selection."""
    if selection is None:
        return []
    nominal = [s for s in selection.scores if s.candidate.nominal]
    chosen = selection.chosen_score
    out = []
    if selection.chosen.nominal:
        best = min((s for s in selection.scores if not s.candidate.nominal), key=lambda s: s.cost_per_row, default=None)
        evidence = f"held-out RMS position error: nominal {chosen.rms_mm:.4g} mm"
        if best is not None:
            evidence += f", best fitted model ({best.candidate.name}) {best.rms_mm:.4g} mm"
        out.append(
            Diagnostic(
                code="kept-nominal",
                message=(
                    "no fitted model predicts held-out configurations better than the nominal kinematics; "
                    "the result stays at the nominal model (frame and reflector points fitted)."
                ),
                evidence=evidence + f" ({selection.n_folds}-fold cross-validation by configuration)",
                fix="measure more configurations, spread over the workspace, or with less noise",
            )
        )
    elif nominal and exceeds(chosen.cost_per_row, nominal[0].cost_per_row):
        out.append(
            Diagnostic(
                code="worse-than-nominal",
                message="the calibrated model predicts held-out configurations worse than the nominal model.",
                evidence=(
                    f"cross-validated RMS position error {chosen.rms_mm:.4g} mm against {nominal[0].rms_mm:.4g} mm "
                    f"for the nominal model ({selection.n_folds} folds)"
                ),
                fix="use the default error model and prior (error_model='auto', prior='auto'), or measure more poses",
            )
        )
    return out


def predicted_accuracy(uncertainty: Any, residual: ErrorStats, nominal: ErrorStats) -> Diagnostic | None:
    """The predicted workspace accuracy worse than the fit's residual or the nominal error."""
    if uncertainty is None:
        return None
    predicted = float(uncertainty.predicted_mean_mm)
    if not np.isfinite(predicted):
        return None
    limit = min(residual.rms_mm, nominal.rms_mm)
    if predicted <= limit:
        return None
    return Diagnostic(
        code="predicted-accuracy",
        message=(
            "the accuracy predicted over the workspace from the parameters' uncertainty is worse than the fit's "
            "residual or the nominal model's error: some parameters are poorly determined by these poses."
        ),
        evidence=(
            f"predicted RMS position error {predicted:.4g} mm (mean over the data's joint ranges), residual RMS "
            f"{residual.rms_mm:.4g} mm, nominal RMS {nominal.rms_mm:.4g} mm"
        ),
        fix="add configurations where the joints move more (pincal select-poses chooses them), or use a prior",
    )


def urdf_refit_keeps_improvement(kept_share: float | None, candidate: str) -> Diagnostic | None:
    """The URDF-exact refit written to ``calibrated.urdf`` keeps less than half of the calibrated model's gain."""
    if kept_share is None or kept_share >= 0.5:
        return None
    return Diagnostic(
        code="urdf-loses-improvement",
        message=(
            f"calibrated.urdf alone (the best URDF-exact fit, {candidate}) keeps {max(kept_share, 0.0):.0%} of the "
            "calibrated model's improvement: these data need what a URDF cannot hold (joint gains, pitches or "
            "compliance)."
        ),
        evidence=f"share of the mean position error gained over the nominal model: {kept_share:.3g}",
        fix="load the URDF with its sidecar (pincal.load_calibrated) wherever the calibrated model is needed",
    )


def urdf_keeps_improvement(
    problem: CalibrationProblem,
    p_final: Array,
    before: ErrorStats,
    after: ErrorStats,
    urdf_kinematics: Array | None,
) -> Diagnostic | None:
    """The URDF alone (nearest URDF kinematics, no compliance) keeps less than half of the improvement.

    Args:
        problem: the calibration problem (identification rows).
        p_final: the result's parameters.
        before: the registered nominal model's errors on those rows.
        after: the result's errors on those rows.
        urdf_kinematics: the kinematic parameters of the nearest URDF model (poe42), or None
            when the kinematics are a URDF already (revolute).
    """
    has_compliance = problem.compliance_block.stop > problem.compliance_block.start
    if urdf_kinematics is None and not has_compliance:
        return None
    p_urdf = p_final.copy()
    if urdf_kinematics is not None:
        p_urdf[problem.kinematic_block] = urdf_kinematics
    p_urdf[problem.compliance_block] = 0.0  # a URDF holds no compliance
    urdf = error_stats(*problem.errors(p_urdf))
    gained = before.acpe_mm - after.acpe_mm
    if gained <= 0:
        return None
    kept = (before.acpe_mm - urdf.acpe_mm) / gained
    if kept >= 0.5:
        return None
    return Diagnostic(
        code="urdf-loses-improvement",
        message=(
            f"the calibrated URDF alone keeps {max(kept, 0.0):.0%} of the improvement: "
            + ("the joint gains and pitches of the poe42 model" if urdf_kinematics is not None else "the compliance")
            + " cannot be held by a URDF."
        ),
        evidence=(
            f"identification mean position error {before.acpe_mm:.4g} mm nominal, {after.acpe_mm:.4g} mm calibrated, "
            f"{urdf.acpe_mm:.4g} mm with the URDF alone"
        ),
        fix=(
            "load the URDF with its sidecar (pincal.load_calibrated); for a URDF-only model calibrate with "
            "--error-model revolute --compliance none"
        ),
    )
