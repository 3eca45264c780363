"""What the view draws, computed without a server or a browser: :func:`build_scene` and :class:`CalibrationScene`.

Both models\u0027 predictions of every measured row in the world frame of the view, their errors,
the magnified error vectors (one factor per model, :func:`nice_factor`) and the configurations
to step through; :mod:`pincal.view.visualization` draws it in Meshcat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet
from pincal.view.robot_geometry import magnified_model


@dataclass(frozen=True, eq=False)
class CalibrationScene:
    """What the view draws, computed without a server; positions in the world frame [m].

    Attributes:
        nominal: the nominal model.
        calibrated: the calibrated model, or None (a data set viewed against the nominal model).
        world_from_base: ``(4, 4)`` pose of the base frame {S} in the world (the model's root).
        configurations: ``(C, n)`` distinct measured configurations [rad or m], in row order.
        configuration_sets: ``(C,)`` ``"identification"`` or ``"validation"`` per configuration.
        measured: ``(N, 3)`` measured points.
        predicted_nominal: ``(N, 3)`` points the nominal model predicts (not magnified).
        predicted_calibrated: ``(N, 3)`` points the calibrated model predicts, or None.
        validation_rows: ``(N,)`` True for validation rows.
        row_configuration: ``(N,)`` index into ``configurations`` of each row.
        factor: magnification of the nominal model's errors (vectors and ghost robot).
        calibrated_factor: magnification of the calibrated model's errors (vectors).
        simulated: the measurements are simulated.
        title: what the page title says.
    """

    nominal: PoeModel
    calibrated: PoeModel | None
    world_from_base: Array
    configurations: Array
    configuration_sets: tuple[str, ...]
    measured: Array
    predicted_nominal: Array
    predicted_calibrated: Array | None
    validation_rows: np.ndarray
    row_configuration: np.ndarray
    factor: float
    calibrated_factor: float
    simulated: bool
    title: str = field(default="")

    @property
    def n_configurations(self) -> int:
        """Number of measured configurations the view can step through."""
        return len(self.configurations)

    @property
    def models(self) -> tuple[str, ...]:
        """``("nominal", "calibrated")``, or ``("nominal",)`` without a calibrated model."""
        return ("nominal",) if self.calibrated is None else ("nominal", "calibrated")

    def factor_of(self, which: str) -> float:
        """The magnification of ``"nominal"`` or ``"calibrated"`` errors."""
        return self.factor if which == "nominal" else self.calibrated_factor

    def predicted(self, which: str) -> Array:
        """``(N, 3)`` points predicted by ``"nominal"`` or ``"calibrated"`` (not magnified) [m]."""
        predicted = self.predicted_nominal if which == "nominal" else self.predicted_calibrated
        if predicted is None:
            raise InputError("the scene has no calibrated model")
        return predicted

    def errors_m(self, which: str) -> Array:
        """``(N,)`` position error of each row under a model, ``|p - m|`` [m]."""
        return np.linalg.norm(self.predicted(which) - self.measured, axis=1)

    def magnified(self, which: str) -> Array:
        """``(N, 3)`` drawn prediction of a model: ``m + factor (p - m)`` with that model's factor [m]."""
        return self.measured + self.factor_of(which) * (self.predicted(which) - self.measured)

    def error_segments(self, which: str) -> Array:
        """``(3, 2N)`` end points of the magnified error vectors (measured point, drawn prediction) [m]."""
        pairs = np.stack([self.measured, self.magnified(which)], axis=1).reshape(-1, 3)
        return pairs.T.astype(np.float32)

    def rows_of(self, index: int) -> np.ndarray:
        """Row indices measured at configuration ``index``."""
        return np.flatnonzero(self.row_configuration == index)

    def ghost(self) -> PoeModel:
        """The robot drawn as the nominal ghost: the nominal one, its kinematic errors x :attr:`factor`."""
        if self.calibrated is None:
            return self.nominal
        return magnified_model(self.nominal, self.calibrated, self.factor)

    def tool_poses(self, theta: ArrayLike) -> dict[str, Array]:
        """World poses ``(4, 4)`` of the tool frame of each model at one configuration."""
        theta = np.asarray(theta, dtype=float)
        out = {"nominal": self.world_from_base @ self.nominal.forward(theta)}
        if self.calibrated is not None:
            out["calibrated"] = self.world_from_base @ self.calibrated.forward(theta)
        return out


def nice_factor(error_m: float, drawn_m: float = 0.1) -> float:
    """A magnification from the 1-2-5 series that draws an error of ``error_m`` about ``drawn_m`` long.

    Args:
        error_m: a typical error [m] (e.g. a model's mean position error).
        drawn_m: the length it should have on screen [m].

    Returns:
        The factor, at least 1 (e.g. 200 for a 0.6 mm error and ``drawn_m = 0.1``).
    """
    if not error_m > 0 or not math.isfinite(error_m):
        return 1.0
    target = math.log10(max(drawn_m / error_m, 1.0))
    candidates = [
        m * 10.0**e for e in range(int(math.floor(target)) - 1, int(math.floor(target)) + 2) for m in (1, 2, 5)
    ]
    return float(min(candidates, key=lambda c: abs(math.log10(c) - target)))


def world_from_base(poe: PoeModel) -> Array:
    """``(4, 4)`` pose of the chain's base frame in the world (root) frame of its Pinocchio model."""
    model = poe.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, poe.to_q(np.zeros(poe.n_joints)))
    return np.array(data.oMf[model.getFrameId(poe.base_frame)].homogeneous)


