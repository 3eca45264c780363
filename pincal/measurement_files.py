"""pincal's CSV files: measurements (read and written) and the targets of a compensation (read).

The measurement format is documented in the README ("Measurement files"):
:func:`read_measurements` reads one into a :class:`~pincal.measurements.MeasurementSet`,
:func:`write_measurements` writes one. A targets file (README, "The calibrated robot out"),
read by :func:`read_targets`, follows the same rules: ``#`` comments, the header first, units in
brackets (:data:`ANGLE_UNITS`, :data:`LENGTH_UNITS`; none means SI), columns in any order,
joint values inside the limits (within :data:`JOINT_LIMIT_TOL`), unit quaternions (within
:data:`QUATERNION_NORM_TOL`). Both readers share the line, cell, number and limit parsing; any
problem is a :class:`DataError` naming the file, the line and the column.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from . import lie
from .exceptions import InputError
from .files import require_folder, write_bytes_atomic
from .lie import Array
from .poe import PRISMATIC, REVOLUTE, PoeModel

if TYPE_CHECKING:
    from .measurements import MeasurementSet

#: Size of one unit of each accepted column unit, in SI (rad, m).
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}

#: A quaternion column group whose norm differs from 1 by more than this is an error.
QUATERNION_NORM_TOL = 1e-6

#: Joint values may exceed the model's limits by this much [rad or m] (rounding in the file).
JOINT_LIMIT_TOL = 1e-9

#: Measured joint values beyond a limit by at most this share of the joint's range are accepted
#: (with a warning): URDF limits are nominal, real encoders read a little past them.
LIMIT_SLACK = 0.02

_POSITION = ("x", "y", "z")
_QUATERNION = ("qx", "qy", "qz", "qw")
_ROTVEC = ("rx", "ry", "rz")
_POSE = _POSITION + _QUATERNION  # the pose columns of a targets file
_JOINT_INDEX = re.compile(r"q([1-9][0-9]*)")
#: The labels that say "simulated" at the start of a comment line, stripped before one is added
#: again to a set's source (a file written from simulated rows and read back says it once).
_SIMULATED_LABELS = re.compile(
    r"^(?:\s*(?:simulated data, not real measurements|simulated, read from [^:]*|simulated)\s*:\s*)+", re.IGNORECASE
)
_LABEL = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
_COLUMN = re.compile(r"(?P<name>[^\[\]]*?)\s*(?:\[\s*(?P<unit>[^\[\]]*?)\s*\])?")


class DataError(InputError):
    """A measurement or targets file that pincal cannot read; the message names the file, line and column.

    Attributes:
        path: the file, as given.
        line: 1-based line number (comments, blank lines and the header counted), or ``None``
            when the problem is the whole file.
        columns: header text of the column(s) concerned (empty when no column applies).
        problem: what is wrong and what was expected.
    """

    def __init__(self, path: str, problem: str, line: int | None = None, columns: str | Sequence[str] = ()) -> None:
        self.path = path
        self.line = line
        self.columns = (columns,) if isinstance(columns, str) else tuple(columns)
        self.problem = problem
        where = path if line is None else f"{path}, line {line}"
        if len(self.columns) == 1:
            where += f", column {self.columns[0]!r}"
        elif self.columns:
            where += ", columns " + ", ".join(repr(c) for c in self.columns)
        super().__init__(f"{where}: {problem}")


# ---------------------------------------------------------------------- reading
@dataclass(frozen=True)
class _Column:
    """One header cell: what it holds and the factor from its unit to SI."""

    header: str  # the header cell as written (stripped)
    name: str  # without the unit suffix
    unit: str | None
    role: str  # "joint", "position", "quaternion", "rotvec", "target" or "weight"
    slot: int  # chain index (joint), axis (position, rotvec) or component (quaternion)
    scale: float = 1.0


def read_measurements(path: str | os.PathLike[str], poe: PoeModel, *, check_limits: bool = True) -> MeasurementSet:
    """Read a measurement CSV file (format in the README, "Measurement files").

    Lines starting with ``#`` are comments, blank lines are skipped, the first other line is
    the header. Joint columns are ``q1..qn`` or the model's joint names, in any order; then
    ``x, y, z``, optionally ``qx, qy, qz, qw`` (unit quaternion, normalised on reading) or
    ``rx, ry, rz`` (rotation vector), ``target`` and ``weight``. A bracket suffix gives a
    column's unit (``q1[deg]``, ``x[mm]``); no suffix means SI.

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
    from .diagnostics import Diagnostic
    from .measurements import MeasurementSet  # not at the top: pincal.measurements re-exports this module

    where = str(path)
    lines = read_csv_lines(where)
    numbered = _content_lines(lines)
    if not numbered:
        raise DataError(
            where,
            f"no header row: the file is empty or holds only comments and blank lines; expected a header such "
            f"as '{','.join(_index_names(poe.n_joints))},x,y,z'",
        )
    header_line, header_text = numbered[0]
    simulated = [
        text
        for text in (line.strip().lstrip("#").strip() for line in lines[: header_line - 1])
        if text.lower().startswith("simulated")
    ]
    columns = _parse_header(csv_cells(where, header_line, header_text), poe, where, header_line)
    data = numbered[1:]
    if not data:
        raise DataError(where, "the header has no data rows after it", line=header_line)

    N, n = len(data), poe.n_joints
    joints, positions = np.empty((N, n)), np.empty((N, 3))
    quaternions, rotvecs = np.full((N, 4), np.nan), np.full((N, 3), np.nan)
    targets: list[str] = ["0"] * N
    weights = np.ones(N)
    bounded = _bounded_joints(poe) if check_limits else [False] * n
    beyond: list[str] = []  # accepted values just beyond a limit, described
    quaternion_headers = [c.header for c in sorted(_of_role(columns, "quaternion"), key=lambda c: c.slot)]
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
    return MeasurementSet(
        joints=joints,
        positions=positions,
        rotations=rotations,
        targets=np.array(targets),
        weights=weights,
        joint_names=poe.joint_names,
        source=f"simulated, read from {where}: {_SIMULATED_LABELS.sub('', simulated[0])}" if simulated else where,
        rows=np.array([line_no for line_no, _ in data], dtype=int),
        warnings=warnings,
    )


