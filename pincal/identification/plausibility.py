r"""Plausibility checks of a calibration: garbage in should not give a confident result.

A least-squares fit always finds *some* parameters. When the data are in other units than their
headers say, in another frame, full of gross errors, too few, or do not move a joint, the fit can
still end with small residuals and a small predicted accuracy. :func:`plausibility_diagnostics`
reads an :class:`~pincal.identification.IdentificationResult` (nothing else) and returns one
:class:`~pincal.diagnostics.Diagnostic` per finding, each naming its evidence and the likely fix:

- ``large-errors``: an identified kinematic error beyond any manufacturing tolerance
  (:data:`MAX_LENGTH_ERROR_M`, :data:`MAX_ANGLE_ERROR_RAD`): units or frame;
- ``scale-mismatch``: the spread of the measured points differs from the spread the nominal
  model predicts at the same joints by a factor (1000: metres under ``[mm]``); only for rows that
  are tool points in a fixed frame (:func:`reads_tool_points`), not for a sensor on the hand
  reading fixed targets (their spread is the sensor's field of view);
- ``other-frame``: base-frame data that a rigid transform brings much closer to the nominal
  model (tracker-frame data without ``--frame tracker``);
- ``heavy-tails``: rows whose weighted residual is far above the median (suggest ``--outliers reject``;
  the factor is :func:`tail_factor` of the items' dimension);
- ``few-configurations``: fewer residuals than :data:`COMFORTABLE_RATIO` times the free
  parameters (below :data:`MINIMUM_RATIO` :func:`check_enough_configurations` refuses);
- ``joint-barely-moves``: a joint whose range over the rows is below
  :data:`MIN_REVOLUTE_RANGE_RAD` / :data:`MIN_PRISMATIC_RANGE_M`: its parameters are poorly determined;
- ``prediction-unsupported``: a predicted accuracy the data cannot support (no degrees of
  freedom, or a validation error far above what identification and prediction give).

Thresholds are module constants, stated in docs/guide/promises.md ("Warned").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pincal.diagnostics import Diagnostic
from pincal.exceptions import InputError
from pincal.kinematics.poe import PRISMATIC

#: An identified length error above this [m] is not a manufacturing error (20 mm).
MAX_LENGTH_ERROR_M = 20e-3
#: An identified angle error above this [rad] is not a manufacturing error (5 deg).
MAX_ANGLE_ERROR_RAD = math.radians(5.0)
#: Measured over predicted spread of the points outside [1/x, x] means a unit mix-up.
SCALE_TOLERANCE = 1.5
#: Base-frame data whose rigid registration onto the nominal model lowers the mean error by this
#: factor (and from above :data:`MAX_LENGTH_ERROR_M`) look like tracker-frame data.
FRAME_GAIN = 5.0
#: Rows whose weighted residual exceeds this many times the median are gross errors (the same
#: factor as ``CalibrationSettings.outlier_threshold``).
HEAVY_TAIL_FACTOR = 5.0
#: Refuse with fewer residuals than this many times the free parameters.
MINIMUM_RATIO = 2.0
#: Warn with fewer residuals than this many times the free parameters.
COMFORTABLE_RATIO = 5.0
#: A revolute joint moving less than this [rad] over the rows (10 deg) barely moves.
MIN_REVOLUTE_RANGE_RAD = math.radians(10.0)
#: A prismatic joint moving less than this [m] over the rows (10 mm) barely moves.
MIN_PRISMATIC_RANGE_M = 10e-3
#: A validation RMS error above this many times the expected one (identification RMS and
#: predicted accuracy combined) means the prediction is not supported by the data.
PREDICTION_FACTOR = 2.0


def minimum_rows(n_free_parameters: int, residuals_per_row: float, ratio: float = MINIMUM_RATIO) -> int:
    """Rows (configurations) needed for ``ratio`` times as many residuals as free parameters (a pair's row: 1/2)."""
    return max(1, math.ceil(ratio * n_free_parameters / max(residuals_per_row, 1e-300)))


def check_enough_configurations(
    n_configurations: int,
    n_free_parameters: int,
    residuals_per_configuration: float,
    source: str | None = None,
    n_residuals: int | None = None,
) -> None:
    """Refuse data with fewer than :data:`MINIMUM_RATIO` distinct residuals per free parameter (any prior).

    With as many residuals as parameters a fit is exact whatever the data (identification error
    1e-13 mm, predicted accuracy 1e-10 mm); twice as many is the least that leaves the noise
    something to average over. Only distinct configurations count: a pose measured 20 times
    adds noise averaging, not geometry.

    Args:
        n_configurations: distinct identification configurations.
        n_free_parameters: parameters the fit identifies.
        residuals_per_configuration: distinct residuals per configuration (6 for a full pose, 3
            per reflector point).
        source: the data's file, to name in the message.
        n_residuals: the distinct residuals (default ``n_configurations * residuals_per_configuration``).

    Raises:
        InputError: below the minimum; the message states the minimum and a comfortable number.
    """
    m = round(n_configurations * residuals_per_configuration) if n_residuals is None else n_residuals
    if m >= MINIMUM_RATIO * n_free_parameters:
        return
    per = max(residuals_per_configuration, 1e-300)
    where = f"{source}: " if source else ""
    raise InputError(
        f"{where}{_count(n_configurations, 'distinct configuration')} give {m} distinct residuals for "
        f"{n_free_parameters} free parameters; at least {math.ceil(MINIMUM_RATIO * n_free_parameters / per)} "
        f"configurations are needed ({MINIMUM_RATIO:g} residuals per parameter, for every prior), "
        f"{math.ceil(COMFORTABLE_RATIO * n_free_parameters / per)} are comfortable: measure more configurations"
    )


def plausibility_diagnostics(result: Any) -> list[Diagnostic]:
    """Every plausibility warning about a calibration result (empty when nothing is suspect).

    Args:
        result: an :class:`~pincal.identification.IdentificationResult`.
    """
    checks = (
        _large_errors,
        _scale_mismatch,
        _other_frame,
        _heavy_tails,
        _few_configurations,
        _barely_moving_joints,
        _prediction_unsupported,
    )
    found: list[Diagnostic] = []
    for check in checks:
        found.extend(check(result))
    return found


# ---------------------------------------------------------------------- helpers
def reads_tool_points(result: Any) -> bool:
    """The rows are tool points (or poses) measured in a fixed frame, the base's or a tracker's."""
    from pincal.identification.kinds.fixed_frame import BaseFrame

    kind = getattr(result.problem, "kind", None)
    return isinstance(kind, BaseFrame) if kind is not None else result.frame in ("base", "tracker")


def _n_free(result: Any) -> int:
    if result.free is not None:
        return int(np.count_nonzero(result.free))
    return int(result.error_model.n_params)


def _residuals_per_row(result: Any) -> float:
    if not result.identification.has_readings and result.problem is not None:  # 3 on a point, 1 on a plane, 1/2 a pair
        return result.problem.n_residuals / max(len(result.identification), 1)
    return 6 if result.identification.has_orientation else 3


def _nominal_points(result: Any) -> np.ndarray:
    """The nominal model's prediction of each identification row's measured point [m]."""
    mset = result.identification
    T = result.nominal.forward(mset.joints)
    points = np.zeros((1, 3)) if result.tool_points is None else np.asarray(result.tool_points, dtype=float)
    targets = np.asarray(mset.targets, dtype=int)
    local = points[np.clip(targets, 0, len(points) - 1)] if len(points) else np.zeros((len(mset), 3))
    return np.einsum("nij,nj->ni", T[:, :3, :3], local) + T[:, :3, 3]


def tail_factor(dimension: int) -> float:
    """The heavy-tail factor for items of ``dimension`` components: :data:`HEAVY_TAIL_FACTOR` from 3 up.

    Below 3 (a touch probe's distance to a plane or sphere, a ball-bar pair) the norm of Gaussian
    noise spreads wider about its median; the factor then gives the same tail probability as
    :data:`HEAVY_TAIL_FACTOR` does for a 3-component item (chi distributions): 10.6 for one.
    """
    if dimension >= 3:
        return HEAVY_TAIL_FACTOR
    import scipy.stats  # here, not at import: `import pincal` leaves scipy.linalg unloaded (tests/test_threads.py)

    tail = scipy.stats.chi(3).sf(HEAVY_TAIL_FACTOR * scipy.stats.chi(3).median())
    return float(scipy.stats.chi(dimension).isf(tail) / scipy.stats.chi(dimension).median())


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _spread(points: np.ndarray) -> float:
    """RMS distance of points from their centroid (invariant under rigid transforms) [m]."""
    return float(np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=1))))


