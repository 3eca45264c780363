"""The fixed features a kind's rows measure, in the view: targets, spheres and planes, and their spread.

Each model's fit of the features (:attr:`Drawing.features
<pincal.identification.kinds.drawing.Drawing.features>`) is drawn in that model's colour, the
calibrated one solid and the nominal one as a ghost (as the robots): a point as a marker sphere,
a sphere at its radius (at least a marker's), a plane as a thin square of its extent. The
*spread* of a feature is the RMS distance of the predicted points to where they should be (a
target's centre; a sphere's or a plane's surface), per model: the caption and the legend state it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from pincal.identification.kinds.drawing import Feature
from pincal.kinematics.lie import Array
from pincal.view.scene import CalibrationScene

#: Thickness of a drawn plane, as a fraction of the marker size.
PLANE_THICKNESS = 0.2


def feature_transform(feature: Feature) -> Array:
    """``(4, 4)`` pose of the drawn feature: at its centre, a plane's z axis along its normal."""
    T = np.eye(4)
    T[:3, 3] = feature.centre
    if feature.shape == "plane":
        T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), feature.normal).matrix()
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
        if feature.shape == "plane":
            side = 2 * max(feature.extent, marker_m)
            geometry = mg.Box([side, side, PLANE_THICKNESS * marker_m])
        else:
            geometry = mg.Sphere(max(feature.radius, marker_m))
        node[feature.label].set_object(geometry, material)
        node[feature.label].set_transform(feature_transform(feature))


def spread_lines(scene: CalibrationScene) -> list[str]:
    """Per feature: ``"target T1: RMS distance of the predicted points to it, nominal 1.132 mm, calibrated 0.201 mm"``.

    Over every row drawn (identification and validation); no line without features.
    """
    features = scene.main.features
    if not features:
        return []
    spread = {name: scene.feature_spread_m(name) for name in scene.models}
    noun = scene.main.expected_label
    lines = []
    for f, feature in enumerate(features):
        values = ", ".join(
            f"{name} {spread[name][f] * 1e3:.3f} mm" for name in scene.models if np.isfinite(spread[name][f])
        )
        lines.append(f"{noun} {feature.label}: RMS distance of the predicted points to it, {values}")
    return lines