def read_csv_lines(where: str) -> list[str]:
    """The lines of a UTF-8 text file (a byte-order mark tolerated).

    Raises:
        DataError: the file is missing, a folder, unreadable or not UTF-8 (named, with the line).
    """
    try:
        raw = _read_regular_file(Path(where))
    except FileNotFoundError:
        raise DataError(where, "no such file") from None
    except IsADirectoryError:
        raise DataError(where, "is a directory, expected a CSV file") from None
    except OSError as exc:
        raise DataError(where, f"cannot read the file: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark (spreadsheet export) is tolerated
    except UnicodeDecodeError as exc:
        raise DataError(
            where,
            f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); save the file as UTF-8 CSV",
            line=raw[: exc.start].count(b"\n") + 1,
        ) from None
    return re.split(r"\r\n|\r|\n", text)  # Windows, Unix and old Mac (CR-only) line ends


#: CSV files larger than this are refused before reading [bytes] (a campaign is a few MB).
MAX_CSV_BYTES = 500_000_000


def _read_regular_file(path: Path) -> bytes:
    """The bytes of a regular file; a pipe, a device or a huge file is a ``DataError`` (a hang, or memory full)."""
    if path.exists() and not path.is_dir():
        if not path.is_file():
            raise DataError(str(path), "is not a regular file (a pipe or a device?); expected a CSV file")
        if path.stat().st_size > MAX_CSV_BYTES:
            raise DataError(str(path), f"{path.stat().st_size} bytes, more than the {MAX_CSV_BYTES} a CSV may have")
    return path.read_bytes()


def csv_cells(where: str, line_no: int, text: str) -> list[str]:
    """The cells of one CSV line.

    Raises:
        DataError: the line is not valid CSV (named by file and line).
    """
    try:
        return next(csv.reader([text]))
    except csv.Error as exc:
        raise DataError(where, f"not a CSV line: {exc}", line=line_no) from None


