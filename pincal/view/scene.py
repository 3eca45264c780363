"""What the view draws, computed without a server or a browser: :func:`kind_scene` and :class:`CalibrationScene`.

Each model's drawing of the rows (:meth:`MeasurementKind.drawing
<pincal.identification.kinds.base.MeasurementKind.drawing>`: where it predicts each point,
where the measurement says the point is, the fixed features) in the world frame of the view,
the magnified error vectors (one factor per model, :func:`nice_factor`) and the configurations
to step through; :mod:`pincal.view.visualization` draws it in Meshcat. :func:`result_scene` is
the scene of a calibration result, :func:`build_scene` the short form for rows measured in the
base or a tracker's frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.identification.kinds import KINDS, MeasurementKind
from pincal.identification.kinds.drawing import Drawing
from pincal.identification.kinds.model_drawing import model_drawing
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.measurements.sets import MeasurementSet
from pincal.view.robot_geometry import magnified_model


@dataclass(frozen=True, eq=False)
class CalibrationScene:
    """What the view draws, computed without a server; positions in the world frame [m].

    The rows are drawn as their measurement kind draws them
    (:class:`~pincal.identification.kinds.drawing.Drawing`): per point (one per row for most
    kinds) where a model predicts it and where the measurement says it should be (the measured
    point; a fixed target's centre), and the fixed features the rows measure (targets, spheres,
    planes), each model with its own fit of them.

    Attributes:
        nominal: the nominal model.
        calibrated: the calibrated model, or None (a data set viewed against the nominal model).
        world_from_base: ``(4, 4)`` pose of the base frame {S} in the world (the model's root).
        configurations: ``(C, n)`` distinct measured configurations [rad or m], in row order.
        configuration_sets: ``(C,)`` ``"identification"`` or ``"validation"`` per configuration.
        drawings: per model (``"nominal"``, ``"calibrated"``) its drawing of the rows, world frame.
        validation_rows: ``(P,)`` True for the points of validation rows.
        row_configuration: ``(P,)`` index into ``configurations`` of each point's row.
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
    drawings: dict[str, Drawing]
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

    @property
    def main(self) -> Drawing:
        """The drawing whose expected points and features are drawn as the data's: the calibrated model's if any."""
        return self.drawings[self.models[-1]]

    @property
    def measured(self) -> Array:
        """``(P, 3)`` where the measurements say each point is (the measured point; a target's centre) [m]."""
        return self.main.expected

    @property
    def predicted_nominal(self) -> Array:
        """``(P, 3)`` points the nominal model predicts (not magnified) [m]."""
        return self.drawings["nominal"].predicted

    @property
    def predicted_calibrated(self) -> Array | None:
        """``(P, 3)`` points the calibrated model predicts, or None."""
        return None if self.calibrated is None else self.drawings["calibrated"].predicted

    def factor_of(self, which: str) -> float:
        """The magnification of ``"nominal"`` or ``"calibrated"`` errors."""
        return self.factor if which == "nominal" else self.calibrated_factor

    def drawing(self, which: str) -> Drawing:
        """The drawing of ``"nominal"`` or ``"calibrated"``."""
        if which not in self.drawings:
            raise InputError("the scene has no calibrated model")
        return self.drawings[which]

    def predicted(self, which: str) -> Array:
        """``(P, 3)`` points predicted by ``"nominal"`` or ``"calibrated"`` (not magnified) [m]."""
        return self.drawing(which).predicted

    def errors_m(self, which: str) -> Array:
        """``(P,)`` position error of each point under a model, ``|p - m|`` [m]."""
        return self.drawing(which).errors_m()

    def magnified(self, which: str) -> Array:
        """``(P, 3)`` drawn prediction of a model: ``m + factor (p - m)`` with that model's factor and ``m`` [m]."""
        d = self.drawing(which)
        return d.expected + self.factor_of(which) * (d.predicted - d.expected)

    def error_segments(self, which: str) -> Array:
        """``(3, 2P)`` end points of the magnified error vectors (expected point, drawn prediction) [m]."""
        pairs = np.stack([self.drawing(which).expected, self.magnified(which)], axis=1).reshape(-1, 3)
        return pairs.T.astype(np.float32)

    def feature_spread_m(self, which: str) -> Array:
        """``(S,)`` per summary of the main drawing (a feature, the bar's placements): a model's RMS distance [m]."""
        names = self.drawing(which).summaries
        rms = self.drawing(which).summary_rms_m()
        return np.array([rms[names.index(name)] if name in names else np.nan for name in self.main.summaries])

    def rows_of(self, index: int) -> np.ndarray:
        """Point indices measured at configuration ``index``."""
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
    """The scene of rows measured in the base frame or a tracker's (no server, no browser).

    Both models are drawn with the same tool points and tracker frame. For any kind of
    measurement, and each model with its own fit of the kind's quantities, see :func:`kind_scene`
    (``pincal view DIR`` draws a result folder with it).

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
    labels = identification.used_labels if target_labels is None else tuple(target_labels)
    points = np.zeros((len(labels), 3)) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1, 3)
    if len(points) != len(labels):
        raise InputError(f"tool points: {len(points)} given, for the {len(labels)} reflectors {', '.join(labels)}")
    frame = "base" if tracker_from_base is None else "tracker"
    state = {"tool_points": points, "target_labels": labels, "tracker": tracker_from_base}
    kind = KINDS[frame].from_state(identification, state)
    kinds = {"nominal": kind} if calibrated is None else {"nominal": kind, "calibrated": kind}
    return kind_scene(nominal, calibrated, kinds, validation, factor=factor, calibrated_factor=calibrated_factor)


def result_scene(result: Any, factor: float | None = None, calibrated_factor: float | None = None) -> CalibrationScene:
    """The scene of a calibration result (:class:`~pincal.identification.result.IdentificationResult`), any kind.

    The nominal model with the kind's quantities fitted to it (the report's "before"), the
    calibrated one with its own; the identification rows, then the validation rows.
    """
    problem = result.problem
    nominal = result.nominal_parameters if result.nominal_parameters is not None else problem.zero()
    kinds = {
        "nominal": (problem.kind, problem.nuisance(nominal)),
        "calibrated": (problem.kind, problem.nuisance(result.full_parameters)),
    }
    return kind_scene(result.nominal, result.model, kinds, result.validation, factor, calibrated_factor)


def kind_scene(
    nominal: PoeModel,
    calibrated: PoeModel | None,
    kinds: Mapping[str, MeasurementKind | tuple[MeasurementKind, ArrayLike]],
    validation: MeasurementSet | None = None,
    factor: float | None = None,
    calibrated_factor: float | None = None,
) -> CalibrationScene:
    """The scene of any kind of measurement: each model's drawing of the rows (no server, no browser).

    Args:
        nominal: the nominal model.
        calibrated: the calibrated model, or None.
        kinds: per model (``"nominal"``, and ``"calibrated"`` with a calibrated model) the kind
            on the identification rows with that model's fit of its quantities: a kind whose
            zero nuisance vector holds them (:meth:`MeasurementKind.from_state`), or a kind and
            its nuisance parameters.
        validation: validation rows (drawn as a calibration predicts them), or None.
        factor: magnification of the nominal model's errors; default :func:`nice_factor` of
            its mean position error.
        calibrated_factor: the same for the calibrated model.

    Raises:
        InputError: a kind the view cannot draw, a missing model, or a factor that is not positive.
    """
    models = {"nominal": nominal} if calibrated is None else {"nominal": nominal, "calibrated": calibrated}
    W = world_from_base(nominal)
    drawings: dict[str, Drawing] = {}
    for name, poe in models.items():
        if name not in kinds:
            raise InputError(f"kind_scene: no kind for the {name} model")
        given = kinds[name]
        kind, nu = given if isinstance(given, tuple) else (given, np.zeros(given.n_params))
        try:
            drawings[name] = model_drawing(kind, np.asarray(nu, dtype=float), poe, validation).moved(W)
        except NotImplementedError as exc:
            raise InputError(f"the view cannot draw these rows: {exc}") from exc
        identification = kind.measurements
    sets = [identification] + ([validation] if validation is not None else [])
    joints = np.vstack([m.joints for m in sets])
    is_validation = np.concatenate([np.full(len(m), k > 0) for k, m in enumerate(sets)])
    first: dict[tuple[float, ...], int] = {}
    row_conf = np.array([first.setdefault(tuple(q), len(first)) for q in joints.tolist()], dtype=int)
    configurations = np.array(list(first), dtype=float).reshape(len(first), nominal.n_joints)
    conf_sets = tuple(
        "validation" if is_validation[int(np.flatnonzero(row_conf == c)[0])] else "identification"
        for c in range(len(configurations))
    )
    point_rows = drawings["nominal"].rows

    def auto(d: Drawing) -> float:
        return nice_factor(float(d.errors_m().mean())) if d.n_points else 1.0

    factor = auto(drawings["nominal"]) if factor is None else factor
    if calibrated_factor is None:
        calibrated_factor = auto(drawings["calibrated"]) if "calibrated" in drawings else 1.0
    for name, value in (("magnification factor", factor), ("calibrated magnification factor", calibrated_factor)):
        if not value > 0:
            raise InputError(f"the {name} must be positive, got {value}")
    simulated = all(m.is_simulated for m in sets)
    if calibrated is not None:
        what = f"nominal vs calibrated, errors magnified x{factor:g} (nominal) and x{calibrated_factor:g} (calibrated)"
    else:
        what = f"nominal model, errors magnified x{factor:g}"
    return CalibrationScene(
        nominal=nominal,
        calibrated=calibrated,
        world_from_base=W,
        configurations=configurations,
        configuration_sets=conf_sets,
        drawings=drawings,
        validation_rows=is_validation[point_rows],
        row_configuration=row_conf[point_rows],
        factor=float(factor),
        calibrated_factor=float(calibrated_factor),
        simulated=simulated,
        title=f"pincal: {what}" + (" (SIMULATED data)" if simulated else ""),
    )
