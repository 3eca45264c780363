"""Meshcat view of the nominal and the calibrated robot, the measured points and the errors.

What the scene shows (in the world frame of the Pinocchio model, metres):

- the nominal robot (solid, :data:`NOMINAL_COLOUR`) and the calibrated robot (semi-transparent,
  :data:`CALIBRATED_COLOUR`, drawn :attr:`ViewStyle.calibrated_inflation` times larger about
  each link's own origin so that the two coincident surfaces do not flicker), both at one
  configuration: a chosen one, or each measured configuration in turn (the meshcat
  "Animations" control steps through them, one second per configuration);
- the measured points (dark grey; validation rows lighter), and the point each model predicts,
  drawn *magnified*: a model that predicts ``p`` for a measured ``m`` is drawn at
  ``m + factor (p - m)``, joined to ``m`` by its error vector (nominal :data:`NOMINAL_ERROR_COLOUR`,
  calibrated :data:`CALIBRATED_ERROR_COLOUR`). The factor (e.g. x200, so that a 0.5 mm error
  is drawn 100 mm long) is written in the page title and legend;
- triads of the base frame {S} and of each model's tool frame at the shown configuration.

The server (:class:`pincal.meshcat_server.MeshcatServer`) listens on 127.0.0.1 only and
serves the page ``/pincal/``: meshcat's viewer under a title and a legend, working offline.
Everything can be checked without a browser: :func:`build_scene` computes what is drawn, and
:meth:`MeshcatServer.scene_objects` lists what the server holds.
"""

from __future__ import annotations

import contextlib
import html
import io
import math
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

NOMINAL_COLOUR = 0xD95F02  # orange, as in pincal.plots
CALIBRATED_COLOUR = 0x1B9E77  # teal, as in pincal.plots
NOMINAL_ERROR_COLOUR = 0xE7298A  # magenta
CALIBRATED_ERROR_COLOUR = 0x1F78B4  # blue
MEASURED_COLOUR = 0x202020
VALIDATION_COLOUR = 0x808080

#: Scene paths of the parts :meth:`CalibrationView.set_visible` toggles.
PARTS = {
    "nominal": "pincal/nominal",
    "calibrated": "pincal/calibrated",
    "measured": "pincal/measured",
    "nominal_errors": "pincal/nominal_errors",
    "calibrated_errors": "pincal/calibrated_errors",
    "frames": "pincal/frames",
}

#: Key frames per measured configuration in the stepping animation (played at this many per second).
_FRAMES_PER_POSE = 10


@dataclass(frozen=True)
class ViewStyle:
    """How the scene is drawn.

    Attributes:
        calibrated_opacity: opacity of the calibrated robot (0 transparent, 1 solid).
        calibrated_inflation: scale of the calibrated robot's links about their own origins,
            so that the semi-transparent copy wraps the nominal one instead of flickering
            through it (it changes the drawing only, not the kinematics).
        point_size_m: size of the drawn points [m].
        base_triad_m: axis length of the base-frame triad [m].
        tool_triad_m: axis length of the tool-frame triads [m].
    """

    calibrated_opacity: float = 0.3
    calibrated_inflation: float = 1.06
    point_size_m: float = 0.012
    base_triad_m: float = 0.2
    tool_triad_m: float = 0.1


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
        factor: magnification of the drawn errors.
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
    simulated: bool
    title: str = field(default="")

    @property
    def n_configurations(self) -> int:
        """Number of measured configurations the view can step through."""
        return len(self.configurations)

    def magnified(self, which: str) -> Array:
        """``(N, 3)`` drawn prediction of ``"nominal"`` or ``"calibrated"``: ``m + factor (p - m)`` [m]."""
        predicted = self.predicted_nominal if which == "nominal" else self.predicted_calibrated
        if predicted is None:
            raise InputError("the scene has no calibrated model")
        return self.measured + self.factor * (predicted - self.measured)

    def error_segments(self, which: str) -> Array:
        """``(3, 2N)`` end points of the magnified error vectors (drawn prediction, measured point) [m]."""
        start = self.magnified(which)
        pairs = np.stack([start, self.measured], axis=1).reshape(-1, 3)
        return pairs.T.astype(np.float32)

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
        error_m: a typical error [m] (e.g. the nominal model's mean position error).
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
) -> CalibrationScene:
    """Compute what the view draws (no server, no browser).

    Args:
        nominal: the nominal model.
        calibrated: the calibrated model (``result.model``), or None.
        identification: identification rows (in the base frame {S}).
        validation: validation rows, or None.
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m]; default the
            tool origin.
        factor: magnification of the drawn errors; default :func:`nice_factor` of the nominal
            model's mean position error.
        tracker_from_base: ``(4, 4)`` transform :math:`T_{TB}` for rows measured in the
            tracker's frame (``result.tracker``), or None for rows in the base frame.

    Returns:
        The scene.
    """
    sets = [("identification", identification)] + ([("validation", validation)] if validation is not None else [])
    joints = np.vstack([m.joints for _, m in sets])
    positions = np.vstack([m.positions for _, m in sets])
    targets = np.concatenate([np.asarray(m.targets) for _, m in sets])
    is_validation = np.concatenate([np.full(len(m), name == "validation") for name, m in sets])
    n_targets = int(targets.max()) + 1 if len(targets) else 1
    points = np.zeros((n_targets, 3)) if tool_points is None else np.asarray(tool_points, dtype=float).reshape(-1, 3)
    if len(points) < n_targets:
        raise InputError(f"tool points: {len(points)} given, the rows name {n_targets} targets")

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
    if factor is None:
        errors = np.linalg.norm(predicted_nominal - measured, axis=1)
        factor = nice_factor(float(errors.mean()) if len(errors) else 0.0)
    if not factor > 0:
        raise InputError(f"the magnification factor must be positive, got {factor}")
    simulated = identification.is_simulated and (validation is None or validation.is_simulated)
    what = "nominal vs calibrated" if calibrated is not None else "nominal model"
    title = f"pincal: {what}, errors magnified x{factor:g}" + (" (SIMULATED data)" if simulated else "")
    return CalibrationScene(
        nominal=nominal,
        calibrated=calibrated,
        world_from_base=W,
        configurations=configurations,
        configuration_sets=conf_sets,
        measured=measured,
        predicted_nominal=predicted_nominal,
        predicted_calibrated=None if calibrated is None else predict(calibrated),
        validation_rows=is_validation,
        row_configuration=row_conf,
        factor=float(factor),
        simulated=simulated,
        title=title,
    )