def _units_fix(result: Any) -> str:
    return (
        "check the units in the column headers (x[mm] or x[m], q[deg] or q[rad]), "
        + ("give --frame tracker if the rows are in the tracker's frame, " if result.frame == "base" else "")
        + "and that the robot, base and tool frames are the ones measured"
    )


# ---------------------------------------------------------------------- checks
def _large_errors(result: Any) -> list[Diagnostic]:
    """Identified kinematic errors beyond any manufacturing tolerance."""
    values = np.asarray(result.parameters, dtype=float)
    units = result.error_model.param_units
    names = result.error_model.param_names
    limits = np.array([MAX_LENGTH_ERROR_M if u == "m" else MAX_ANGLE_ERROR_RAD for u in units])
    ratio = np.abs(values) / limits
    bad = np.flatnonzero(~(ratio <= 1.0))  # NaN counts as bad
    if bad.size == 0:
        return []
    before = result.identification_before.acpe_mm
    worst = bad[np.argsort(-np.nan_to_num(ratio[bad], nan=np.inf))][:3]
    shown = ", ".join(
        f"{names[i]} = {values[i] * 1e3:.4g} mm"
        if units[i] == "m"
        else f"{names[i]} = {math.degrees(values[i]):.4g} deg"
        for i in worst
    )
    return [
        Diagnostic(
            code="large-errors",
            message=(
                f"{_count(bad.size, 'identified kinematic error')} beyond any manufacturing tolerance "
                f"({MAX_LENGTH_ERROR_M * 1e3:g} mm, {math.degrees(MAX_ANGLE_ERROR_RAD):g} deg): the data do not "
                "fit this robot as given"
            ),
            evidence=f"{shown}; nominal model on the identification rows: ACPE {before:.4g} mm",
            fix=_units_fix(result),
        )
    ]


