"""Calibration results on disk: ``report.json`` written whole, and read back into models.

A result folder (written by ``pincal calibrate`` / ``pincal demo``) holds ``report.json`` (the
dict of :meth:`IdentificationResult.report` plus where the robot came from), the calibrated
URDF and plots. :func:`load_calibration` rebuilds the nominal and calibrated models from the
report alone, so that later commands (export, compensate, view) work from the folder.

``write_text_atomic`` and ``write_json_atomic`` moved to :mod:`pincal.files` (writing files
whole or not at all); they stay importable from here.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pincal.exceptions import InputError
from pincal.files import read_json_file, write_json_atomic, write_text_atomic
from pincal.identification.prior import ANGLE_RANGE_RAD, LENGTH_RANGE_M
from pincal.identification.result import IdentificationResult
from pincal.kinematics.compliance import GravityDeflection, with_compliance
from pincal.kinematics.error_model import ERROR_MODELS, ErrorModel, make_error_model
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.kinematics.robots import load_robot, load_urdf
from pincal.output.folders import recover_interrupted_swap

__all__ = [
    "NOMINAL_URDF",
    "REPORT_FILE",
    "LoadedCalibration",
    "load_calibration",
    "copy_nominal_urdf",
    "demo_result_problem",
    "file_sha256",
    "report_with_source",
    "save_report",
    "write_json_atomic",
    "write_text_atomic",
]

REPORT_FILE = "report.json"
CALIBRATED_URDF = "calibrated.urdf"
IDENTIFICATION_CSV = "identification.csv"
VALIDATION_CSV = "validation.csv"
#: What the source of the demo's rows says (the embedded campaign's header, :mod:`pincal.measurements.datasets`).
DEMO_SOURCE = "pincal's embedded default TX60 campaign"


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
        nominal_urdf: the URDF the nominal model was built from: the result folder's copy
            (:data:`NOMINAL_URDF`) when it has one, else the original; None for a robot name.
        notes: what the user should know (e.g. the original URDF changed since the calibration).
        urdf_model: the URDF-exact model the calibration exports when its own is not one
            (``report.json`` ``urdf``; :class:`~pincal.identification.result.UrdfModel`), or None.
    """

    nominal: PoeModel
    model: PoeModel
    error_model: ErrorModel
    parameters: Array
    report: dict
    path: Path
    nominal_urdf: Path | None = None
    notes: tuple[str, ...] = ()
    urdf_model: PoeModel | None = None

    @property
    def urdf(self) -> Path:
        """The nominal URDF to export from and draw meshes with.

        The original file while it is unchanged (its relative mesh paths resolve there), else
        the result folder's copy; the copy (its expansion) for a xacro file; the packaged or
        example-robot-data file for a robot name.
        """
        from pincal.kinematics.robots import robot_urdf_path

        value = self.report["robot"].get("urdf")
        if value is None:
            return robot_urdf_path(self.report["robot"]["name"])
        if self.report["robot"].get("xacro") is not None and self.nominal_urdf is not None:
            return self.nominal_urdf  # a xacro file's expansion
        original = Path(value)
        return self.nominal_urdf if self.nominal_urdf is not None and not _same_bytes(original, self) else original


