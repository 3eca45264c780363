"""Identification of the kinematic errors: GWO, IGWO, Levenberg-Marquardt and the two-stage method."""

from pincal.identification.gwo import GreyWolfOptimizer, OptimizerResult, PackSettings
from pincal.identification.igwo import ImprovedGreyWolfOptimizer
from pincal.identification.lm import LmResult, LmSettings, levenberg_marquardt
from pincal.identification.pipeline import calibrate
from pincal.identification.result import IdentificationResult, StageResult
from pincal.identification.settings import METHODS, CalibrationSettings, SearchBox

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
