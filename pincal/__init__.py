"""pincal: kinematic calibration of serial robots for Pinocchio.

Product-of-exponentials (POE) models from any Pinocchio model, the two-stage identification of
Qiao et al. (2024) (improved grey wolf optimizer, then Levenberg-Marquardt), calibrated URDF
export and a Meshcat view. SI units inside (m, rad); twists in Pinocchio order (linear, angular).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("pincal")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"

from .exceptions import (
    ChainError,
    FrameNotFound,
    InputError,
    JointNotFound,
    PincalError,
    RobotNotFound,
    ShapeError,
    UnsupportedJoint,
)
from .poe import PoeModel, poe_forward
from .robots import known_robots, load_robot, load_urdf, robot_urdf_path

__all__ = [
    "ChainError",
    "FrameNotFound",
    "InputError",
    "JointNotFound",
    "PincalError",
    "PoeModel",
    "RobotNotFound",
    "ShapeError",
    "UnsupportedJoint",
    "__version__",
    "known_robots",
    "load_robot",
    "load_urdf",
    "poe_forward",
    "robot_urdf_path",
]