def load_calibration(path: str | Path) -> LoadedCalibration:
    """Rebuild the nominal and calibrated models from a ``report.json`` (or the folder holding it).

    A previous result that a killed run had moved aside is put back first
    (:func:`pincal.output.folders.recover_interrupted_swap`).

    Raises:
        InputError: the file is missing, not JSON, or lacks what the rebuild needs (named).
    """
    path = Path(path)
    recover_interrupted_swap(path.parent if path.name == REPORT_FILE else path)  # a killed run's swap
    if path.is_dir():
        path = path / REPORT_FILE
    if not path.is_file():
        raise InputError(f"{path}: no such report file (expected a result folder with {REPORT_FILE})")
    report = read_json_file(path, "report")
    robot = _field(report, "robot", dict, path)
    name, urdf = (
        _field(robot, "name", (str, type(None)), path, "robot."),
        _field(robot, "urdf", (str, type(None)), path, "robot."),
    )
    tool = _field(robot, "tool_frame", str, path, "robot.")
    base = _field(robot, "base_frame", (str, type(None)), path, "robot.")
    em_name = _field(report, "error_model", str, path)
    if em_name not in ERROR_MODELS:
        raise InputError(f"{path}: error_model {em_name!r} is not one of {', '.join(sorted(ERROR_MODELS))}")
    values = finite_array(
        _field(_field(report, "parameters", dict, path), "values", list, path, "parameters."), path, "parameters.values"
    )
    if values.ndim != 1:
        raise InputError(f"{path}: parameters.values must be a list of numbers, got shape {values.shape}")
    for key, shape in (("target_points_m", (-1, 3)), ("tracker_from_base", (4, 4))):
        if report.get(key) is not None:
            array = finite_array(report[key], path, key)
            if array.ndim != 2 or array.shape[1] != shape[1] or (shape[0] > 0 and array.shape[0] != shape[0]):
                raise InputError(f"{path}: {key} must have shape {shape} (-1: any), got {array.shape}")
    if name is None and urdf is None:
        raise InputError(f"{path}: the report names neither a robot nor a URDF")
    nominal_urdf: Path | None = None
    notes: tuple[str, ...] = ()
    if name is not None:
        model = load_robot(name)
    else:
        nominal_urdf, notes = _nominal_urdf(path, robot, Path(str(urdf)))
        model = load_urdf(nominal_urdf)
    nominal = PoeModel.from_pinocchio(model, tool, base)
    em = make_error_model(em_name, nominal)
    if values.shape != (em.n_params,):
        raise InputError(f"{path}: {values.size} parameters, the {em_name} model of this robot has {em.n_params}")
    bound = np.where(np.array(em.param_units) == "rad", ANGLE_RANGE_RAD[1], LENGTH_RANGE_M[1])
    far = np.flatnonzero(~(np.abs(values) <= bound))
    if far.size:  # no calibration gives these: the calibrated model's numbers would overflow
        k = int(far[0])
        raise InputError(
            f"{path}: parameters.values[{k}] = {values[k]:g} ({em.param_names[k]}): beyond the "
            f"{bound[k]:g} {em.param_units[k]} any calibration gives"
        )
    if robot.get("joint_names", list(nominal.joint_names)) != list(nominal.joint_names):
        raise InputError(f"{path}: the report's joints {robot.get('joint_names')} are not the robot's")
    calibrated = em.poe(values)
    if report.get("compliance"):
        deflection = GravityDeflection.from_dict(report["compliance"], nominal, str(path))
        calibrated = with_compliance(calibrated, deflection)
    urdf_model = None if report.get("urdf") is None else _urdf_model(report["urdf"], nominal, path)
    return LoadedCalibration(
        nominal=nominal,
        model=calibrated,
        error_model=em,
        parameters=values,
        report=report,
        path=path,
        nominal_urdf=nominal_urdf,
        notes=notes,
        urdf_model=urdf_model,
    )


def _urdf_model(entry: Any, nominal: PoeModel, path: Path) -> PoeModel:
    """The URDF-exact model of a report's ``urdf`` entry (a revolute fit, or the nominal model)."""
    if not isinstance(entry, dict):
        raise InputError(f"{path}: urdf must be an object, got {type(entry).__name__}")
    em_name = _field(entry, "error_model", str, path, "urdf.")
    if em_name not in ERROR_MODELS:
        raise InputError(f"{path}: urdf.error_model {em_name!r} is not one of {', '.join(sorted(ERROR_MODELS))}")
    values = finite_array(
        _field(_field(entry, "parameters", dict, path, "urdf."), "values", list, path, "urdf.parameters."),
        path,
        "urdf.parameters.values",
    )
    em = make_error_model(em_name, nominal)
    if values.shape != (em.n_params,):
        raise InputError(f"{path}: urdf.parameters: {values.size} values, the {em_name} model has {em.n_params}")
    bound = np.where(np.array(em.param_units) == "rad", ANGLE_RANGE_RAD[1], LENGTH_RANGE_M[1])
    if not np.all(np.abs(values) <= bound):
        raise InputError(f"{path}: urdf.parameters.values beyond what any calibration gives")
    return em.poe(values)


def _same_bytes(original: Path, loaded: LoadedCalibration) -> bool:
    """Whether ``original`` still holds the bytes the calibration was made from."""
    digest = loaded.report["robot"].get("urdf_sha256")
    return digest is None or (original.is_file() and file_sha256(original) == digest)


def _nominal_urdf(path: Path, robot: dict, original: Path) -> tuple[Path, tuple[str, ...]]:
    """The URDF to rebuild the nominal model from: the folder's copy, checked by its hash; and notes."""
    copy_name = robot.get("urdf_copy")
    if copy_name is None:  # a folder written before copies were made
        return original, ()
    digest = _field(robot, "urdf_sha256", str, path, "robot.")
    if not isinstance(copy_name, str) or Path(copy_name).name != copy_name:
        raise InputError(f"{path}: robot.urdf_copy must be a file name in the result folder, got {copy_name!r}")
    copy = path.parent / copy_name
    if not copy.is_file():
        raise InputError(f"{path}: the result folder lacks {copy_name}, its copy of the nominal URDF")
    if file_sha256(copy) != digest:
        raise InputError(f"{copy}: changed since the calibration (SHA-256 differs from report.json's); restore it")
    xacro = robot.get("xacro")
    if isinstance(xacro, dict):  # the copy is the xacro file's expansion: the URDF calibrated
        if original.is_file() and file_sha256(original) != xacro.get("sha256"):
            return copy, (f"warning: {original} changed since the calibration; using its expansion {copy}",)
        return copy, ()
    if not original.is_file():
        return copy, (f"note: {original} is gone; using the result folder's copy {copy}",)
    if file_sha256(original) != digest:
        return copy, (f"warning: {original} changed since the calibration; using the result folder's copy {copy}",)
    return copy, ()


