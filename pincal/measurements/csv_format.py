"""The rules every pincal CSV file follows: lines, cells, numbers, units, limits, quaternions; :class:`DataError`.

Shared by the measurement files (:mod:`pincal.measurements.measurement_files`) and the
configurations files (:mod:`pincal.measurements.configurations`): ``#`` lines are comments, blank
lines are skipped, the first other line is the header, a bracket suffix gives a column\u0027s unit
(:data:`ANGLE_UNITS`, :data:`LENGTH_UNITS`; none means SI). Any problem is a :class:`DataError`.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PoeModel
from pincal.limits import CSV_BYTES

#: Size of one unit of each accepted column unit, in SI (rad, m).
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}


LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}


#: A quaternion column group whose norm differs from 1 by more than this is an error.
QUATERNION_NORM_TOL = 1e-6


#: Joint values may exceed the model's limits by this much [rad or m] (rounding in the file).
JOINT_LIMIT_TOL = 1e-9


POSITION_COLUMNS = ("x", "y", "z")


QUATERNION_COLUMNS = ("qx", "qy", "qz", "qw")


ROTVEC_COLUMNS = ("rx", "ry", "rz")


COLUMN_PATTERN = re.compile(r"(?P<name>[^\[\]]*?)\s*(?:\[\s*(?P<unit>[^\[\]]*?)\s*\])?")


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


def csv_cells(where: str, line_no: int, text: str) -> list[str]:
    """The cells of one CSV line.

    Raises:
        DataError: the line is not valid CSV (named by file and line).
    """
    try:
        return next(csv.reader([text]))
    except csv.Error as exc:
        raise DataError(where, f"not a CSV line: {exc}", line=line_no) from None


def content_lines(lines: list[str]) -> list[tuple[int, str]]:
    """``(line number, text)`` of the lines that are neither blank nor ``#`` comments (1-based numbers)."""
    return [(k, line) for k, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")]


def index_names(n: int) -> list[str]:
    """The index names of ``n`` joint columns: ``q1`` .. ``qn``."""
    return [f"q{i}" for i in range(1, n + 1)]


def parse_number(cell: str, where: str, line: int, header: str) -> float:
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


def bounded_joints(poe: PoeModel) -> list[bool]:
    """Which chain joints have limits to check: all but continuous ones (``(cos, sin)`` in Pinocchio)."""
    return [poe.model.joints[j].nq == 1 for j in poe.joint_ids]


def check_limit(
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


def _read_regular_file(path: Path) -> bytes:
    """The bytes of a regular file; a pipe, a device or a huge file is a ``DataError`` (a hang, or memory full)."""
    if path.exists() and not path.is_dir():
        if not path.is_file():
            raise DataError(str(path), "is not a regular file (a pipe or a device?); expected a CSV file")
        CSV_BYTES.check(path.stat().st_size, str(path))
    return path.read_bytes()