def _content_lines(lines: list[str]) -> list[tuple[int, str]]:
    """``(line number, text)`` of the lines that are neither blank nor ``#`` comments (1-based numbers)."""
    return [(k, line) for k, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")]


def _index_names(n: int) -> list[str]:
    return [f"q{i}" for i in range(1, n + 1)]


def _joint_styles(poe: PoeModel) -> str:
    """``q1..q6 or joint_1, ..., joint_6``: the two ways to name the joint columns."""
    names = poe.joint_names
    shown = ", ".join(names) if len(names) <= 3 else f"{names[0]}, ..., {names[-1]}"
    return f"q1..q{poe.n_joints} or {shown}"


def _of_role(columns: Sequence[_Column], role: str) -> list[_Column]:
    return [c for c in columns if c.role == role]


def _parse_header(cells: list[str], poe: PoeModel, where: str, line: int) -> list[_Column]:
    n = poe.n_joints
    fixed = {name: ("position", k) for k, name in enumerate(_POSITION)}
    fixed |= {name: ("quaternion", k) for k, name in enumerate(_QUATERNION)}
    fixed |= {name: ("rotvec", k) for k, name in enumerate(_ROTVEC)}
    fixed |= {"target": ("target", 0), "weight": ("weight", 0)}
    accepted = (
        f"accepted columns: q1..q{n} or {', '.join(poe.joint_names)}; x, y, z; qx, qy, qz, qw or rx, ry, rz; "
        "target; weight; with an optional unit in brackets such as 'x[mm]'"
    )

    columns: list[_Column] = []
    styles: dict[str, str] = {}  # joint-column style -> first header of that style
    by_name: dict[str, str] = {}
    for k, cell in enumerate(cells, start=1):
        header = cell.strip()
        match = _COLUMN.fullmatch(header)
        if not header:
            raise DataError(where, f"header cell {k} is empty; every column needs a name", line=line)
        name, unit = (match["name"], match["unit"]) if match else (header, None)
        index = _JOINT_INDEX.fullmatch(name)
        if match and name in fixed:
            role, slot = fixed[name]
        elif match and index:
            role, slot = "joint", int(index[1]) - 1
            styles.setdefault("q1..qn", header)
        elif match and name in poe.joint_names:
            role, slot = "joint", poe.joint_names.index(name)
            styles.setdefault("joint-name", header)
        else:
            hint = " (columns must be separated by commas)" if (";" in header or "\t" in header) else ""
            raise DataError(where, f"unknown column{hint}; {accepted}", line=line, columns=header)
        if name in by_name:
            raise DataError(where, f"duplicate column, also given as {by_name[name]!r}", line=line, columns=header)
        by_name[name] = header
        columns.append(_Column(header, name, unit, role, slot))

    if len(styles) == 2:
        raise DataError(
            where,
            f"joint columns mix the q1..qn style ({styles['q1..qn']!r}) with joint names "
            f"({styles['joint-name']!r}); use one style",
            line=line,
            columns=styles["joint-name"],
        )
    joint_cols = _of_role(columns, "joint")
    slots = {c.slot for c in joint_cols}
    if len(joint_cols) != n or slots != set(range(n)):
        names = poe.joint_names if "joint-name" in styles else _index_names(n)
        missing = [names[i] for i in range(n) if i not in slots]
        extra = [c.header for c in joint_cols if c.slot >= n]
        detail = "; ".join(
            ([f"missing: {', '.join(missing)}"] if missing else [])
            + ([f"not joints of the {n}-joint chain: {', '.join(extra)}"] if extra else [])
        )
        raise DataError(
            where,
            f"expected {n} joint columns {_joint_styles(poe)}, found {len(joint_cols)}"
            + (f" ({detail})" if detail else ""),
            line=line,
        )
    for name in _POSITION:
        if name not in by_name:
            raise DataError(
                where,
                f"required column missing; a file needs x, y, z and the joint columns {_joint_styles(poe)}",
                line=line,
                columns=name,
            )
    groups = {"quaternion": _QUATERNION, "rotvec": _ROTVEC}
    for role, names in groups.items():
        present = [c.header for c in _of_role(columns, role)]
        for name in names:
            if present and name not in by_name:
                raise DataError(
                    where,
                    f"column missing: give all of {', '.join(names)} or none of them (found {', '.join(present)})",
                    line=line,
                    columns=name,
                )
    if _of_role(columns, "quaternion") and _of_role(columns, "rotvec"):
        raise DataError(
            where,
            "both a quaternion (qx, qy, qz, qw) and a rotation vector (rx, ry, rz); give one orientation",
            line=line,
            columns=(by_name["qx"], by_name["rx"]),
        )
    return [dataclasses.replace(c, scale=_unit_scale(c, poe, where, line)) for c in columns]


def _unit_scale(col: _Column, poe: PoeModel, where: str, line: int) -> float:
    """SI size of one unit of the column's declared unit (checked against what the column holds)."""
    if col.role == "joint":
        kind = poe.joint_kinds[col.slot]
        what = f"{kind} joint {poe.joint_names[col.slot]!r}"
        accepted, other = (ANGLE_UNITS, LENGTH_UNITS) if kind == REVOLUTE else (LENGTH_UNITS, ANGLE_UNITS)
    elif col.role == "position":
        what, accepted, other = "a position", LENGTH_UNITS, ANGLE_UNITS
    elif col.role == "rotvec":
        what, accepted, other = "a rotation vector", ANGLE_UNITS, LENGTH_UNITS
    else:
        if col.unit is not None:
            raise DataError(
                where, f"a {col.role} column takes no unit; write {col.name!r}", line=line, columns=col.header
            )
        return 1.0
    if col.unit is None:
        return 1.0
    if col.unit in accepted:
        return accepted[col.unit]
    if col.unit in other:
        problem = f"{'length' if other is LENGTH_UNITS else 'angle'} unit {col.unit!r} on {what}"
    else:
        problem = f"unknown unit {col.unit!r}"
    raise DataError(where, f"{problem}; expected one of {', '.join(accepted)}", line=line, columns=col.header)


def _parse_number(cell: str, where: str, line: int, header: str) -> float:
    """The finite number in a (stripped) cell of column ``header``; an empty cell "is not a number"."""
    try:
        if "_" in cell or not cell.isascii():  # float() reads "1_000", "١٢" and full-width digits
            raise ValueError(cell)
        value = float(cell)
    except ValueError:
        raise DataError(where, f"{cell!r} is not a number", line=line, columns=header) from None
    if not math.isfinite(value):
        raise DataError(where, f"{cell!r} is not a finite number", line=line, columns=header)
    return value


def _parse_cell(cell: str, where: str, line: int, col: _Column) -> float:
    """A measurement file's number: :func:`_parse_number`, with its own message for an empty cell."""
    if not cell:
        raise DataError(where, "empty cell, expected a number", line=line, columns=col.header)
    return _parse_number(cell, where, line, col.header)


def _parse_target(cell: str, where: str, line: int, col: _Column) -> str:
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


def _bounded_joints(poe: PoeModel) -> list[bool]:
    """Which chain joints have limits to check: all but continuous ones (``(cos, sin)`` in Pinocchio)."""
    return [poe.model.joints[j].nq == 1 for j in poe.joint_ids]


def _check_limit(
    poe: PoeModel, k: int, value: float, cell: str, where: str, line: int, header: str, scale: float, unit: str = ""
) -> None:
    """Reject a value [rad or m] of joint ``k`` outside its limits by more than :data:`JOINT_LIMIT_TOL`.

    The message shows the limits in the column's unit (``scale``: SI size of one unit), and
    names ``unit`` after the cell and the limits when given (the measurement files do).
    """
    lo, hi = float(poe.lower[k]), float(poe.upper[k])
    if lo - JOINT_LIMIT_TOL <= value <= hi + JOINT_LIMIT_TOL:
        return
    shown = f" {unit}" if unit else ""
    raise DataError(
        where,
        f"{cell}{shown} is outside the limits [{lo / scale:.6g}, {hi / scale:.6g}]{shown} "
        f"of joint {poe.joint_names[k]!r}",
        line=line,
        columns=header,
    )


def _check_measured_limit(
    poe: PoeModel, k: int, value: float, cell: str, where: str, line: int, col: _Column, unit: str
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


def quaternion_to_matrix(q: Array) -> Array:
    """``(N, 4)`` unit quaternions ``(x, y, z, w)`` -> ``(N, 3, 3)`` rotation matrices."""
    x, y, z, w = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def matrix_to_quaternion(R: ArrayLike) -> Array:
    """Unit quaternions ``(x, y, z, w)`` of ``(N, 3, 3)`` rotations, with ``w >= 0``.

    Shepperd's method: of the four symmetric expressions ``4 q_i q``, the one with the largest
    diagonal term ``4 q_i^2`` is used, so that no division by a small number occurs.
    """
    R = np.asarray(R, dtype=float)
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    # K[..., i, :] = 4 q_i (x, y, z, w)
    K = np.stack(
        [
            np.stack([1 + r00 - r11 - r22, r01 + r10, r02 + r20, r21 - r12], axis=-1),
            np.stack([r01 + r10, 1 - r00 + r11 - r22, r12 + r21, r02 - r20], axis=-1),
            np.stack([r02 + r20, r12 + r21, 1 - r00 - r11 + r22, r10 - r01], axis=-1),
            np.stack([r21 - r12, r02 - r20, r10 - r01, 1 + r00 + r11 + r22], axis=-1),
        ],
        axis=-2,
    )
    i = np.argmax(np.diagonal(K, axis1=-2, axis2=-1), axis=-1)
    q = np.take_along_axis(K, i[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:] < 0, -q, q)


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
    not in SI carry their unit (``q1[deg]``, ``x[mm]``). Numbers are written with ``repr``, so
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
    header += [f"{c}{suffix(length_unit)}" for c in _POSITION]
    scales += [LENGTH_UNITS[length_unit]] * 3
    blocks = [mset.joints, mset.positions]
    if mset.rotations is not None and orientation == "quaternion":
        header += list(_QUATERNION)
        scales += [1.0] * 4
        blocks.append(matrix_to_quaternion(mset.rotations))
    elif mset.rotations is not None and orientation == "rotvec":
        header += [f"{c}{suffix(joint_unit)}" for c in _ROTVEC]
        scales += [ANGLE_UNITS[joint_unit]] * 3
        blocks.append(lie.log3(mset.rotations))
    values = np.concatenate(blocks, axis=1) / np.array(scales)
    cells = [[repr(float(v)) for v in row] for row in values]
    if mset.target_labels != ("0",):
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


def __getattr__(name: str) -> object:
    """``Targets`` and ``read_targets`` moved to :mod:`pincal.configurations`; they stay importable from here."""
    if name in ("Targets", "read_targets"):
        from . import configurations

        return getattr(configurations, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
