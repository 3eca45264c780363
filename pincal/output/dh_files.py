"""DH tables on disk: CSV or YAML, written whole or not at all, and read back.

Both hold the convention and its formula, one row per joint (``a``, ``alpha``, ``d``,
``theta_offset``, ``beta``; metres and radians), and the base and tool transforms as ``x y z``
[m] and URDF ``roll pitch yaw`` [rad] (:math:`R = R_z(y) R_y(p) R_x(r)`). The format is chosen by
the file's suffix (``.csv``; ``.yaml`` or ``.yml``) unless given. Formats:
docs/reference/csv-formats.md (DH tables). :func:`write_dh_table` reads the file back and checks
that it rebuilds the table's forward kinematics within 1e-9 before renaming it into place.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError
from pincal.files import write_files_atomically
from pincal.output.dh import CONVENTIONS, FORMULAS, DhRow, DhTable, dh_table
from pincal.output.models import ExportError, check_outputs
from pincal.output.ros_kinematics import ORIGIN_FIELDS, yaml_number
from pincal.output.sidecar import ROUND_TRIP_TOL
from pincal.output.urdf_text import rpy_from_matrix

#: File formats and the suffixes that choose them.
DH_FORMATS = {".csv": "csv", ".yaml": "yaml", ".yml": "yaml"}
#: The CSV header: ``row`` is ``base``, the joint's number (1..n) or ``tool``; ``convention`` is
#: ``dh`` or ``mdh`` on every row.
CSV_COLUMNS = (
    "row",
    "convention",
    "joint",
    "a[m]",
    "alpha[rad]",
    "d[m]",
    "theta_offset[rad]",
    "beta[rad]",
    "x[m]",
    "y[m]",
    "z[m]",
    "roll[rad]",
    "pitch[rad]",
    "yaw[rad]",
)
_ROW_FIELDS = ("a", "alpha", "d", "theta_offset", "beta")


def dh_format(path: str | os.PathLike[str], given: str | None = None) -> str:
    """``"csv"`` or ``"yaml"``: ``given``, else from the suffix of ``path``.

    Raises:
        InputError: neither names a format.
    """
    if given is not None:
        if given not in ("csv", "yaml"):
            raise InputError(f"DH table format {given!r}: expected csv or yaml")
        return given
    suffix = Path(path).suffix.lower()
    if suffix not in DH_FORMATS:
        raise InputError(f"{path}: a DH table is written as .csv, .yaml or .yml (or say which with --table-format)")
    return DH_FORMATS[suffix]


def write_dh_table(
    result: Any,
    path: str | os.PathLike[str],
    convention: str = "dh",
    *,
    file_format: str | None = None,
    overwrite: bool = False,
    n_samples: int = 1000,
    seed: int = 0,
    source: str = "",
) -> DhTable:
    """Write the DH table of a calibrated chain (:func:`pincal.output.dh.dh_table`) as CSV or YAML.

    Args:
        result: an ``IdentificationResult``, a ``LoadedCalibration`` or a calibrated ``PoeModel``.
        path: the file to write.
        convention: ``"dh"`` (standard) or ``"mdh"`` (modified, Hayati's beta).
        file_format: ``"csv"`` or ``"yaml"``; default from the suffix.
        overwrite: replace an existing file.
        n_samples: random configurations for the residual.
        seed: their seed.
        source: where the calibration came from, for the header comment.

    Returns:
        The :class:`DhTable` written.
    """
    path = Path(path)
    kind = dh_format(path, file_format)
    check_outputs([path], [], overwrite)
    table = dh_table(result, convention, n_samples, seed)
    text = (_csv_text if kind == "csv" else _yaml_text)(table, _comments(table, source))

    def check(staged: dict[Path, Path]) -> None:
        back = read_dh_table(staged[path], kind)
        Q = np.random.default_rng(seed).uniform(-math.pi, math.pi, (50, len(table.rows)))
        gap = np.abs(back.forward(Q) - table.forward(Q)).max()
        if not gap <= ROUND_TRIP_TOL:
            raise ExportError(f"{path}: the written table misses its model by {gap:.3g}; please report")

    write_files_atomically({path: text.encode("utf-8")}, check)
    return table


def read_dh_table(path: str | os.PathLike[str], file_format: str | None = None) -> DhTable:
    """A DH table written by :func:`write_dh_table` (no residuals: those are the writer's).

    Raises:
        InputError: the file is not such a table (the message names the row or entry).
    """
    path = Path(path)
    kind = dh_format(path, file_format)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read it ({exc})") from exc
    return _read_csv(path, text) if kind == "csv" else _read_yaml(path, text)


# ---------------------------------------------------------------------- writing
def _pose_values(M: pin.SE3) -> list[float]:
    return [*M.translation, *rpy_from_matrix(M.rotation)]


def _comments(table: DhTable, source: str) -> list[str]:
    from pincal._version import __version__

    name = "standard DH" if table.convention == "dh" else "modified DH (Craig) with Hayati's beta"
    lines = [
        f"{name} table written by pincal {__version__}" + (f" from {source}" if source else ""),
        f"convention {table.convention}: {FORMULAS[table.convention]}",
        "lengths in m, angles in rad; base and tool: x y z, roll pitch yaw (URDF rpy, R = Rz(yaw) Ry(pitch) Rx(roll))",
    ]
    lines += table.summary().splitlines()[1:]
    return lines


def _csv_text(table: DhTable, comments: list[str]) -> str:
    out = io.StringIO()
    for line in comments:
        out.write(f"# {line}\n")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    blank_row, blank_pose = [""] * len(_ROW_FIELDS), [""] * len(ORIGIN_FIELDS)
    c = table.convention
    writer.writerow(["base", c, "", *blank_row, *map(yaml_number, _pose_values(table.base))])
    for k, row in enumerate(table.rows, start=1):
        writer.writerow([k, c, row.joint, *(yaml_number(getattr(row, f)) for f in _ROW_FIELDS), *blank_pose])
    writer.writerow(["tool", c, "", *blank_row, *map(yaml_number, _pose_values(table.tool))])
    return out.getvalue()


def _yaml_pose(M: pin.SE3) -> str:
    return "{" + ", ".join(f"{k}: {yaml_number(v)}" for k, v in zip(ORIGIN_FIELDS, _pose_values(M), strict=True)) + "}"


def _yaml_text(table: DhTable, comments: list[str]) -> str:
    lines = [f"# {line}" for line in comments]
    lines += [
        f"convention: {table.convention}",
        f'formula: "{FORMULAS[table.convention]}"',
        "units: {length: m, angle: rad}",
        f"base: {_yaml_pose(table.base)}",
        "joints:",
    ]
    for row in table.rows:
        values = ", ".join(f"{f}: {yaml_number(getattr(row, f))}" for f in _ROW_FIELDS)
        lines.append(f'  - {{name: "{row.joint}", {values}}}')
    lines.append(f"tool: {_yaml_pose(table.tool)}")
    if table.residual is not None:
        lines.append(
            "residual_vs_calibrated: {" + ", ".join(f"{k}: {v}" for k, v in table.residual.to_dict().items()) + "}"
        )
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- reading
def _pose(values: list[float]) -> pin.SE3:
    x, y, z, roll, pitch, yaw = values
    return pin.SE3(pin.rpy.rpyToMatrix(roll, pitch, yaw), np.array([x, y, z]))


def _number(text: Any, where: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: {text!r} is not a finite number")
    return value


def _read_csv(path: Path, text: str) -> DhTable:
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    reader = list(csv.reader(lines))
    if not reader or tuple(c.strip() for c in reader[0]) != CSV_COLUMNS:
        raise InputError(f"{path}: expected the header {','.join(CSV_COLUMNS)}")
    base = tool = None
    rows = []
    conventions = {cells[1].strip() for cells in reader[1:] if len(cells) > 1}
    if len(conventions) != 1 or not conventions <= set(CONVENTIONS):
        raise InputError(f"{path}: the convention column must be one of {', '.join(CONVENTIONS)} on every row")
    for cells in reader[1:]:
        if len(cells) != len(CSV_COLUMNS):
            raise InputError(f"{path}: row {cells[:1]}: expected {len(CSV_COLUMNS)} cells, got {len(cells)}")
        label, where = cells[0].strip(), f"{path}: row {cells[0].strip()!r}"
        if label in ("base", "tool"):
            pose = _pose([_number(c, where) for c in cells[8:]])
            base, tool = (pose, tool) if label == "base" else (base, pose)
        else:
            rows.append(DhRow(cells[2].strip(), *(_number(c, where) for c in cells[3:8])))
    if base is None or tool is None or not rows:
        raise InputError(f"{path}: a DH table needs a base row, joint rows and a tool row")
    return DhTable(conventions.pop(), tuple(rows), base, tool)


def _read_yaml(path: Path, text: str) -> DhTable:
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: not YAML ({exc})") from exc
    if not isinstance(data, dict) or data.get("convention") not in CONVENTIONS:
        raise InputError(f"{path}: expected a pincal DH table (convention: {' or '.join(CONVENTIONS)})")
    poses = []
    for key in ("base", "tool"):
        entry = data.get(key)
        if not isinstance(entry, dict):
            raise InputError(f"{path}: {key} must hold {', '.join(ORIGIN_FIELDS)}")
        poses.append(_pose([_number(entry.get(f), f"{path}: {key}.{f}") for f in ORIGIN_FIELDS]))
    joints = data.get("joints")
    if not isinstance(joints, list) or not joints:
        raise InputError(f"{path}: joints must be a list of rows")
    rows = []
    for k, entry in enumerate(joints, start=1):
        if not isinstance(entry, dict):
            raise InputError(f"{path}: joints row {k} must hold name, {', '.join(_ROW_FIELDS)}")
        values = (_number(entry.get(f), f"{path}: joints row {k} {f}") for f in _ROW_FIELDS)
        rows.append(DhRow(str(entry.get("name", k)), *values))
    return DhTable(str(data["convention"]), tuple(rows), poses[0], poses[1])
