"""Meshcat view of a calibration: where the nominal model thinks the tool is, where it is, how much better.

What the scene shows (in the world frame of the Pinocchio model, metres; the floor grid at the
model's root, i.e. the robot's mounting):

- the **calibrated robot**, solid (:data:`CALIBRATED_COLOUR`), at one measured configuration;
- the **nominal robot as a ghost** (semi-transparent :data:`NOMINAL_COLOUR`) at the same joint
  values, its kinematic errors (its deviation from the calibrated kinematics) magnified by the
  nominal factor (:func:`pincal.view.robot_geometry.magnified_model`): it departs from the
  calibrated robot where the nominal model is wrong;
- the **current pose**: its measured point (black sphere) and each model's prediction drawn
  magnified from it, ``m + factor (p - m)``, as a large sphere on a thick error vector
  (nominal :data:`NOMINAL_ERROR_COLOUR` with the nominal factor, calibrated
  :data:`CALIBRATED_ERROR_COLOUR` with its own, larger factor so that its ~0.015 mm errors
  show too); both factors are stated in the legend and the labels;
- **all poses**, faint: the measured points per set (identification, validation) and each
  model's error vectors with the same factors, their tips coloured by the error's size on one
  logarithmic scale shared by both models (the legend shows it);
- the **fixed features** the rows measure, if any (a sensor's targets; a probe's sphere or
  plane), as each model fits them: calibrated solid, nominal as a ghost
  (:mod:`pincal.view.features`). The rows are drawn as their kind draws them
  (:class:`~pincal.identification.kinds.drawing.Drawing`): for a sensor on the hand the "measured
  point" is the target's fitted centre and each prediction is where the model puts the reading,
  so the magnified predictions cluster around their target; the caption and the legend state
  each target's spread (RMS distance of the predicted points to it) under both models;
- triads of the base frame {S} and of the calibrated tool frame.

Each layer is a named node (:data:`PARTS`), toggled in the page's Controls (Scene, meshcat,
pincal) or with :meth:`CalibrationView.set_visible`. The page (:mod:`pincal.view.page`) shows
the pose number and its errors in a caption, labels the current pose's points, and steps
through the poses (slider, buttons, arrow keys, play); the terminal steps them too.

Everything can be checked without a browser: :func:`build_scene` computes what is drawn, and
:meth:`MeshcatServer.scene_objects` lists what the server holds.
"""

from __future__ import annotations

