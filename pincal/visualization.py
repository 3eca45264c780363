"""Meshcat view of a calibration: where the nominal model thinks the tool is, where it is, how much better.

What the scene shows (in the world frame of the Pinocchio model, metres; the floor grid at the
model's root, i.e. the robot's mounting):

- the **calibrated robot**, solid (:data:`CALIBRATED_COLOUR`), at one measured configuration;
- the **nominal robot as a ghost** (semi-transparent :data:`NOMINAL_COLOUR`) at the same joint
  values, its kinematic errors (its deviation from the calibrated kinematics) magnified by the
  nominal factor (:func:`pincal.robot_geometry.magnified_model`): it departs from the
  calibrated robot where the nominal model is wrong;
- the **current pose**: its measured point (black sphere) and each model's prediction drawn
  magnified from it, ``m + factor (p - m)``, as a large sphere on a thick error vector
  (nominal :data:`NOMINAL_ERROR_COLOUR` with the nominal factor, calibrated
  :data:`CALIBRATED_ERROR_COLOUR` with its own, larger factor so that its ~0.015 mm errors
  show too); both factors are stated in the legend and the labels;
- **all poses**, faint: the measured points per set (identification, validation) and each
  model's error vectors with the same factors, their tips coloured by the error's size on one
  logarithmic scale shared by both models (the legend shows it);
- triads of the base frame {S} and of the calibrated tool frame.

Each layer is a named node (:data:`PARTS`), toggled in the page's Controls (Scene, meshcat,
pincal) or with :meth:`CalibrationView.set_visible`. The page (:mod:`pincal.view_page`) shows
the pose number and its errors in a caption, labels the current pose's points, and steps
through the poses (slider, buttons, arrow keys, play); the terminal steps them too.

Everything can be checked without a browser: :func:`build_scene` computes what is drawn, and
:meth:`MeshcatServer.scene_objects` lists what the server holds.
"""

from __future__ import annotations

import contextlib
import html
import io
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import lie
from .exceptions import InputError
from .lie import Array
from .measurements import MeasurementSet
from .meshcat_server import MeshcatServer, import_meshcat
from .poe import PoeModel
from .robot_geometry import capsule_geometry, magnified_model, package_dirs_for, visual_geometry
from .view_page import error_colours, gradient_css

__all__ = [
    "CALIBRATED_COLOUR",
    "CALIBRATED_ERROR_COLOUR",
    "NOMINAL_COLOUR",
    "NOMINAL_ERROR_COLOUR",
    "PARTS",
    "CalibrationScene",
    "CalibrationView",
    "ViewStyle",
    "build_scene",
    "nice_factor",
    "open_view",
    "package_dirs_for",
    "visual_geometry",
    "world_from_base",
]

NOMINAL_COLOUR = 0xD95F02  # orange, as in pincal.plots
CALIBRATED_COLOUR = 0x1B9E77  # teal, as in pincal.plots
NOMINAL_ERROR_COLOUR = 0xE7298A  # magenta
CALIBRATED_ERROR_COLOUR = 0x1F78B4  # blue
MEASURED_COLOUR = 0x202020
IDENTIFICATION_POINT_COLOUR = 0x707070
VALIDATION_POINT_COLOUR = 0xA8A8A8
FLOOR_COLOUR = 0xB8B8B8

#: Vertical field of view of meshcat's camera [deg] (three.js PerspectiveCamera in meshcat's viewer).
CAMERA_FOV_DEG = 75.0
#: Direction (world frame) from the centre of the scene to the camera.
CAMERA_DIRECTION = np.array([1.0, 0.75, 0.55])

#: Scene paths of the layers :meth:`CalibrationView.set_visible` toggles.
PARTS = {
    "calibrated": "pincal/robots/calibrated",
    "nominal": "pincal/robots/nominal",
    "pose": "pincal/pose",
    "identification_points": "pincal/points/identification",
    "validation_points": "pincal/points/validation",
    "nominal_errors": "pincal/errors/nominal",
    "calibrated_errors": "pincal/errors/calibrated",
    "frames": "pincal/frames",
    "floor": "pincal/floor",
}