def _scale_mismatch(result: Any) -> list[Diagnostic]:
    """Measured points spread by a factor more (or less) than the nominal model predicts."""
    if len(result.identification) < 3 or not reads_tool_points(result):
        return []
    predicted = _spread(_nominal_points(result))
    measured = _spread(result.identification.readings)
    if not (predicted > 0 and math.isfinite(measured)):
        return []
    ratio = measured / predicted
    if 1 / SCALE_TOLERANCE <= ratio <= SCALE_TOLERANCE:
        return []
    hint = ""
    for factor, text in ((1e-3, "metres under a [mm] header"), (1e3, "millimetres under a [m] header")):
        if abs(math.log10(ratio / factor)) < 0.1:
            hint = f" (looks like {text})"
    return [
        Diagnostic(
            code="scale-mismatch",
            message=f"the measured points spread {ratio:.4g} times as far as the nominal robot's{hint}",
            evidence=(
                f"RMS distance from the centroid: measured {measured * 1e3:.4g} mm, nominal model at the same "
                f"joints {predicted * 1e3:.4g} mm, over {len(result.identification)} rows"
            ),
            fix="check the length unit in the position headers (x[mm] or x[m]) and the joint unit (q[deg] or q[rad])",
        )
    ]


def _other_frame(result: Any) -> list[Diagnostic]:
    """Base-frame data that a rigid transform brings much closer to the nominal model."""
    from pincal.identification.tracker import kabsch

    before = result.identification_before.acpe_mm
    if result.frame != "base" or not before > MAX_LENGTH_ERROR_M * 1e3 or len(result.identification) < 3:
        return []  # (rows without a reading have their own frames: "probe", "ball-bar")
    nominal = _nominal_points(result)
    measured = result.identification.readings
    try:
        X = kabsch(nominal, measured)
    except InputError:
        return []
    registered = nominal @ X[:3, :3].T + X[:3, 3]
    after = float(np.mean(np.linalg.norm(registered - measured, axis=1))) * 1e3
    if not after * FRAME_GAIN < before:
        return []
    return [
        Diagnostic(
            code="other-frame",
            message="the rows look like they are in another frame than the robot's base frame",
            evidence=(
                f"nominal model: mean position error {before:.4g} mm as given, {after:.4g} mm after the best "
                f"rigid transform; that transform moves {np.linalg.norm(X[:3, 3]) * 1e3:.4g} mm and turns "
                f"{math.degrees(math.acos(np.clip((np.trace(X[:3, :3]) - 1) / 2, -1, 1))):.4g} deg"
            ),
            fix="give --frame tracker (frame='tracker') to estimate the tracker's frame, or transform the rows",
        )
    ]


