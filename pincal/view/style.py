"""The view's look: colours, sizes, the camera, the names of its layers, and small Meshcat helpers.

The two robot colours are those of the plots (:mod:`pincal.view.plots`: orange nominal, teal
calibrated); :data:`PARTS` names the layers of Meshcat's scene tree (toggled in Meshcat's
controls panel, or by :meth:`~pincal.view.visualization.CalibrationView.set_visible`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.kinematics.lie import Array

NOMINAL_COLOUR = 0xD95F02  # orange, as in pincal.view.plots


CALIBRATED_COLOUR = 0x1B9E77  # teal, as in pincal.view.plots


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
    "nominal_features": "pincal/features/nominal",
    "calibrated_features": "pincal/features/calibrated",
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
        feature_radius: radius of a fixed point feature (a target), and the least of a sphere's
            and half a plane's side, as a fraction of the extent.
        vector_radius: radius of the current pose's error vectors, as a fraction of the extent.
        cloud_opacity: opacity of the faint error vectors of all poses.
        triad: axis length of the frame triads, as a fraction of the extent.
    """

    ghost_opacity: float = 0.35
    ghost_inflation: float = 1.03
    point_size: float = 0.006
    marker_radius: float = 0.014
    feature_radius: float = 0.022
    vector_radius: float = 0.003
    cloud_opacity: float = 0.45
    triad: float = 0.08


def use_loaded_mesh(obj: pin.GeometryObject) -> None:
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


def nice_step(x: float) -> float:
    """The value of the 1-2-5 series (..., 0.1, 0.2, 0.5, 1, ...) nearest to ``x > 0`` on a log scale."""
    e = math.floor(math.log10(x))
    return float(min((m * 10.0**k for k in (e - 1, e, e + 1) for m in (1, 2, 5)), key=lambda c: abs(math.log10(c / x))))


def rgb(colour: int) -> Array:
    """A ``0xRRGGBB`` colour as three floats in [0, 1]."""
    return np.array([((colour >> shift) & 0xFF) / 255 for shift in (16, 8, 0)])


def point_cloud(positions: Array, colours: Array, size_m: float) -> Any:
    """A meshcat point cloud of ``(N, 3)`` positions [m] with ``(N, 3)`` RGB colours in [0, 1]."""
    import meshcat.geometry as mg

    return mg.PointCloud(positions.T.astype(np.float32), colours.T.astype(np.float32), size=size_m)


def translation_matrix(p: Array) -> Array:
    """The 4x4 homogeneous matrix of a pure translation by ``p`` [m]."""
    T = np.eye(4)
    T[:3, 3] = p
    return T


def segment_transform(a: Array, b: Array) -> Array:
    """Pose of a meshcat cylinder (its axis along y, centred) that joins ``a`` to ``b``."""
    d = (b - a) / np.linalg.norm(b - a)
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d).matrix()
    T[:3, 3] = 0.5 * (a + b)
    return T


def threejs_point(p: ArrayLike) -> list[float]:
    """A world point (z up) in three.js' scene coordinates (y up): ``(x, z, -y)``."""
    x, y, z = (float(c) for c in np.asarray(p, dtype=float))
    return [x, z, -y]