@dataclass(frozen=True)
class ViewStyle:
    """How the scene is drawn; sizes are fractions of the scene's extent (robot and points).

    Attributes:
        ghost_opacity: opacity of the nominal ghost robot (0 transparent, 1 solid).
        ghost_inflation: scale of the ghost's meshes about their own origins, so that where it
            coincides with the calibrated robot (near the base) it wraps it instead of flickering.
        point_size: size of the faint points (all poses), as a fraction of the extent.
        marker_radius: radius of the current pose's spheres, as a fraction of the extent.
        vector_radius: radius of the current pose's error vectors, as a fraction of the extent.
        cloud_opacity: opacity of the faint error vectors of all poses.
        triad: axis length of the frame triads, as a fraction of the extent.
    """

    ghost_opacity: float = 0.35
    ghost_inflation: float = 1.03
    point_size: float = 0.006
    marker_radius: float = 0.014
    vector_radius: float = 0.003
    cloud_opacity: float = 0.45
    triad: float = 0.08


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
    joints = np.vstack([m.joints for _, m in sets])
    positions = np.vstack([m.positions for _, m in sets])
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


# ---------------------------------------------------------------------- view
class CalibrationView:
    """Draws a :class:`CalibrationScene` into a meshcat visualizer and moves the robots.

    Args:
        visualizer: a :class:`meshcat.Visualizer` (e.g. :meth:`MeshcatServer.visualizer`).
        scene: what to draw (:func:`build_scene`).
        urdf: the nominal robot's URDF (its visual geometry is drawn for both robots).
        style: colours aside, how things are drawn.
        package_dirs: where ``package://`` meshes resolve (default: the URDF's ancestors).

    Attributes:
        notice: a one-line notice for the user (e.g. the meshes could not be read and the chain
            is drawn as capsules), or None.
    """

    def __init__(
        self,
        visualizer: Any,
        scene: CalibrationScene,
        urdf: str | Path,
        style: ViewStyle | None = None,
        package_dirs: Sequence[str] | None = None,
    ) -> None:
        import_meshcat()
        from pinocchio.visualize import MeshcatVisualizer

        self.vis = visualizer
        self.scene = scene
        self.style = style or ViewStyle()
        self.robots: dict[str, tuple[PoeModel, Any]] = {}
        self.pose_index: int | None = None
        self.notice: str | None = None
        self._lock = threading.Lock()
        if scene.calibrated is not None:
            models = {"calibrated": scene.calibrated, "nominal": scene.ghost()}
        else:
            models = {"nominal": scene.nominal}
        self.extent, self.centre, self.radius = self._bounds(models)
        for name, poe in models.items():
            model = poe.to_pinocchio() if poe is not scene.nominal else scene.nominal.model
            ghost = name == "nominal" and scene.calibrated is not None
            geometry = self._geometry(urdf, poe, model, package_dirs, ghost)
            robot = MeshcatVisualizer(model, None, geometry)
            robot.initViewer(viewer=visualizer)
            self.robots[name] = (poe, robot)

    def _geometry(
        self, urdf: str | Path, poe: PoeModel, model: pin.Model, package_dirs: Sequence[str] | None, ghost: bool
    ) -> pin.GeometryModel:
        """The URDF's meshes on ``model``, or the capsule chain when they cannot be read (with a notice)."""
        try:
            geometry = visual_geometry(urdf, model, package_dirs)
        except InputError as exc:
            self.notice = (
                f"pincal view: {exc}; drawing the chain as capsules between the joints "
                "(give the meshes' package folders with --package-dir DIR)"
            )
            return capsule_geometry(poe, model, radius_scale=1.15 if ghost else 1.0)
        for obj in geometry.geometryObjects:
            _use_loaded_mesh(obj)
            if ghost:
                obj.meshScale = obj.meshScale * self.style.ghost_inflation
        return geometry

    # ------------------------------------------------------------------ drawing
    def draw(self, pose: int = 0) -> CalibrationView:
        """Draw everything, the robots at measured configuration ``pose`` (0-based)."""
        import meshcat.geometry as mg

        s, style, extent = self.scene, self.style, self.extent
        self.vis["pincal"].delete()
        colours = {"nominal": NOMINAL_COLOUR, "calibrated": CALIBRATED_COLOUR}
        for name, (_, robot) in self.robots.items():
            alpha = style.ghost_opacity if name == "nominal" and s.calibrated is not None else 1.0
            with contextlib.redirect_stdout(io.StringIO()):
                robot.loadViewerModel(rootNodeName=PARTS[name], visual_color=[*_rgb(colours[name]), alpha])

        for name, rows in (("identification", ~s.validation_rows), ("validation", s.validation_rows)):
            if rows.any():
                colour = VALIDATION_POINT_COLOUR if name == "validation" else IDENTIFICATION_POINT_COLOUR
                self.vis[PARTS[f"{name}_points"]].set_object(
                    _points(s.measured[rows], np.tile(_rgb(colour), (int(rows.sum()), 1)), style.point_size * extent)
                )
        low, high = self.error_range_m()
        for name in s.models:
            colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
            part = self.vis[PARTS[f"{name}_errors"]]
            material = mg.LineBasicMaterial(color=colour, transparent=True, opacity=style.cloud_opacity)
            part["vectors"].set_object(mg.LineSegments(mg.PointsGeometry(s.error_segments(name)), material))
            tips = error_colours(s.errors_m(name), low, high)
            part["tips"].set_object(_points(s.magnified(name), tips, style.point_size * extent))
        frames = self.vis[PARTS["frames"]]
        frames["base"].set_object(mg.triad(style.triad * extent))
        frames["base"].set_transform(s.world_from_base)
        frames["tool"].set_object(mg.triad(0.6 * style.triad * extent))
        self._draw_floor()
        self.vis["/Grid"].set_property("visible", False)  # meshcat's own 20 m grid; pincal/floor replaces it
        self.vis["/Axes"].set_property("visible", False)
        self._set_background()
        if s.n_configurations:
            self.show_pose(pose)
        else:
            self.show_configuration(np.zeros(s.nominal.n_joints))
        return self

    def show_configuration(self, theta: ArrayLike) -> None:
        """Put both robots and the tool triad at joint values ``theta`` [rad or m]."""
        theta = np.asarray(theta, dtype=float).reshape(self.scene.nominal.n_joints)
        for poe, robot in self.robots.values():
            robot.display(poe.to_q(poe.effective_joints(theta)))
        tools = self.scene.tool_poses(theta)
        self.vis[PARTS["frames"]]["tool"].set_transform(tools.get("calibrated", tools["nominal"]))

    def show_pose(self, index: int) -> str:
        """Show measured configuration ``index`` (0-based), its points and error vectors; returns its caption."""
        import meshcat.geometry as mg

        s = self.scene
        if not 0 <= index < s.n_configurations:
            raise InputError(
                f"pose {index + 1}: the data hold {s.n_configurations} configurations (1..{s.n_configurations})"
            )
        with self._lock:
            self.pose_index = index
            self.show_configuration(s.configurations[index])
            pose = self.vis[PARTS["pose"]]
            pose.delete()
            r = self.style.marker_radius * self.extent
            for k, row in enumerate(s.rows_of(index)):
                m = s.measured[row]
                pose["measured"][str(k)].set_object(mg.Sphere(r), mg.MeshLambertMaterial(color=MEASURED_COLOUR))
                pose["measured"][str(k)].set_transform(_translation(m))
                for name in s.models:
                    colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
                    tip = s.magnified(name)[row]
                    material = mg.MeshLambertMaterial(color=colour)
                    pose[name][f"point_{k}"].set_object(mg.Sphere(0.85 * r), material)
                    pose[name][f"point_{k}"].set_transform(_translation(tip))
                    length = float(np.linalg.norm(tip - m))
                    if length > 1e-9:
                        cylinder = mg.Cylinder(length, self.style.vector_radius * self.extent)
                        pose[name][f"vector_{k}"].set_object(cylinder, material)
                        pose[name][f"vector_{k}"].set_transform(_segment_transform(m, tip))
        return self.pose_label(index)

    def pose_errors_m(self, index: int) -> dict[str, float]:
        """Largest position error [m] of each model over the rows of configuration ``index``."""
        rows = self.scene.rows_of(index)
        return {name: float(self.scene.errors_m(name)[rows].max()) for name in self.scene.models}

    def pose_label(self, index: int) -> str:
        """``"pose 3 of 160 (identification): position error nominal 0.612 mm, calibrated 0.011 mm"``."""
        s = self.scene
        errors = ", ".join(f"{k} {v * 1e3:.3f} mm" for k, v in self.pose_errors_m(index).items())
        return f"pose {index + 1} of {s.n_configurations} ({s.configuration_sets[index]}): position error {errors}"

    def summary_label(self) -> str:
        """``"all 160 poses: mean position error nominal 0.612 mm, calibrated 0.015 mm"``."""
        s = self.scene
        means = ", ".join(f"{name} {s.errors_m(name).mean() * 1e3:.3f} mm" for name in s.models)
        return f"all {s.n_configurations} poses: mean position error {means}"

    def state(self) -> dict[str, Any]:
        """What the page shows of the current pose: number, caption, labelled points (three.js coordinates)."""
        s = self.scene
        index = self.pose_index if self.pose_index is not None else 0
        labels = []
        if s.n_configurations:
            row = int(s.rows_of(index)[0])
            labels.append({"text": "measured", "colour": f"#{MEASURED_COLOUR:06x}", "at": _three(s.measured[row])})
            for name in s.models:
                colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
                text = f"{name} x{s.factor_of(name):g}"
                labels.append({"text": text, "colour": f"#{colour:06x}", "at": _three(s.magnified(name)[row])})
        return {
            "pose": index,
            "n_poses": s.n_configurations,
            "caption": self.pose_label(index) if s.n_configurations else "",
            "summary": self.summary_label() if s.n_configurations else "",
            "labels": labels,
        }

    def select(self, index: int) -> dict[str, Any]:
        """Show configuration ``index`` (0-based, wrapped around) and return :meth:`state` (the page's stepping)."""
        if self.scene.n_configurations:
            self.show_pose(int(index) % self.scene.n_configurations)
        return self.state()

    def error_range_m(self) -> tuple[float, float]:
        """Ends [m] of the shared logarithmic colour scale of the error tips (both models)."""
        errors = np.concatenate([self.scene.errors_m(name) for name in self.scene.models])
        errors = errors[errors > 0]
        if not len(errors):
            return 1e-6, 1e-3
        low, high = float(np.percentile(errors, 1)), float(errors.max())
        return low, max(high, 1.0001 * low)

    def set_visible(self, part: str, visible: bool) -> None:
        """Show or hide a layer: one of :data:`PARTS` (``"nominal"``, ``"calibrated"``, ...) or ``"all"``."""
        paths = list(PARTS.values()) if part == "all" else [PARTS.get(part, "")]
        if not paths[0]:
            raise InputError(f"unknown part {part!r}; choose one of {', '.join(PARTS)} or 'all'")
        with self._lock:
            for path in paths:
                self.vis[path].set_property("visible", bool(visible))

    def camera(self) -> dict[str, list[float]]:
        r"""Camera position and target in three.js coordinates, framing the robots and the points.

        The camera looks at the centre of everything drawn from the front right, above, from the
        distance :math:`r / \sin(\phi/2)` at which the sphere of radius r holding it all fits
        into meshcat's vertical field of view :math:`\phi` (:data:`CAMERA_FOV_DEG`), whatever
        the robot's size.
        """
        direction = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
        distance = self.radius / math.sin(math.radians(CAMERA_FOV_DEG) / 2)
        return {"position": _three(self.centre + distance * direction), "target": _three(self.centre)}

    # ------------------------------------------------------------------ page
    def legend_html(self) -> str:
        """The legend shown over the viewer: colours, both magnification factors, the data's origin."""
        s = self.scene

        def item(colour: int, text: str, shape: str = "swatch") -> str:
            return f'<div><span class="{shape}" style="background:#{colour:06x}"></span>{html.escape(text)}</div>'

        lines = [f"<div><b>{html.escape(s.title)}</b></div>"]
        if s.simulated:
            lines.append('<div class="simulated">SIMULATED data, not real measurements</div>')
        if s.calibrated is not None:
            lines.append(item(CALIBRATED_COLOUR, "calibrated robot (true scale)"))
            lines.append(item(NOMINAL_COLOUR, f"nominal robot (ghost): its kinematic errors x{s.factor:g}"))
        else:
            lines.append(item(NOMINAL_COLOUR, "nominal robot"))
        lines.append(item(MEASURED_COLOUR, "this pose: measured point", "dot"))
        for name in s.models:
            colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
            lines.append(item(colour, f"{name} model's prediction, its error x{s.factor_of(name):g}", "dot"))
        low, high = self.error_range_m()
        lines.append(
            f"<div>all {s.n_configurations} poses (faint): measured points (validation lighter), error vectors, "
            "tips coloured by error size:</div>"
            f'<div class="scale"><span>{low * 1e3:.3g} mm</span><span class="bar" style="background:'
            f'{gradient_css()}"></span><span>{high * 1e3:.3g} mm</span> (log scale)</div>'
        )
        lines.append("<div>Open Controls, Scene, meshcat, pincal to hide or show each layer</div>")
        return "\n".join(lines)

    # ------------------------------------------------------------------ internals
    def _joint_origins(self, poe: PoeModel, model: pin.Model, configurations: Array | None = None) -> Array:
        """``(K, 3)`` world positions of the chain's joints and tool at each configuration (default zero)."""
        Q = np.zeros((1, poe.n_joints)) if configurations is None else configurations
        data = model.createData()
        tool = model.getFrameId(poe.tool_frame)
        out = []
        for q in np.atleast_2d(poe.to_q(Q)):
            pin.framesForwardKinematics(model, data, q)
            out.extend([data.oMi[j].translation.copy() for j in poe.joint_ids] + [data.oMf[tool].translation.copy()])
        return np.array(out)

    def _bounds(self, models: dict[str, PoeModel]) -> tuple[float, Array, float]:
        """What the camera frames: the robots' joints over all poses, the points and the drawn predictions.

        Returns:
            The extent [m] (largest side of their bounding box), its centre, and the radius [m]
            of the sphere about the centre that holds them all.
        """
        s = self.scene
        Q = s.configurations if s.n_configurations else None
        points = [np.zeros((1, 3)), s.measured, s.world_from_base[None, :3, 3]]
        for name, poe in models.items():
            model = s.nominal.model if poe is s.nominal else poe.to_pinocchio()
            points.append(self._joint_origins(poe, model, Q))
            if name in s.models:
                points.append(s.magnified(name))
        cloud = np.vstack(points)
        low, high = cloud.min(axis=0), cloud.max(axis=0)
        centre = 0.5 * (low + high)
        radius = float(np.linalg.norm(cloud - centre, axis=1).max())
        return float(np.max(high - low)) or 1.0, centre, radius or 1.0

    def _draw_floor(self) -> None:
        """A grid in the plane z = 0 of the world (the robot's mounting), under the robot and the points."""
        import meshcat.geometry as mg

        step = _nice_step(self.extent / 12.0)  # about 12 cells across
        half = math.ceil(0.75 * self.extent / step) * step
        cx, cy = (round(float(c) / step) * step for c in self.centre[:2])
        ticks = np.arange(-half, half + 0.5 * step, step)
        lines = []
        for t in ticks:
            lines += [
                [cx + t, cy - half, 0.0],
                [cx + t, cy + half, 0.0],
                [cx - half, cy + t, 0.0],
                [cx + half, cy + t, 0.0],
            ]
        vertices = np.array(lines, dtype=np.float32).T
        self.vis[PARTS["floor"]].set_object(
            mg.LineSegments(mg.PointsGeometry(vertices), mg.LineBasicMaterial(color=FLOOR_COLOUR))
        )

    def _set_background(self) -> None:
        self.vis["/Background"].set_property("top_color", [0.98, 0.98, 0.98])
        self.vis["/Background"].set_property("bottom_color", [0.86, 0.86, 0.86])