def _heavy_tails(result: Any) -> list[Diagnostic]:
    """Rows whose weighted residual is far above the median: gross errors in the data."""
    if result.problem is None or result.full_parameters is None or len(result.identification) < 5:
        return []
    norms = result.problem.item_norms(result.full_parameters)
    median = float(np.median(norms))
    if not median > 0:
        return []
    sizes = np.diff(result.problem.kind.layout.item_offsets)
    far = np.zeros(len(norms), dtype=bool)
    for d in np.unique(sizes):  # items of one dimension against their own median (a plane's 1, a pivot's 3)
        group = sizes == d
        far[group] = norms[group] > tail_factor(int(d)) * float(np.median(norms[group]))
    far = np.flatnonzero(far)
    if far.size == 0:
        return []
    dp, _ = result.problem.errors(result.full_parameters)
    pos_mm = np.linalg.norm(dp, axis=1) * 1e3
    rows = result.identification.rows[result.problem.kind.layout.item_rows[:, 0]]
    order = far[np.argsort(-norms[far])]
    shown = ", ".join(f"line {int(rows[i])} ({pos_mm[i]:.3g} mm)" for i in order[:5])
    more = f", and {far.size - 5} more" if far.size > 5 else ""
    fix = (
        "give --outliers reject (outliers='reject'), or check those rows"
        if not result.rejected
        else "check those rows (rejection stopped with these left), or remove them"
    )
    return [
        Diagnostic(
            code="heavy-tails",
            message=(
                f"{far.size} of {len(norms)} identification rows have residuals more than "
                f"{' or '.join(f'{tail_factor(int(d)):.3g}' for d in np.unique(sizes)[::-1])} "
                "times the median: gross errors that pull the fit"
            ),
            evidence=f"median position error {float(np.median(pos_mm)):.3g} mm; {shown}{more}",
            fix=fix,
        )
    ]