import contextlib
import io
import math
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.view.features import draw_features, spread_lines
from pincal.view.legend import legend_html
from pincal.view.page import error_colours
from pincal.view.robot_geometry import capsule_geometry, package_dirs_for, visual_geometry
from pincal.view.scene import (
    CalibrationScene,
    build_scene,
    nice_factor,
    world_from_base,
)
from pincal.view.server import MeshcatServer, import_meshcat
from pincal.view.style import (
    CALIBRATED_COLOUR,
    CALIBRATED_ERROR_COLOUR,
    CAMERA_DIRECTION,
    CAMERA_FOV_DEG,
    FLOOR_COLOUR,
    IDENTIFICATION_POINT_COLOUR,
    MEASURED_COLOUR,
    NOMINAL_COLOUR,
    NOMINAL_ERROR_COLOUR,
    PARTS,
    VALIDATION_POINT_COLOUR,
    ViewStyle,
    nice_step,
    point_cloud,
    rgb,
    segment_transform,
    threejs_point,
    translation_matrix,
    use_loaded_mesh,
)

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
        # Per-model arrays the page asks for on every step and every poll: computed once.
        self._errors_m = {name: scene.errors_m(name) for name in scene.models}
        self._tips = {name: scene.magnified(name) for name in scene.models}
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
            use_loaded_mesh(obj)
            if ghost:
                obj.meshScale = obj.meshScale * self.style.ghost_inflation
        return geometry

    # ------------------------------------------------------------------ drawing
    def draw(self, pose: int = 1) -> CalibrationView:
        """Draw everything, the robots at measured configuration number ``pose`` (from 1, as the labels)."""
        import meshcat.geometry as mg

        s, style, extent = self.scene, self.style, self.extent
        self.vis["pincal"].delete()
        colours = {"nominal": NOMINAL_COLOUR, "calibrated": CALIBRATED_COLOUR}
        for name, (_, robot) in self.robots.items():
            alpha = style.ghost_opacity if name == "nominal" and s.calibrated is not None else 1.0
            with contextlib.redirect_stdout(io.StringIO()):
                robot.loadViewerModel(rootNodeName=PARTS[name], visual_color=[*rgb(colours[name]), alpha])

        for name, rows in (("identification", ~s.validation_rows), ("validation", s.validation_rows)):
            if rows.any():
                colour = VALIDATION_POINT_COLOUR if name == "validation" else IDENTIFICATION_POINT_COLOUR
                self.vis[PARTS[f"{name}_points"]].set_object(
                    point_cloud(s.measured[rows], np.tile(rgb(colour), (int(rows.sum()), 1)), style.point_size * extent)
                )
        low, high = self.error_range_m()
        for name in s.models:
            colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
            part = self.vis[PARTS[f"{name}_errors"]]
            material = mg.LineBasicMaterial(color=colour, transparent=True, opacity=style.cloud_opacity)
            part["vectors"].set_object(mg.LineSegments(mg.PointsGeometry(s.error_segments(name)), material))
            tips = error_colours(s.errors_m(name), low, high)
            part["tips"].set_object(point_cloud(s.magnified(name), tips, style.point_size * extent))
        for name in s.models:  # the fixed features (targets, spheres, planes) as each model fits them
            ghost = name == "nominal" and s.calibrated is not None
            colour, alpha = (NOMINAL_COLOUR, style.ghost_opacity) if ghost else (colours[name], 1.0)
            marker = style.feature_radius * extent * (style.ghost_inflation if ghost else 1.0)
            draw_features(self.vis[PARTS[f"{name}_features"]], s.drawing(name).features, colour, alpha, marker)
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

    def show_pose(self, number: int) -> str:
        """Show measured configuration ``number`` (from 1, as the labels and ``pincal view --pose``); returns a caption.

        Its measured point and both models' predictions are drawn large with their error vectors;
        :attr:`pose_index` becomes ``number - 1`` (the index into the scene's arrays).
        """
        import meshcat.geometry as mg

        s = self.scene
        if not 1 <= number <= s.n_configurations:
            raise InputError(
                f"pose {number}: the data hold {s.n_configurations} configurations (1..{s.n_configurations})"
            )
        index = number - 1
        with self._lock:
            self.pose_index = index
            self.show_configuration(s.configurations[index])
            pose = self.vis[PARTS["pose"]]
            pose.delete()
            r = self.style.marker_radius * self.extent
            for k, row in enumerate(s.rows_of(index)):
                m = s.measured[row]
                pose["measured"][str(k)].set_object(mg.Sphere(r), mg.MeshLambertMaterial(color=MEASURED_COLOUR))
                pose["measured"][str(k)].set_transform(translation_matrix(m))
                for name in s.models:
                    colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
                    tip, m = self._tips[name][row], s.drawing(name).expected[row]  # from that model's own fit
                    material = mg.MeshLambertMaterial(color=colour)
                    pose[name][f"point_{k}"].set_object(mg.Sphere(0.85 * r), material)
                    pose[name][f"point_{k}"].set_transform(translation_matrix(tip))
                    length = float(np.linalg.norm(tip - m))
                    if length > 1e-9:
                        cylinder = mg.Cylinder(length, self.style.vector_radius * self.extent)
                        pose[name][f"vector_{k}"].set_object(cylinder, material)
                        pose[name][f"vector_{k}"].set_transform(segment_transform(m, tip))
        return self.pose_label(number)

    def pose_errors_m(self, number: int) -> dict[str, float]:
        """Largest position error [m] of each model over the rows of configuration ``number`` (from 1)."""
        rows = self.scene.rows_of(number - 1)
        return {name: float(self._errors_m[name][rows].max()) for name in self.scene.models}

    def pose_label(self, number: int) -> str:
        """``"pose 3 of 160 (identification): position error nominal 0.612 mm, calibrated 0.011 mm"`` (from 1).

        A configuration without a point of its own (a ball-bar pair's second end: its error is
        drawn at the first) says so.
        """
        s = self.scene
        head = f"pose {number} of {s.n_configurations} ({s.configuration_sets[number - 1]})"
        if not len(s.rows_of(number - 1)):
            return f"{head}: the second end of a ball-bar pair (its error is drawn at the first)"
        errors = ", ".join(f"{k} {v * 1e3:.3f} mm" for k, v in self.pose_errors_m(number).items())
        return f"{head}: position error {errors}"

    def summary_label(self) -> str:
        """``"all 160 poses: mean position error nominal 0.612 mm, calibrated 0.015 mm"``, then any spreads."""
        s = self.scene
        means = ", ".join(f"{name} {self._errors_m[name].mean() * 1e3:.3f} mm" for name in s.models)
        return "; ".join([f"all {s.n_configurations} poses: mean position error {means}", *spread_lines(s)])

    def state(self) -> dict[str, Any]:
        """What the page shows of the current pose: number, caption, labelled points (three.js coordinates)."""
        s = self.scene
        index = self.pose_index if self.pose_index is not None else 0
        labels = []
        if len(s.rows_of(index)):
            row = int(s.rows_of(index)[0])
            text, at = s.main.expected_label, threejs_point(s.measured[row])
            labels.append({"text": text, "colour": f"#{MEASURED_COLOUR:06x}", "at": at})
            for name in s.models:
                colour = NOMINAL_ERROR_COLOUR if name == "nominal" else CALIBRATED_ERROR_COLOUR
                text = f"{name} x{s.factor_of(name):g}"
                labels.append({"text": text, "colour": f"#{colour:06x}", "at": threejs_point(self._tips[name][row])})
        return {
            "pose": index,
            "n_poses": s.n_configurations,
            "caption": self.pose_label(index + 1) if s.n_configurations else "",
            "summary": self.summary_label() if s.n_configurations else "",
            "labels": labels,
        }

    def select(self, index: int) -> dict[str, Any]:
        """Show configuration ``index`` (0-based, wrapped around) and return :meth:`state` (the page's stepping)."""
        if self.scene.n_configurations:
            self.show_pose(int(index) % self.scene.n_configurations + 1)
        return self.state()

    def error_range_m(self) -> tuple[float, float]:
        """Ends [m] of the shared logarithmic colour scale of the error tips (both models)."""
        errors = np.concatenate([self._errors_m[name] for name in self.scene.models])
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
        return {"position": threejs_point(self.centre + distance * direction), "target": threejs_point(self.centre)}

    # ------------------------------------------------------------------ page
    def legend_html(self) -> str:
        """The legend shown over the viewer: colours, both magnification factors, the features' spread, the data."""
        return legend_html(self.scene, self.error_range_m())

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
        points += [np.array([f.centre]) for f in s.main.features]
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

        step = nice_step(self.extent / 12.0)  # about 12 cells across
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


def open_view(
    scene: CalibrationScene,
    urdf: str | Path,
    port: int | None = None,
    pose: int = 1,
    style: ViewStyle | None = None,
    package_dirs: Sequence[str] | None = None,
) -> tuple[MeshcatServer, CalibrationView]:
    """Start a localhost server, draw the scene into it, return both (close the server when done).

    Args:
        scene: what to draw (:func:`build_scene`).
        urdf: the nominal robot's URDF.
        port: web port, or None for a free one.
        pose: number of the measured configuration shown first (from 1).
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