def _use_loaded_mesh(obj: pin.GeometryObject) -> None:
    """Draw a mesh file from the triangles Pinocchio loaded, so that it takes the robot's colour.

    Pinocchio's meshcat loader sends a Collada (``.dae``) file as is, with its own colours, and
    ignores the colour asked for. The triangles it loaded (a coal BVH model, already scaled by
    ``meshScale``) are sent instead, with a unit scale.
    """
    try:
        import coal
    except ImportError:  # pragma: no cover - pinocchio's wheels ship coal
        return
    if obj.meshPath and isinstance(obj.geometry, coal.BVHModelBase):
        obj.meshPath = ""
        obj.meshScale = np.ones(3)


def _nice_step(x: float) -> float:
    """The value of the 1-2-5 series (..., 0.1, 0.2, 0.5, 1, ...) nearest to ``x > 0`` on a log scale."""
    e = math.floor(math.log10(x))
    return float(min((m * 10.0**k for k in (e - 1, e, e + 1) for m in (1, 2, 5)), key=lambda c: abs(math.log10(c / x))))


def _rgb(colour: int) -> Array:
    return np.array([((colour >> shift) & 0xFF) / 255 for shift in (16, 8, 0)])


def _points(positions: Array, colours: Array, size_m: float) -> Any:
    """A meshcat point cloud of ``(N, 3)`` positions [m] with ``(N, 3)`` RGB colours in [0, 1]."""
    import meshcat.geometry as mg

    return mg.PointCloud(positions.T.astype(np.float32), colours.T.astype(np.float32), size=size_m)


