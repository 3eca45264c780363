"""The header of a measurement file: which column holds what, in which unit.

:func:`parse_header` checks the header cells against the chain (joint names or ``q1..qn``,
required and optional groups, units that fit what a column holds) and returns one
:class:`Column` per cell; any problem is a :class:`~pincal.measurements.csv_format.DataError`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass

from pincal.kinematics.poe import REVOLUTE, PoeModel
from pincal.measurements.csv_format import (
    ANGLE_UNITS,
    COLUMN_PATTERN,
    LENGTH_UNITS,
    POSITION_COLUMNS,
    QUATERNION_COLUMNS,
    ROTVEC_COLUMNS,
    DataError,
    index_names,
)

_JOINT_INDEX = re.compile(r"q([1-9][0-9]*)")
#: The columns of rows without a reading (docs/reference/csv-formats.md, "Touch probe and ball-bar files").
_CONTACT = ("feature", "radius", "length")


# ---------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Column:
    """One header cell: what it holds and the factor from its unit to SI."""

    header: str  # the header cell as written (stripped)
    name: str  # without the unit suffix
    unit: str | None
    role: str  # "joint", "position", "quaternion", "rotvec", "target", "weight"; "feature", "radius", "length"
    slot: int  # chain index (joint), axis (position, rotvec) or component (quaternion)
    scale: float = 1.0


def _joint_styles(poe: PoeModel) -> str:
    """``q1..q6 or joint_1, ..., joint_6``: the two ways to name the joint columns."""
    names = poe.joint_names
    shown = ", ".join(names) if len(names) <= 3 else f"{names[0]}, ..., {names[-1]}"
    return f"q1..q{poe.n_joints} or {shown}"


def of_role(columns: Sequence[Column], role: str) -> list[Column]:
    """The header's columns of one role (``"joint"``, ``"position"``, ...), in file order."""
    return [c for c in columns if c.role == role]


def parse_header(cells: list[str], poe: PoeModel, where: str, line: int) -> list[Column]:
    """The columns of a measurement file's header row (their roles and units), or a one-line error naming the cell."""
    n = poe.n_joints
    fixed = {name: ("position", k) for k, name in enumerate(POSITION_COLUMNS)}
    fixed |= {name: ("quaternion", k) for k, name in enumerate(QUATERNION_COLUMNS)}
    fixed |= {name: ("rotvec", k) for k, name in enumerate(ROTVEC_COLUMNS)}
    fixed |= {"target": ("target", 0), "weight": ("weight", 0)}
    fixed |= {name: (name, 0) for name in _CONTACT}
    accepted = (
        f"accepted columns: q1..q{n} or {', '.join(poe.joint_names)}; x, y, z; qx, qy, qz, qw or rx, ry, rz; "
        "target; weight; for rows without a reading feature, radius, length; with an optional unit in brackets "
        "such as 'x[mm]'"
    )

    columns: list[Column] = []
    styles: dict[str, str] = {}  # joint-column style -> first header of that style
    by_name: dict[str, str] = {}
    for k, cell in enumerate(cells, start=1):
        header = cell.strip()
        match = COLUMN_PATTERN.fullmatch(header)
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
        columns.append(Column(header, name, unit, role, slot))

    if len(styles) == 2:
        raise DataError(
            where,
            f"joint columns mix the q1..qn style ({styles['q1..qn']!r}) with joint names "
            f"({styles['joint-name']!r}); use one style",
            line=line,
            columns=styles["joint-name"],
        )
    joint_cols = of_role(columns, "joint")
    slots = {c.slot for c in joint_cols}
    if len(joint_cols) != n or slots != set(range(n)):
        names = poe.joint_names if "joint-name" in styles else index_names(n)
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
    _check_readings_or_contacts(columns, by_name, poe, where, line)
    groups = {"quaternion": QUATERNION_COLUMNS, "rotvec": ROTVEC_COLUMNS}
    for role, names in groups.items():
        present = [c.header for c in of_role(columns, role)]
        for name in names:
            if present and name not in by_name:
                raise DataError(
                    where,
                    f"column missing: give all of {', '.join(names)} or none of them (found {', '.join(present)})",
                    line=line,
                    columns=name,
                )
    if of_role(columns, "quaternion") and of_role(columns, "rotvec"):
        raise DataError(
            where,
            "both a quaternion (qx, qy, qz, qw) and a rotation vector (rx, ry, rz); give one orientation",
            line=line,
            columns=(by_name["qx"], by_name["rx"]),
        )
    return [dataclasses.replace(c, scale=_unit_scale(c, poe, where, line)) for c in columns]


def _check_readings_or_contacts(
    columns: list[Column], by_name: dict[str, str], poe: PoeModel, where: str, line: int
) -> None:
    """A file holds readings (``x, y, z``) or contacts (``feature``: rows without a reading), not both."""
    readings = [c.header for c in columns if c.role in ("position", "quaternion", "rotvec")]
    if "feature" in by_name:
        if readings:
            raise DataError(
                where,
                "readings (x, y, z, orientation) and a feature column: a file holds readings or rows without a "
                "reading (touch probe, ball bar), not both",
                line=line,
                columns=(*readings, by_name["feature"]),
            )
        return
    extra = [by_name[name] for name in ("radius", "length") if name in by_name]
    if extra:
        raise DataError(
            where,
            "radius and length describe the features of rows without a reading: add a 'feature' column "
            "(point, sphere, plane or pair)",
            line=line,
            columns=extra,
        )
    for name in POSITION_COLUMNS:
        if name not in by_name:
            raise DataError(
                where,
                f"required column missing; a file needs x, y, z (or, for rows without a reading, a feature column) "
                f"and the joint columns {_joint_styles(poe)}",
                line=line,
                columns=name,
            )


def _unit_scale(col: Column, poe: PoeModel, where: str, line: int) -> float:
    """SI size of one unit of the column's declared unit (checked against what the column holds)."""
    if col.role == "joint":
        kind = poe.joint_kinds[col.slot]
        what = f"{kind} joint {poe.joint_names[col.slot]!r}"
        accepted, other = (ANGLE_UNITS, LENGTH_UNITS) if kind == REVOLUTE else (LENGTH_UNITS, ANGLE_UNITS)
    elif col.role in ("position", "radius", "length"):
        what, accepted, other = f"a {col.role}", LENGTH_UNITS, ANGLE_UNITS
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
