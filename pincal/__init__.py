"""pincal: kinematic calibration of serial robots for Pinocchio.

Product-of-exponentials (POE) models from any Pinocchio model, the two-stage identification of
Qiao et al. (2024) (improved grey wolf optimizer, then Levenberg-Marquardt), calibrated URDF
export and a Meshcat view. SI units inside (m, rad); twists in Pinocchio order (linear, angular).

The package follows the data flow, one subpackage per stage, each importing only from the
stages before it (``tests/test_layout.py``): :mod:`pincal.kinematics` (Lie groups, POE model,
robots, error models, compliance), :mod:`pincal.measurements` (sets, CSV files, simulation,
embedded data), :mod:`pincal.identification` (residuals, optimisers, observability, model
choice, plausibility, uncertainty, tracker frame, pose selection), :mod:`pincal.output` (result
folders, URDF export, sidecar, compensation), :mod:`pincal.view` (Meshcat view, plots) and
:mod:`pincal.cli`.
"""

from pincal._version import __version__
from pincal.exceptions import (
    ChainError,
    FrameNotFound,
    InputError,
    JointNotFound,
    PincalError,
    RobotNotFound,
    ShapeError,
    UnsupportedJoint,
)
from pincal.identification import CalibrationSettings, IdentificationResult, SearchBox, calibrate
from pincal.identification.metrics import ErrorStats, evaluate
from pincal.identification.observability import ObservabilityIndices, observability
from pincal.identification.residuals import CalibrationProblem, Weighting
from pincal.kinematics import lie
from pincal.kinematics.compliance import ComplianceSettings, GravityDeflection
from pincal.kinematics.error_model import ErrorModel, Poe42, RevoluteErrors, make_error_model
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.products import poe_forward
from pincal.kinematics.robots import known_robots, load_robot, load_urdf, robot_urdf_path
from pincal.measurements.measurement_files import DataError, read_measurements, write_measurements
from pincal.measurements.sets import MeasurementSet
from pincal.measurements.simulation import TrackerNoise, simulate_campaign
from pincal.output.compensation import Compensation, CompensationSettings, compensate
from pincal.output.export import ExportReport, export_urdf
from pincal.output.sidecar import load_calibrated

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
    "lie",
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