def _few_configurations(result: Any) -> list[Diagnostic]:
    """Fewer distinct residuals than comfortable for the free parameters (repeated poses add no geometry)."""
    n_free, per_row = _n_free(result), _residuals_per_row(result)
    n_rows = len(result.identification)
    n_conf = result.identification.n_configurations
    m = result.problem.n_distinct_residuals if result.problem is not None else n_rows * per_row
    if m >= COMFORTABLE_RATIO * n_free:
        return []
    return [
        Diagnostic(
            code="few-configurations",
            message=(
                "few rows for the free parameters: the fit can follow the noise and the predicted accuracy "
                "is optimistic"
            ),
            evidence=(
                f"{n_rows} rows in {n_conf} distinct configurations give {m} distinct residuals for {n_free} free "
                f"parameters ({m / max(n_free, 1):.3g} per parameter; comfortable: {COMFORTABLE_RATIO:g})"
            ),
            fix=(
                f"measure at least {minimum_rows(n_free, per_row, COMFORTABLE_RATIO)} distinct configurations "
                "(pincal select-poses chooses informative ones)"
            ),
        )
    ]


def _barely_moving_joints(result: Any) -> list[Diagnostic]:
    """Joints whose range over the identification rows is too small to determine their parameters."""
    joints = np.asarray(result.identification.joints, dtype=float)
    if len(joints) == 0:
        return []
    nominal = result.nominal
    ranges = joints.max(axis=0) - joints.min(axis=0)
    revolute = np.array([kind != PRISMATIC for kind in nominal.joint_kinds])
    limits = np.where(revolute, MIN_REVOLUTE_RANGE_RAD, MIN_PRISMATIC_RANGE_M)
    still = np.flatnonzero(ranges < limits)
    if still.size == 0:
        return []
    looks_like_radians = bool(revolute.any() and np.all(np.abs(joints[:, revolute]) <= math.radians(math.pi)))
    found = []
    for k in still:
        name = nominal.joint_names[k]
        params = [p for p in result.error_model.param_names if p.startswith(f"{name}.")]
        span = f"{math.degrees(ranges[k]):.3g} deg" if revolute[k] else f"{ranges[k] * 1e3:.3g} mm"
        fix = (
            "the joint values look like radians under a [deg] header: label the columns q[rad]"
            if looks_like_radians
            else f"measure configurations that move joint {name!r} over a wide range (pincal select-poses)"
        )
        found.append(
            Diagnostic(
                code="joint-barely-moves",
                message=f"joint {name!r} barely moves over the identification rows: its parameters are poorly known",
                evidence=f"range {span} over {len(joints)} rows; parameters {', '.join(params)}",
                fix=fix,
            )
        )
    return found


def _prediction_unsupported(result: Any) -> list[Diagnostic]:
    """A predicted accuracy that the data's degrees of freedom or the validation rows contradict."""
    u = result.uncertainty
    if u is None:
        return []
    predicted = float(u.predicted_mean_mm)
    if u.dof <= 0 or not math.isfinite(predicted):
        return [
            Diagnostic(
                code="prediction-unsupported",
                message="the predicted accuracy has no support: the fit has no degrees of freedom left",
                evidence=f"{u.dof} degrees of freedom (residuals minus free parameters); predicted {predicted:.3g} mm",
                fix="measure more configurations",
            )
        ]
    valid = result.validation_after
    if valid is None:
        return []
    n_free, m = _n_free(result), len(result.identification) * _residuals_per_row(result)
    # The identification RMS underestimates the noise by sqrt((m - n) / m); add the model's own error.
    ident_rms = result.identification_after.rms_mm * math.sqrt(m / max(m - n_free, 1))
    expected = math.hypot(ident_rms, predicted)
    if not valid.rms_mm > PREDICTION_FACTOR * expected:
        return []
    return [
        Diagnostic(
            code="prediction-unsupported",
            message=(
                "the validation rows are fitted far worse than the identification rows and the predicted "
                "accuracy say: the data do not support the prediction"
            ),
            evidence=(
                f"validation RMS {valid.rms_mm:.4g} mm; "
                f"identification RMS {result.identification_after.rms_mm:.3g} mm, "
                f"predicted {predicted:.3g} mm ({u.dof} degrees of freedom)"
            ),
            fix=(
                "measure more configurations spread over every joint's range; check for unmodelled effects "
                "(compliance, a loose reflector) and joints that barely move"
            ),
        )
    ]
