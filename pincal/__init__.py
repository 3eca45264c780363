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

from .compensation import Compensation, CompensationSettings, compensate
from .compliance import ComplianceSettings, GravityDeflection
from .error_model import ErrorModel, Poe42, RevoluteErrors, make_error_model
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
from .export import ExportReport, export_urdf
from .identification import CalibrationSettings, IdentificationResult, SearchBox, calibrate
from .measurement_files import DataError, read_measurements, write_measurements
from .measurements import MeasurementSet
from .metrics import ErrorStats, evaluate
from .observability import ObservabilityIndices, observability
from .poe import PoeModel, poe_forward
from .residuals import CalibrationProblem, Weighting
from .robots import known_robots, load_robot, load_urdf, robot_urdf_path
from .sidecar import load_calibrated
from .simulation import TrackerNoise, simulate_campaign

__all__ = [
    "CalibrationProblem",
    "CalibrationSettings",
    "ChainError",
    "Compensation",
    "CompensationSettings",
    "ComplianceSettings",
    "DataError",
    "ErrorModel",
    "ErrorStats",
    "ExportReport",
    "FrameNotFound",
    "GravityDeflection",
    "IdentificationResult",
    "InputError",
    "JointNotFound",
    "MeasurementSet",
    "ObservabilityIndices",
    "PincalError",
    "Poe42",
    "PoeModel",
    "RevoluteErrors",
    "RobotNotFound",
    "SearchBox",
    "ShapeError",
    "TrackerNoise",
    "UnsupportedJoint",
    "Weighting",
    "__version__",
    "calibrate",
    "compensate",
    "evaluate",
    "export_urdf",
    "known_robots",
    "load_calibrated",
    "load_robot",
    "load_urdf",
    "make_error_model",
    "observability",
    "poe_forward",
    "read_measurements",
    "robot_urdf_path",
    "simulate_campaign",
    "write_measurements",
]