def package_dirs_for(urdf: str | Path) -> list[str]:
    """Folders where ``package://`` mesh paths of a URDF may resolve: the file's ancestors."""
    return [str(p) for p in Path(urdf).resolve().parents]


def visual_geometry(urdf: str | Path, model: pin.Model, package_dirs: Sequence[str] | None = None) -> pin.GeometryModel:
    """The URDF's visual geometry attached to ``model``'s joints (so that it follows them).

    ``model`` may be the source model or a calibrated one from :meth:`PoeModel.to_pinocchio`
    (same joints and frames, other placements): each visual keeps its placement relative to
    its link.

    Raises:
        InputError: the URDF or one of its meshes cannot be read (the message names it).
    """
    dirs = list(package_dirs) if package_dirs is not None else package_dirs_for(urdf)
    try:
        return pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL, package_dirs=dirs)
    except (RuntimeError, ValueError) as exc:
        from .robots import error_reason

        raise InputError(f"{urdf}: cannot load the robot's visual geometry ({error_reason(exc)})") from exc


# ---------------------------------------------------------------------- view
class CalibrationView:
    """Draws a :class:`CalibrationScene` into a meshcat visualizer and moves the robots.

    Args:
        visualizer: a :class:`meshcat.Visualizer` (e.g. :meth:`MeshcatServer.visualizer`).
        scene: what to draw (:func:`build_scene`).
        urdf: the nominal robot's URDF (its visual geometry is drawn for both robots).
        style: colours aside, how things are drawn.
        package_dirs: where ``package://`` meshes resolve (default: the URDF's ancestors).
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
        self.robots: dict[str, Any] = {}
        self.pose_index: int | None = None
        models = {"nominal": (scene.nominal, scene.nominal.model)}
        if scene.calibrated is not None:
            models["calibrated"] = (scene.calibrated, scene.calibrated.to_pinocchio())
        for name, (poe, model) in models.items():
            geometry = visual_geometry(urdf, model, package_dirs)
            for obj in geometry.geometryObjects:
                _use_loaded_mesh(obj)
                if name == "calibrated":
                    obj.meshScale = obj.meshScale * self.style.calibrated_inflation
            robot = MeshcatVisualizer(model, None, geometry)
            robot.initViewer(viewer=visualizer)
            self.robots[name] = (poe, robot)

    # ------------------------------------------------------------------ drawing
    def draw(self, pose: int = 0) -> CalibrationView:
        """Draw everything, the robots at measured configuration ``pose`` (0-based)."""
        import meshcat.geometry as mg

        s, style = self.scene, self.style
        self.vis["pincal"].delete()
        colours = {"nominal": NOMINAL_COLOUR, "calibrated": CALIBRATED_COLOUR}
        for name, (_, robot) in self.robots.items():
            rgb = [((colours[name] >> shift) & 0xFF) / 255 for shift in (16, 8, 0)]
            alpha = 1.0 if name == "nominal" else style.calibrated_opacity
            with contextlib.redirect_stdout(io.StringIO()):
                robot.loadViewerModel(rootNodeName=PARTS[name], visual_color=[*rgb, alpha])

        grey = np.where(s.validation_rows[:, None], _rgb(VALIDATION_COLOUR), _rgb(MEASURED_COLOUR))
        self.vis[PARTS["measured"]].set_object(
            mg.PointCloud(s.measured.T.astype(np.float32), grey.T.astype(np.float32), size=style.point_size_m)
        )
        for name, colour in (("nominal", NOMINAL_ERROR_COLOUR), ("calibrated", CALIBRATED_ERROR_COLOUR)):
            if name == "calibrated" and s.calibrated is None:
                continue
            part = self.vis[PARTS[f"{name}_errors"]]
            segments = s.error_segments(name)
            part["vectors"].set_object(mg.LineSegments(mg.PointsGeometry(segments), mg.LineBasicMaterial(color=colour)))
            tips = s.magnified(name).T.astype(np.float32)
            part["predicted"].set_object(
                mg.PointCloud(
                    tips,
                    np.tile(_rgb(colour)[:, None], (1, tips.shape[1])).astype(np.float32),
                    size=0.6 * style.point_size_m,
                )
            )
        frames = self.vis[PARTS["frames"]]
        frames["base"].set_object(mg.triad(style.base_triad_m))
        frames["base"].set_transform(s.world_from_base)
        for name in self.robots:
            frames[f"{name}_tool"].set_object(mg.triad(style.tool_triad_m))
        self.vis["pincal/current"].set_object(
            mg.Sphere(0.8 * style.point_size_m), mg.MeshLambertMaterial(color=0xFFD700)
        )
        self._set_camera()
        self._set_background()
        if s.n_configurations:
            self.show_pose(pose)
            self.set_stepping_animation()
        else:
            self.show_configuration(np.zeros(s.nominal.n_joints))
        return self

    def show_configuration(self, theta: ArrayLike) -> None:
        """Put both robots and their tool triads at joint values ``theta`` [rad or m]."""
        theta = np.asarray(theta, dtype=float).reshape(self.scene.nominal.n_joints)
        for poe, robot in self.robots.values():
            robot.display(poe.to_q(theta))
        for name, T in self.scene.tool_poses(theta).items():
            self.vis[PARTS["frames"]][f"{name}_tool"].set_transform(T)

    def show_pose(self, index: int) -> str:
        """Show measured configuration ``index`` (0-based) and mark its measured point; returns a label."""
        s = self.scene
        if not 0 <= index < s.n_configurations:
            raise InputError(
                f"pose {index + 1}: the data hold {s.n_configurations} configurations (1..{s.n_configurations})"
            )
        self.pose_index = index
        self.show_configuration(s.configurations[index])
        rows = np.flatnonzero(s.row_configuration == index)
        marker = np.eye(4)
        marker[:3, 3] = s.measured[rows[0]]
        self.vis["pincal/current"].set_transform(marker)
        return self.pose_label(index)

    def pose_label(self, index: int) -> str:
        """``"pose 3/160 (identification): nominal 0.612 mm, calibrated 0.011 mm"`` for a configuration."""
        s = self.scene
        rows = np.flatnonzero(s.row_configuration == index)
        err = {"nominal": np.linalg.norm(s.predicted_nominal[rows] - s.measured[rows], axis=1).max()}
        if s.predicted_calibrated is not None:
            err["calibrated"] = np.linalg.norm(s.predicted_calibrated[rows] - s.measured[rows], axis=1).max()
        errors = ", ".join(f"{k} {v * 1e3:.3f} mm" for k, v in err.items())
        return f"pose {index + 1}/{s.n_configurations} ({s.configuration_sets[index]}): position error {errors}"

    def set_visible(self, part: str, visible: bool) -> None:
        """Show or hide a part: one of :data:`PARTS` (``"nominal"``, ``"calibrated"``, ...) or ``"all"``."""
        paths = list(PARTS.values()) + ["pincal/current"] if part == "all" else [PARTS.get(part, "")]
        if not paths[0]:
            raise InputError(f"unknown part {part!r}; choose one of {', '.join(PARTS)} or 'all'")
        for path in paths:
            self.vis[path].set_property("visible", bool(visible))

    def set_stepping_animation(self) -> None:
        """An animation through the measured configurations (meshcat's "Animations" control).

        Each configuration is held for one second; the robots jump to the next in a tenth of
        a second (meshcat interpolates between key frames, so every pose gets two keys).
        """
        from meshcat.animation import Animation

        s = self.scene
        anim = Animation(default_framerate=_FRAMES_PER_POSE)
        datas = {
            name: (robot.model.createData(), robot.visual_model.createData())
            for name, (_, robot) in self.robots.items()
        }
        for k, theta in enumerate(s.configurations):
            transforms = {f"{PARTS['frames']}/{name}_tool": T for name, T in s.tool_poses(theta).items()}
            for name, (poe, robot) in self.robots.items():
                data, gdata = datas[name]
                pin.forwardKinematics(robot.model, data, poe.to_q(theta))
                pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
                for gid, obj in enumerate(robot.visual_model.geometryObjects):
                    # Animations move position and rotation only; the scale set by display() stays.
                    transforms[f"{PARTS[name]}/visuals/{obj.name}"] = gdata.oMg[gid].homogeneous
            marker = np.eye(4)
            marker[:3, 3] = s.measured[np.flatnonzero(s.row_configuration == k)[0]]
            transforms["pincal/current"] = marker
            for frame in (k * _FRAMES_PER_POSE, (k + 1) * _FRAMES_PER_POSE - 1):
                with anim.at_frame(self.vis, frame) as f:
                    for path, T in transforms.items():
                        f[path].set_transform(T)
        self.vis.set_animation(anim, play=False)

    # ------------------------------------------------------------------ page
    def legend_html(self) -> str:
        """The legend shown over the viewer: colours, the magnification factor, the data's origin."""
        s = self.scene

        def item(colour: int, text: str) -> str:
            return f'<div><span class="swatch" style="background:#{colour:06x}"></span>{html.escape(text)}</div>'

        lines = [f"<div><b>{html.escape(s.title)}</b></div>"]
        if s.simulated:
            lines.append('<div class="simulated">SIMULATED data, not real measurements</div>')
        lines.append(item(NOMINAL_COLOUR, "nominal robot"))
        if s.calibrated is not None:
            lines.append(item(CALIBRATED_COLOUR, "calibrated robot (semi-transparent)"))
        lines.append(item(MEASURED_COLOUR, "measured points (validation rows lighter)"))
        lines.append(item(NOMINAL_ERROR_COLOUR, f"nominal model's errors x{s.factor:g}"))
        if s.calibrated is not None:
            lines.append(item(CALIBRATED_ERROR_COLOUR, f"calibrated model's errors x{s.factor:g}"))
        lines.append(
            f"<div>an error vector runs from the model's prediction, drawn x{s.factor:g} as far from the "
            f"measured point as it is, to the measured point; {s.n_configurations} configurations: "
            "Open Controls, Animations to step through them</div>"
        )
        return "\n".join(lines)

    # ------------------------------------------------------------------ internals
    def _set_camera(self) -> None:
        s = self.scene
        points = np.vstack([s.measured, s.world_from_base[None, :3, 3]])
        target = 0.5 * (points.min(axis=0) + points.max(axis=0))
        size = float(np.max(points.max(axis=0) - points.min(axis=0))) or 1.0
        camera = np.eye(4)
        camera[:3, 3] = target
        self.vis["/Cameras/default"].set_transform(camera)
        offset = size * np.array([1.15, 0.8, 0.5])  # world (x, y, z) from the target
        # meshcat's camera node is y-up (three.js): world (x, y, z) is (x, z, -y) there.
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
        )

    def _set_background(self) -> None:
        self.vis["/Background"].set_property("top_color", [0.98, 0.98, 0.98])
        self.vis["/Background"].set_property("bottom_color", [0.82, 0.82, 0.82])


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


def _rgb(colour: int) -> Array:
    return np.array([((colour >> shift) & 0xFF) / 255 for shift in (16, 8, 0)])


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
        package_dirs: where ``package://`` meshes resolve.

    Returns:
        ``(server, view)``; open ``server.url`` in a browser.
    """
    server = MeshcatServer(port).start()
    try:
        view = CalibrationView(server.visualizer(), scene, urdf, style, package_dirs)
        view.draw(pose)
        server.page_title = scene.title
        server.legend_html = view.legend_html()
    except BaseException:
        server.close()
        raise
    return server, view