def build_scene(
    nominal: PoeModel,
    calibrated: PoeModel | None,
    identification: MeasurementSet,
    validation: MeasurementSet | None = None,
    tool_points: ArrayLike | None = None,
    factor: float | None = None,
    tracker_from_base: ArrayLike | None = None,
    target_labels: tuple[str, ...] | None = None,
    calibrated_factor: float | None = None,
) -> CalibrationScene:
    """Compute what the view draws (no server, no browser).

    Args:
        nominal: the nominal model.
        calibrated: the calibrated model (``result.model``), or None.
        identification: identification rows (in the base frame {S}).
        validation: validation rows, or None.
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m]; default the
            tool origin.
        factor: magnification of the nominal model's errors; default :func:`nice_factor` of
            its mean position error.
        tracker_from_base: ``(4, 4)`` transform :math:`T_{TB}` for rows measured in the
            tracker's frame (``result.tracker``), or None for rows in the base frame.
        target_labels: the reflector of each row of ``tool_points`` (``result.target_labels``);
            default the reflectors the identification rows measure.
        calibrated_factor: magnification of the calibrated model's errors; default
            :func:`nice_factor` of its mean position error.

    Returns:
        The scene.
    """
    sets = [("identification", identification)] + ([("validation", validation)] if validation is not None else [])
    if any(not m.has_readings for _, m in sets):
        raise InputError(
            f"{identification.source}: the view draws measured points; rows without a reading (touch probe, ball "
            "bar) have none, and drawing their features is not supported yet: report.json (features) and the "
            "plots hold the calibration"
        )
    joints = np.vstack([m.joints for _, m in sets])
    positions = np.vstack([m.readings for _, m in sets])
    labels = identification.used_labels if target_labels is None else tuple(target_labels)
    targets = np.concatenate([m.target_index(labels) for _, m in sets])
    is_validation = np.concatenate([np.full(len(m), name == "validation") for name, m in sets])
    points = np.zeros((len(labels), 3)) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1, 3)
    if len(points) != len(labels):
        raise InputError(f"tool points: {len(points)} given, for the {len(labels)} reflectors {', '.join(labels)}")

    W = world_from_base(nominal)

    def to_world(p: Array) -> Array:
        return p @ W[:3, :3].T + W[:3, 3]

    def predict(poe: PoeModel) -> Array:
        return to_world(lie.act(poe.forward(joints), points[targets]))

    first: dict[tuple[float, ...], int] = {}
    row_conf = np.array([first.setdefault(tuple(q), len(first)) for q in joints.tolist()], dtype=int)
    configurations = np.array(list(first), dtype=float).reshape(len(first), nominal.n_joints)
    conf_sets = tuple(
        "validation" if is_validation[int(np.flatnonzero(row_conf == c)[0])] else "identification"
        for c in range(len(configurations))
    )
    if tracker_from_base is not None:
        positions = lie.act(lie.inverse(np.asarray(tracker_from_base, dtype=float)), positions)
    measured = to_world(positions)
    predicted_nominal = predict(nominal)
    predicted_calibrated = None if calibrated is None else predict(calibrated)

    def auto(predicted: Array | None) -> float:
        if predicted is None or not len(predicted):
            return 1.0
        return nice_factor(float(np.linalg.norm(predicted - measured, axis=1).mean()))

    factor = auto(predicted_nominal) if factor is None else factor
    calibrated_factor = auto(predicted_calibrated) if calibrated_factor is None else calibrated_factor
    for name, value in (("magnification factor", factor), ("calibrated magnification factor", calibrated_factor)):
        if not value > 0:
            raise InputError(f"the {name} must be positive, got {value}")
    simulated = identification.is_simulated and (validation is None or validation.is_simulated)
    if calibrated is not None:
        what = f"nominal vs calibrated, errors magnified x{factor:g} (nominal) and x{calibrated_factor:g} (calibrated)"
    else:
        what = f"nominal model, errors magnified x{factor:g}"
    title = f"pincal: {what}" + (" (SIMULATED data)" if simulated else "")
    return CalibrationScene(
        nominal=nominal,
        calibrated=calibrated,
        world_from_base=W,
        configurations=configurations,
        configuration_sets=conf_sets,
        measured=measured,
        predicted_nominal=predicted_nominal,
        predicted_calibrated=predicted_calibrated,
        validation_rows=is_validation,
        row_configuration=row_conf,
        factor=float(factor),
        calibrated_factor=float(calibrated_factor),
        simulated=simulated,
        title=title,
    )
