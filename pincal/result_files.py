"""Calibration results on disk: ``report.json`` written whole, and read back into models.

A result folder (written by ``pincal calibrate`` / ``pincal demo``) holds ``report.json`` (the
dict of :meth:`IdentificationResult.report` plus where the robot came from), the calibrated
URDF and plots. :func:`load_calibration` rebuilds the nominal and calibrated models from the
report alone, so that later commands (export, compensate, view) work from the folder.

``write_text_atomic`` and ``write_json_atomic`` moved to :mod:`pincal.files` (writing files
whole or not at all); they stay importable from here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .compliance import GravityDeflection, with_compliance
from .error_model import ErrorModel, make_error_model
from .exceptions import InputError
from .files import write_json_atomic, write_text_atomic
from .identification.result import IdentificationResult
from .lie import Array
from .poe import PoeModel
from .robots import load_robot, load_urdf

__all__ = [
    "REPORT_FILE",
    "LoadedCalibration",
    "load_calibration",
    "report_with_source",
    "save_report",
    "write_json_atomic",
    "write_text_atomic",
]

REPORT_FILE = "report.json"


def report_with_source(
    result: IdentificationResult, robot_name: str | None = None, urdf: str | Path | None = None
) -> dict:
    """``result.report()`` plus the robot's source (a robot name or a URDF path) for :func:`load_calibration`."""
    if (robot_name is None) == (urdf is None):
        raise InputError("give the robot's name or its URDF path (exactly one)")
    report = result.report()
    report["robot"]["name"] = robot_name
    report["robot"]["urdf"] = None if urdf is None else str(Path(urdf).resolve())
    return report


def save_report(
    result: IdentificationResult, path: str | Path, robot_name: str | None = None, urdf: str | Path | None = None
) -> dict:
    """Write ``report.json`` (atomically) and return the dict written."""
    report = report_with_source(result, robot_name, urdf)
    write_json_atomic(report, path)
    return report


@dataclass(frozen=True, eq=False)
class LoadedCalibration:
    """A calibration read back from its report.

    Attributes:
        nominal: the nominal model, rebuilt from the robot source and frames.
        model: the calibrated model (``error_model.poe(parameters)``).
        error_model: the parameterisation named in the report.
        parameters: the identified parameters.
        report: the whole report dict.
        path: the report file.
    """

    nominal: PoeModel
    model: PoeModel
    error_model: ErrorModel
    parameters: Array
    report: dict
    path: Path

    @property
    def urdf(self) -> Path:
        """The nominal URDF the calibration started from (the packaged or example-robot-data file for a name)."""
        from .robots import robot_urdf_path

        value = self.report["robot"].get("urdf")
        return Path(value) if value is not None else robot_urdf_path(self.report["robot"]["name"])


def load_calibration(path: str | Path) -> LoadedCalibration:
    """Rebuild the nominal and calibrated models from a ``report.json`` (or the folder holding it).

    Raises:
        InputError: the file is missing, not JSON, or lacks what the rebuild needs (named).
    """
    path = Path(path)
    if path.is_dir():
        path = path / REPORT_FILE
    if not path.is_file():
        raise InputError(f"{path}: no such report file (expected a result folder with {REPORT_FILE})")
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a JSON report ({exc})") from exc
    try:
        robot = report["robot"]
        name, urdf = robot.get("name"), robot.get("urdf")
        tool, base = robot["tool_frame"], robot["base_frame"]
        em_name = report["error_model"]
        values = np.asarray(report["parameters"]["values"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: report lacks {exc} (written by an older or other program?)") from exc
    if name is None and urdf is None:
        raise InputError(f"{path}: the report names neither a robot nor a URDF")
    model = load_robot(name) if name is not None else load_urdf(urdf)
    nominal = PoeModel.from_pinocchio(model, tool, base)
    em = make_error_model(em_name, nominal)
    if values.shape != (em.n_params,):
        raise InputError(f"{path}: {values.size} parameters, the {em_name} model of this robot has {em.n_params}")
    if list(robot.get("joint_names", nominal.joint_names)) != list(nominal.joint_names):
        raise InputError(f"{path}: the report's joints {robot.get('joint_names')} are not the robot's")
    calibrated = em.poe(values)
    if report.get("compliance"):
        deflection = GravityDeflection.from_dict(report["compliance"], nominal, str(path))
        calibrated = with_compliance(calibrated, deflection)
    return LoadedCalibration(
        nominal=nominal, model=calibrated, error_model=em, parameters=values, report=report, path=path
    )
