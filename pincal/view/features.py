"""The fixed features a kind's rows measure, in the view: targets, spheres and planes, and their spread.

Each model's fit of the features (:attr:`Drawing.features
<pincal.identification.kinds.drawing.Drawing.features>`) is drawn in that model's colour, the
calibrated one solid and the nominal one as a ghost (as the robots): a point as a marker sphere,
a sphere at its radius (at least a marker's), a plane as a thin square of its extent, a ball
bar's placement as a thin rod between two small balls. The *spread* of a feature is the RMS
distance of the predicted points to where they should be (a target's centre; a sphere's or a
plane's surface; the bar's far end), per model and per summary (a feature alone, or every
placement of the ball bar together: :attr:`Drawing.summaries
<pincal.identification.kinds.drawing.Drawing.summaries>`): the caption and the legend state it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from pincal.identification.kinds.drawing import Feature
from pincal.kinematics.lie import Array
from pincal.view.scene import CalibrationScene

#: Thickness of a drawn plane, and radius of a drawn bar's rod, as fractions of the marker size.
PLANE_THICKNESS = 0.2
BAR_RADIUS = 0.08
#: Radius of a drawn bar's balls, as a fraction of the marker size.
BAR_BALL = 0.3


def feature_transform(feature: Feature) -> Array:
    """``(4, 4)`` pose of a drawn feature: at its centre, a plane's z axis along its normal, a bar's y axis along it."""
    T = np.eye(4)
    T[:3, 3] = feature.centre
    if feature.shape in ("plane", "bar"):
        axis = np.array([0.0, 0.0, 1.0] if feature.shape == "plane" else [0.0, 1.0, 0.0])  # meshcat's cylinder: y
        T[:3, :3] = pin.Quaternion.FromTwoVectors(axis, feature.normal).matrix()
    return T


def draw_features(node: Any, features: tuple[Feature, ...], colour: int, opacity: float, marker_m: float) -> None:
    """Draw features into a meshcat node, one child per label, in one colour and opacity.

    Args:
        node: the meshcat node (e.g. ``vis["pincal/features/calibrated"]``).
        features: what to draw (world frame).
        colour: RGB as an integer (``0x1b9e77``).
        opacity: 1 solid, less for a ghost.
        marker_m: the radius a point is drawn with, and the least a sphere is drawn with [m].
    """
    import meshcat.geometry as mg

    material = mg.MeshLambertMaterial(color=colour, transparent=opacity < 1, opacity=opacity)
    for feature in features:
        part = node[feature.label]
        if feature.shape == "bar":
            part["rod"].set_object(mg.Cylinder(2 * feature.extent, BAR_RADIUS * marker_m), material)
            for end, sign in (("a", 1.0), ("b", -1.0)):
                part[end].set_object(mg.Sphere(BAR_BALL * marker_m), material)
                part[end].set_transform(_shift(0.0, sign * feature.extent, 0.0))
        elif feature.shape == "plane":
            side = 2 * max(feature.extent, marker_m)
            part.set_object(mg.Box([side, side, PLANE_THICKNESS * marker_m]), material)
        else:
            part.set_object(mg.Sphere(max(feature.radius, marker_m)), material)
        part.set_transform(feature_transform(feature))


def _shift(x: float, y: float, z: float) -> Array:
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def spread_lines(scene: CalibrationScene) -> list[str]:
    """Per summary: ``"target T1: RMS distance of the predicted points to it, nominal 1.132 mm, calibrated 0.201 mm"``.

    Over every row drawn (identification and validation); the ball bar's placements in one line
    (``"ball bar (12 placements): ..."``); no line without features.
    """
    main = scene.main
    if not main.features:
        return []
    spread = {name: scene.feature_spread_m(name) for name in scene.models}
    counts = np.bincount(
        [main.summaries.index(f.group) for f in main.features if f.group], minlength=len(main.summaries)
    )
    lines = []
    for k, summary in enumerate(main.summaries):
        values = ", ".join(
            f"{name} {spread[name][k] * 1e3:.3f} mm" for name in scene.models if np.isfinite(spread[name][k])
        )
        shown = f"{summary} ({counts[k]} placements)" if counts[k] else summary
        lines.append(f"{shown}: RMS distance of the predicted points to it, {values}")
    return lines
