"""pincal's measurement files: :func:`read_measurements` and :func:`write_measurements`.

The format is documented in docs/reference/csv-formats.md: :func:`read_measurements` reads one
into a :class:`~pincal.measurements.MeasurementSet`, :func:`write_measurements` writes one.
The rules every pincal CSV file follows (``#`` comments, the header first, units in brackets,
numbers, limits, quaternions, :class:`~pincal.measurements.csv_format.DataError` naming the
file, the line and the column) live in :mod:`pincal.measurements.csv_format`, the header's
columns in :mod:`pincal.measurements.columns`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pincal.exceptions import InputError
from pincal.files import require_folder, write_bytes_atomic
from pincal.kinematics import lie
from pincal.kinematics.poe import PRISMATIC, REVOLUTE, PoeModel
from pincal.measurements.columns import (
    Column,
    of_role,
    parse_header,
)
from pincal.measurements.contact_files import ContactRows, contact_cells, contact_features, parse_feature_kind
from pincal.measurements.csv_format import (
    ANGLE_UNITS,
    JOINT_LIMIT_TOL,
    LENGTH_UNITS,
    POSITION_COLUMNS,
    QUATERNION_COLUMNS,
    QUATERNION_NORM_TOL,
    ROTVEC_COLUMNS,
    DataError,
    bounded_joints,
    content_lines,
    csv_cells,
    index_names,
    matrix_to_quaternion,
    parse_number,
    quaternion_to_matrix,
    read_csv_lines,
)

if TYPE_CHECKING:
    from pincal.measurements.sets import MeasurementSet


#: Measured joint values beyond a limit by at most this share of the joint's range are accepted
#: (with a warning): URDF limits are nominal, real encoders read a little past them.
LIMIT_SLACK = 0.02

#: The labels that say "simulated" at the start of a comment line, stripped before one is added
#: again to a set's source (a file written from simulated rows and read back says it once).
_SIMULATED_LABELS = re.compile(
    r"^(?:\s*(?:simulated data, not real measurements|simulated, read from [^:]*|simulated)\s*:\s*)+", re.IGNORECASE
)
_LABEL = re.compile(r"[A-Za-z0-9_.\-]{1,64}")


def read_measurements(path: str | os.PathLike[str], poe: PoeModel, *, check_limits: bool = True) -> MeasurementSet:
    """Read a measurement CSV file (format: docs/reference/csv-formats.md).

    Lines starting with ``#`` are comments, blank lines are skipped, the first other line is
    the header. Joint columns are ``q1..qn`` or the model's joint names, in any order; then
    ``x, y, z``, optionally ``qx, qy, qz, qw`` (unit quaternion, normalised on reading) or
    ``rx, ry, rz`` (rotation vector), ``target`` and ``weight``. A bracket suffix gives a
    column's unit (``q1[deg]``, ``x[mm]``); no suffix means SI. Rows without a reading (touch
    probe, ball bar) have ``feature`` (and ``radius``, ``length``) instead of ``x, y, z``
    (:mod:`pincal.measurements.contact_files`).

    Args:
        path: the CSV file (UTF-8).
        poe: the chain the joint columns belong to: its joint names, kinds (for the units of
            the joint columns) and limits (continuous joints are not checked).
        check_limits: check the joint values against the model's limits. URDF limits are
            nominal and encoders read a little beyond them: a value beyond a limit by at most
            :data:`LIMIT_SLACK` of the joint's range is accepted and named in the set's
            ``warnings``; further beyond (a unit error, most likely) is an error.

    Returns:
        The rows in file order, in SI units; ``rows`` holds their line numbers, ``source`` the
        path (prefixed with "simulated, read from" when a comment line above the header starts
        with "simulated", as the simulator's files do), ``joint_names`` the model's joint names.

    Raises:
        DataError: (an :class:`~pincal.exceptions.InputError`) anything the file gets wrong,
            in one line naming the file, the line and the column.
    """
    from pincal.diagnostics import Diagnostic
    from pincal.measurements.sets import MeasurementSet  # not at the top: pincal.measurements re-exports this module

    where = str(path)
    lines = read_csv_lines(where)
    numbered = content_lines(lines)
    if not numbered:
        raise DataError(
            where,
            f"no header row: the file is empty or holds only comments and blank lines; expected a header such "
            f"as '{','.join(index_names(poe.n_joints))},x,y,z'",
        )
    header_line, header_text = numbered[0]
    simulated = [
        text
        for text in (line.strip().lstrip("#").strip() for line in lines[: header_line - 1])
        if text.lower().startswith("simulated")
    ]
    columns = parse_header(csv_cells(where, header_line, header_text), poe, where, header_line)
    data = numbered[1:]
    if not data:
        raise DataError(where, "the header has no data rows after it", line=header_line)

    N, n = len(data), poe.n_joints
    joints, positions = np.empty((N, n)), np.empty((N, 3))
    quaternions, rotvecs = np.full((N, 4), np.nan), np.full((N, 3), np.nan)
    targets: list[str] = ["0"] * N
    weights = np.ones(N)
    bounded = bounded_joints(poe) if check_limits else [False] * n
    beyond: list[str] = []  # accepted values just beyond a limit, described
    quaternion_headers = [c.header for c in sorted(of_role(columns, "quaternion"), key=lambda c: c.slot)]
    kinds: list[str] = [""] * N
    sizes = {"radius": np.full(N, np.nan), "length": np.full(N, np.nan)}
    seen: dict[tuple[float | str, ...], int] = {}
    for r, (line_no, text) in enumerate(data):
        cells = csv_cells(where, line_no, text)
        if len(cells) != len(columns):
            raise DataError(
                where,
                f"{len(cells)} cells, expected {len(columns)} (one per column of the header on line {header_line})",
                line=line_no,
            )
        values: list[float | str] = []
        for col, cell in zip(columns, cells, strict=True):
            cell = cell.strip()
            if col.role == "target":
                targets[r] = _parse_target(cell, where, line_no, col)
                values.append(targets[r])
                continue
            if col.role == "feature":
                kinds[r] = parse_feature_kind(cell, where, line_no, col.header)
                values.append(kinds[r])
                continue
            if col.role in sizes and not cell:  # only the features that need one have a radius or length
                values.append("")
                continue
            value = _parse_cell(cell, where, line_no, col) * col.scale
            values.append(value)
            if col.role == "joint":
                if bounded[col.slot]:
                    unit = col.unit or ("rad" if poe.joint_kinds[col.slot] == REVOLUTE else "m")
                    note = _check_measured_limit(poe, col.slot, value, cell, where, line_no, col, unit)
                    if note:
                        beyond.append(note)
                joints[r, col.slot] = value
            elif col.role == "position":
                positions[r, col.slot] = value
            elif col.role == "quaternion":
                quaternions[r, col.slot] = value
            elif col.role == "rotvec":
                rotvecs[r, col.slot] = value
            elif col.role in sizes:
                sizes[col.role][r] = value
            else:  # weight
                if value <= 0:
                    raise DataError(where, f"{cell!r}: expected a positive weight", line=line_no, columns=col.header)
                weights[r] = value
        key = tuple(values)
        if key in seen:
            raise DataError(where, f"duplicate row: every value equals those of line {seen[key]}", line=line_no)
        seen[key] = line_no
        if quaternion_headers:
            norm = float(np.linalg.norm(quaternions[r]))
            if abs(norm - 1.0) > QUATERNION_NORM_TOL:
                raise DataError(
                    where,
                    f"quaternion norm {norm:.9g} differs from 1 by more than {QUATERNION_NORM_TOL:g}; "
                    "expected a unit quaternion (qx, qy, qz, qw)",
                    line=line_no,
                    columns=quaternion_headers,
                )
            quaternions[r] /= norm

    rotations = None
    if quaternion_headers:
        rotations = quaternion_to_matrix(quaternions)
    elif any(c.role == "rotvec" for c in columns):
        rotations = lie.exp3(rotvecs)
    warnings: tuple[Diagnostic, ...] = ()
    if beyond:
        shown = "; ".join(beyond[:5]) + (f"; and {len(beyond) - 5} more" if len(beyond) > 5 else "")
        warnings = (
            Diagnostic(
                code="joints-beyond-limits",
                message=(
                    f"{where}: {len(beyond)} joint value{'s' if len(beyond) > 1 else ''} slightly beyond the URDF "
                    f"limits, accepted as measured (within {LIMIT_SLACK:.0%} of the joint's range)"
                ),
                evidence=shown,
                fix="check the encoder readings or widen the URDF limits; --no-limit-check turns the check off",
            ),
        )
    source = f"simulated, read from {where}: {_SIMULATED_LABELS.sub('', simulated[0])}" if simulated else where
    row_lines = np.array([line_no for line_no, _ in data], dtype=int)
    if of_role(columns, "feature"):
        headers = {c.role: c.header for c in columns if c.role in ("feature", "target", "radius", "length")}
        contacts = ContactRows(row_lines, targets, kinds, sizes["radius"], sizes["length"], headers)
        features = contact_features(where, contacts, joints, weights)
        contact_set = MeasurementSet.from_contacts(
            joints, targets, features, weights=weights, joint_names=poe.joint_names, source=source, rows=row_lines
        )
        return dataclasses.replace(contact_set, warnings=warnings)
    return MeasurementSet(
        joints=joints,
        positions=positions,
        rotations=rotations,
        targets=np.array(targets),
        weights=weights,
        joint_names=poe.joint_names,
        source=source,
        rows=row_lines,
        warnings=warnings,
    )


def _parse_cell(cell: str, where: str, line: int, col: Column) -> float:
    """A measurement file's number: :func:`parse_number`, with its own message for an empty cell."""
    if not cell:
        raise DataError(where, "empty cell, expected a number", line=line, columns=col.header)
    return parse_number(cell, where, line, col.header)


def _parse_target(cell: str, where: str, line: int, col: Column) -> str:
    """A reflector's label: an integer (``3`` and ``3.0`` are both ``"3"``) or a name such as ``SMR1``."""
    if not cell:
        raise DataError(where, "empty cell, expected a reflector label (e.g. 1 or SMR1)", line=line, columns=col.header)
    try:
        value = float(cell) if cell.isascii() else math.nan
    except ValueError:
        value = math.nan
    if math.isfinite(value) and value.is_integer():
        return str(int(value))
    if not math.isnan(value) or not _LABEL.fullmatch(cell):
        raise DataError(
            where,
            f"{cell!r}: expected a reflector label, an integer or a name of letters, digits, '_', '-' or '.'",
            line=line,
            columns=col.header,
        )
    return cell


def _check_measured_limit(
    poe: PoeModel, k: int, value: float, cell: str, where: str, line: int, col: Column, unit: str
) -> str:
    """A measured value of joint ``k`` against its limits: ``""`` inside, a note just beyond, an error far beyond."""
    lo, hi = float(poe.lower[k]), float(poe.upper[k])
    if lo - JOINT_LIMIT_TOL <= value <= hi + JOINT_LIMIT_TOL:
        return ""
    slack = LIMIT_SLACK * (hi - lo) if np.isfinite(hi - lo) else 0.0
    over = (lo - value) if value < lo else (value - hi)
    limit = lo if value < lo else hi
    name = poe.joint_names[k]
    if over <= slack:
        return f"line {line}, joint {name!r}: {cell} {unit} beyond the limit {limit / col.scale:.6g} {unit}"
    raise DataError(
        where,
        f"{cell} {unit} is outside the limits [{lo / col.scale:.6g}, {hi / col.scale:.6g}] {unit} of joint {name!r} "
        f"by more than {LIMIT_SLACK:.0%} of its range; a unit error? (the column's unit is {unit}; "
        "give e.g. a [deg] or [mm] suffix in the header), or turn the check off (--no-limit-check)",
        line=line,
        columns=col.header,
    )


# ---------------------------------------------------------------------- writing
def write_measurements(
    path: str | os.PathLike[str],
    mset: MeasurementSet,
    *,
    joint_unit: str = "rad",
    length_unit: str = "m",
    orientation: str | None = "quaternion",
    comment: str | None = None,
    joint_kinds: Sequence[str] | None = None,
) -> None:
    """Write a measurement CSV file that :func:`read_measurements` reads back.

    The header is ``q1..qn``, ``x, y, z``, then ``qx, qy, qz, qw`` or ``rx, ry, rz``, then
    ``target`` (the reflector labels, unless the set names none) and ``weight`` (only if a weight is not 1); columns
    not in SI carry their unit (``q1[deg]``, ``x[mm]``). Rows without a reading are written
    with ``target, feature`` (and ``radius``, ``length``) instead of the reading. Numbers are written with ``repr``, so
    reading the file gives back the same values up to the unit conversion (~1e-16 relative).
    The file is written to a temporary file in the same folder, then renamed over ``path``:
    a failure never leaves a partial file.

    Args:
        path: the CSV file to create or replace.
        mset: the rows to write (their ``rows`` and ``source`` are not written).
        joint_unit: ``"rad"`` or ``"deg"``, for revolute joints and the rotation vector.
        length_unit: ``"m"``, ``"mm"`` or ``"um"``, for positions and prismatic joints.
        orientation: ``"quaternion"``, ``"rotvec"`` or ``None`` (positions only); ignored for
            a position-only set.
        comment: text written before the header, each of its lines as a ``# `` comment
            (e.g. "simulated TX60 data, noise 0.01 mm").
        joint_kinds: ``"revolute"``/``"prismatic"`` per joint (``PoeModel.joint_kinds``);
            ``None`` means all revolute.

    Raises:
        InputError: an unknown unit or orientation, ``joint_kinds`` of the wrong length, or a
            file that cannot be written (e.g. its folder does not exist).
    """
    where = str(path)
    n = mset.joints.shape[1]
    if joint_unit not in ANGLE_UNITS:
        raise InputError(f"joint_unit {joint_unit!r}: expected one of {', '.join(ANGLE_UNITS)}")
    if length_unit not in LENGTH_UNITS:
        raise InputError(f"length_unit {length_unit!r}: expected one of {', '.join(LENGTH_UNITS)}")
    if orientation not in ("quaternion", "rotvec", None):
        raise InputError(f"orientation {orientation!r}: expected 'quaternion', 'rotvec' or None")
    kinds = tuple(joint_kinds) if joint_kinds is not None else (REVOLUTE,) * n
    if len(kinds) != n or any(kind not in (REVOLUTE, PRISMATIC) for kind in kinds):
        raise InputError(f"joint_kinds {kinds!r}: expected {n} of {REVOLUTE!r}, {PRISMATIC!r}")

    def suffix(unit: str) -> str:
        return "" if unit in ("rad", "m") else f"[{unit}]"

    joint_units = [length_unit if kind == PRISMATIC else joint_unit for kind in kinds]
    header = [f"q{i + 1}{suffix(u)}" for i, u in enumerate(joint_units)]
    scales = [LENGTH_UNITS[u] if u in LENGTH_UNITS else ANGLE_UNITS[u] for u in joint_units]
    blocks = [mset.joints]
    if mset.positions is not None:
        header += [f"{c}{suffix(length_unit)}" for c in POSITION_COLUMNS]
        scales += [LENGTH_UNITS[length_unit]] * 3
        blocks.append(mset.positions)
    if mset.rotations is not None and orientation == "quaternion":
        header += list(QUATERNION_COLUMNS)
        scales += [1.0] * 4
        blocks.append(matrix_to_quaternion(mset.rotations))
    elif mset.rotations is not None and orientation == "rotvec":
        header += [f"{c}{suffix(joint_unit)}" for c in ROTVEC_COLUMNS]
        scales += [ANGLE_UNITS[joint_unit]] * 3
        blocks.append(lie.log3(mset.rotations))
    values = np.concatenate(blocks, axis=1) / np.array(scales)
    cells = [[repr(float(v)) for v in row] for row in values]
    if mset.positions is None:
        contact_header, contact_rows = contact_cells(mset, length_unit, LENGTH_UNITS[length_unit])
        header += contact_header
        for row, extra in zip(cells, contact_rows, strict=True):
            row += extra
    elif mset.target_labels != ("0",):
        header.append("target")
        for row, target in zip(cells, np.asarray(mset.targets).tolist(), strict=True):
            row.append(mset.target_labels[target])
    if np.any(mset.weights != 1):
        header.append("weight")
        for row, weight in zip(cells, np.asarray(mset.weights).tolist(), strict=True):
            row.append(repr(weight))

    out = [f"# {line}".rstrip() for line in (comment or "").splitlines()]
    out.append(",".join(header))
    out += [",".join(row) for row in cells]
    _write_atomically(where, "\n".join(out) + "\n")


def _write_atomically(where: str, text: str) -> None:
    target = Path(where)
    require_folder(target, where)
    try:
        write_bytes_atomic(text.encode("utf-8"), target)
    except OSError as exc:
        raise InputError(f"{where}: cannot write: {exc.strerror or exc}") from exc
