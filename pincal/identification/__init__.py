"""Identification of the kinematic errors: GWO, IGWO, Levenberg-Marquardt and the two-stage method."""

from .gwo import GreyWolfOptimizer, OptimizerResult, PackSettings
from .igwo import ImprovedGreyWolfOptimizer
from .lm import LmResult, LmSettings, levenberg_marquardt
from .result import IdentificationResult, StageResult
from .two_stage import METHODS, CalibrationSettings, SearchBox, calibrate

__all__ = [
    "METHODS",
    "CalibrationSettings",
    "GreyWolfOptimizer",
    "IdentificationResult",
    "ImprovedGreyWolfOptimizer",
    "LmResult",
    "LmSettings",
    "OptimizerResult",
    "PackSettings",
    "SearchBox",
    "StageResult",
    "calibrate",
    "levenberg_marquardt",
]