def _translation(p: Array) -> Array:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _segment_transform(a: Array, b: Array) -> Array:
    """Pose of a meshcat cylinder (its axis along y, centred) that joins ``a`` to ``b``."""
    d = (b - a) / np.linalg.norm(b - a)
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d).matrix()
    T[:3, 3] = 0.5 * (a + b)
    return T


def _three(p: ArrayLike) -> list[float]:
    """A world point (z up) in three.js' scene coordinates (y up): ``(x, z, -y)``."""
    x, y, z = (float(c) for c in np.asarray(p, dtype=float))
    return [x, z, -y]


def open_view(
    scene: CalibrationScene,
    urdf: str | Path,
    port: int | None = None,
    pose: int = 0,
    style: ViewStyle | None = None,
    package_dirs: Sequence[str] | None = None,
) -> tuple[MeshcatServer, CalibrationView]:
    """Start a localhost server, draw the scene into it, return both (close the server when done).

    Args:
        scene: what to draw (:func:`build_scene`).
        urdf: the nominal robot's URDF.
        port: web port, or None for a free one.
        pose: measured configuration shown first (0-based).
        style: drawing settings.
        package_dirs: where ``package://`` meshes resolve (default: the URDF's ancestors).

    Returns:
        ``(server, view)``; open ``server.url`` in a browser.
    """
    server = MeshcatServer(port).start()
    try:
        view = CalibrationView(server.visualizer(), scene, urdf, style, package_dirs)
        view.draw(pose)
        server.page_title = scene.title
        server.legend_html = view.legend_html()
        server.page_options = {"camera": view.camera(), "n_poses": scene.n_configurations}
        server.controller = view
    except BaseException:
        server.close()
        raise
    return server, view