#: The result folder's copy of the nominal URDF (written when the robot came from a URDF file).
NOMINAL_URDF = "nominal.urdf"


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes, in hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def copy_nominal_urdf(urdf: str | Path, folder: Path, xacro_args: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Copy the nominal URDF into a result folder (bytes as given, mesh paths unchanged).

    A xacro file is expanded (:func:`pincal.kinematics.xacro_files.expand_xacro`, with
    ``xacro_args``) and its expansion is the copy, so later commands need neither xacro nor
    the packages it includes.

    Returns:
        The report's ``robot`` entries: ``urdf_copy`` (:data:`NOMINAL_URDF`) and ``urdf_sha256``
        (of the copy), and for a xacro file ``xacro`` (its own SHA-256 and the arguments).
    """
    from pincal.kinematics.xacro_files import description_text, is_xacro, xacro_record

    if is_xacro(urdf):
        data = description_text(urdf, xacro_args).encode("utf-8")
    else:
        data = Path(urdf).read_bytes()
    (folder / NOMINAL_URDF).write_bytes(data)
    entries: dict[str, Any] = {"urdf_copy": NOMINAL_URDF, "urdf_sha256": hashlib.sha256(data).hexdigest()}
    if is_xacro(urdf):
        entries["xacro"] = xacro_record(urdf, xacro_args)
    return entries


def _field(data: Any, key: str, kind: type | tuple[type, ...], path: Path, prefix: str = "") -> Any:
    """``data[key]``, checked to be of ``kind``; a missing key or another type is an ``InputError``."""
    if not isinstance(data, dict) or key not in data:
        raise InputError(f"{path}: the report lacks {prefix}{key} (written by an older or other program?)")
    value = data[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise InputError(f"{path}: {prefix}{key} must be {names}, got {type(value).__name__}")
    return value


def finite_array(value: Any, path: Path | str, what: str) -> Array:
    """``value`` as a float array of finite numbers; anything else is an ``InputError`` naming ``what``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{path}: {what} must be numbers ({type(exc).__name__}: {exc})") from exc
    if not np.all(np.isfinite(array)):
        raise InputError(f"{path}: {what} holds a value that is not a finite number")
    return array


def demo_result_problem(folder: Path) -> str:
    """Why ``folder`` is not an untouched result of ``pincal demo``, which a new run may replace; "" if it is one.

    It is one when it is empty, or when its ``report.json`` is that of the embedded TX60 campaign
    and the folder holds only the files the report names, none changed after the report was
    written: then replacing it loses nothing (the demo writes it again, the same). Anything
    else the user made there (another calibration, a file of their own, an edited URDF) stays.
    """
    entries = sorted(folder.iterdir())
    if not entries:
        return ""
    try:
        report = read_json_file(folder / REPORT_FILE, "report")
    except InputError:
        return f"no readable {REPORT_FILE}"
    robot = report.get("robot") if isinstance(report, dict) else None
    data = report.get("data") if isinstance(report, dict) else None
    source = data.get("identification_source") if isinstance(data, dict) else None
    if not (isinstance(robot, dict) and robot.get("name") == "tx60" and robot.get("urdf") is None) or not (
        isinstance(source, str) and DEMO_SOURCE in source
    ):
        return "its report is not that of the embedded TX60 campaign"
    files = report.get("files")
    names = {REPORT_FILE}
    for value in files.values() if isinstance(files, dict) else ():
        names.update(v for v in (value if isinstance(value, list) else [value]) if isinstance(v, str))
    others = [e.name for e in entries if e.name not in names or not e.is_file() or e.is_symlink()]
    if others:
        return f"it holds {', '.join(others[:3])}{', ...' if len(others) > 3 else ''}, which pincal did not write"
    written = (folder / REPORT_FILE).stat().st_mtime_ns
    changed = [e.name for e in entries if e.stat().st_mtime_ns > written]
    if changed:
        return f"{', '.join(changed[:3])} changed after the run"
    return ""
