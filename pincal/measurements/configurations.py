"""One configurations file: the joint values a robot is to take, and the targets of a compensation.

The same CSV connects the commands: ``pincal select-poses`` writes it; ``select-poses
--candidates``, ``simulate --configurations`` and ``compensate --targets`` read it. It follows
the rules of every pincal CSV file (:mod:`pincal.measurements.csv_format`): ``#`` lines are comments,
blank lines are skipped, the first other line is the header, a bracket suffix gives the unit
(``q1[deg]``, ``q3[mm]`` for a prismatic joint; none means SI), columns come in any order,
joint values lie inside the limits (within 1e-9). Columns:

- one per joint, ``q1..qn`` or the joint names (all of them);
- optionally ``candidate``: an integer, the row's index in the candidate set it was selected
  from (written by ``select-poses``; read back, it is kept, never used for the kinematics).

A targets file (:func:`read_targets`, for ``compensate``) is a configurations file, or holds
tool poses instead of joints: ``x, y, z`` (a length unit) and the unit quaternion ``qx, qy,
qz, qw``. Any problem is a :class:`~pincal.measurements.csv_format.DataError` naming the file, line and
column.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.measurements.csv_format import (
    _COLUMN,
    _POSE,
    ANGLE_UNITS,
    LENGTH_UNITS,
    QUATERNION_NORM_TOL,
    DataError,
    _bounded_joints,
    _check_limit,
    _content_lines,
    _index_names,
    _parse_number,
    csv_cells,
    quaternion_to_matrix,
    read_csv_lines,
)

#: The optional column that names each row's index in the candidate set it was selected from.
CANDIDATE_COLUMN = "candidate"


@dataclass(frozen=True)
class Targets:
    """Targets read from a CSV file: either joint values or tool poses (the other is None).

    Attributes:
        joints: ``(N, n)`` program joint values [rad or m], or None.
        poses: ``(N, 4, 4)`` tool poses in the base frame [m], or None.
        rows: ``(N,)`` line number of each row in the file.
        candidates: ``(N,)`` the ``candidate`` column (index in a candidate set), or None.
    """

    joints: Array | None
    poses: Array | None
    rows: np.ndarray
    candidates: np.ndarray | None = None

    @property
    def values(self) -> Array:
        """What :func:`~pincal.output.compensation.compensate` takes: the joints or the poses."""
        return self.joints if self.joints is not None else self.poses  # type: ignore[return-value]


def read_targets(path: str | os.PathLike[str], poe: PoeModel) -> Targets:
    """Read a targets CSV: a configurations file (joint columns), or pose columns ``x, y, z, qx, qy, qz, qw``.

    Both may carry the ``candidate`` column. Joint values must lie inside the limits (within
    1e-9); quaternions must have norm 1 within 1e-6 (they are normalised).

    Raises:
        DataError: one line naming the file, the line and the column of the first problem.
    """
    return _read(path, poe, poses_allowed=True)


def read_configurations(path: str | os.PathLike[str], poe: PoeModel) -> Targets:
    """Read a configurations CSV (joint columns, optionally ``candidate``); ``joints`` is set, ``poses`` None.

    Raises:
        DataError: pose columns instead of joints, or any problem :func:`read_targets` reports.
    """
    return _read(path, poe, poses_allowed=False)


def write_configurations(
    path: str | os.PathLike[str],
    poe: PoeModel,
    joints: Array,
    *,
    candidates: Sequence[int] | np.ndarray | None = None,
    comment: str | None = None,
    joint_unit: str = "deg",
) -> Path:
    """Write joint values as a configurations CSV (whole or not at all): ``q1[deg], ..., [candidate]``.

    Args:
        path: the file (replaced if it exists: the caller checks first).
        poe: the chain (its joint kinds pick the units: prismatic joints in mm).
        joints: ``(N, n)`` joint values [rad or m].
        candidates: ``(N,)`` index of each row in its candidate set, or None (no column).
        comment: lines written first as ``#`` comments.
        joint_unit: ``"deg"`` or ``"rad"`` for revolute joints.
    """
    from pincal.files import write_text_atomic

    Q = np.asarray(joints, dtype=float).reshape(-1, poe.n_joints)
    units = ["mm" if kind == PRISMATIC else joint_unit for kind in poe.joint_kinds]
    scale = np.array([LENGTH_UNITS[u] if u == "mm" else ANGLE_UNITS[u] for u in units])
    header = [f"q{i + 1}[{u}]" for i, u in enumerate(units)]
    if candidates is not None:
        header.append(CANDIDATE_COLUMN)
    lines = [f"# {line}".rstrip() for line in (comment or "").splitlines()]
    lines.append(",".join(header))
    for k, q in enumerate(Q):
        cells = [repr(float(x)) for x in q / scale]
        if candidates is not None:
            cells.append(str(int(candidates[k])))
        lines.append(",".join(cells))
    write_text_atomic("\n".join(lines) + "\n", Path(path))
    return Path(path)


def _read(path: str | os.PathLike[str], poe: PoeModel, poses_allowed: bool) -> Targets:
    where = str(path)
    lines = read_csv_lines(where)
    numbered = _content_lines(lines)
    joint_labels = _index_names(poe.n_joints)
    expected = f"joint columns {', '.join(joint_labels)} (or the joint names)"
    if poses_allowed:
        expected += f" or pose columns {', '.join(_POSE)}"
    expected += f", and optionally {CANDIDATE_COLUMN!r}"
    if not numbered:
        raise DataError(where, f"no header row; expected {expected}")
    header_line, header_text = numbered[0]
    columns: list[tuple[str, str, int, float]] = []  # (header, role, slot, scale)
    for k, cell in enumerate(csv_cells(where, header_line, header_text), start=1):
        header = cell.strip()
        m = _COLUMN.fullmatch(header)
        name, unit = (m["name"], m["unit"]) if m else (header, None)
        units: dict[str, float]
        if name in joint_labels or name in poe.joint_names:
            slot = joint_labels.index(name) if name in joint_labels else poe.joint_names.index(name)
            prismatic = poe.joint_kinds[slot] == PRISMATIC
            role, units = "joint", LENGTH_UNITS if prismatic else ANGLE_UNITS
        elif name in _POSE and poses_allowed:
            slot = _POSE.index(name)
            role, units = "pose", (LENGTH_UNITS if slot < 3 else {})
        elif name == CANDIDATE_COLUMN:
            role, slot, units = "candidate", 0, {}
        else:
            raise DataError(where, f"unknown column (header cell {k}); expected {expected}", header_line, header)
        if unit is not None and unit not in units:
            accepted = ", ".join(units) if units else f"none ({name} takes no unit)"
            raise DataError(where, f"unit {unit!r}; expected {accepted}", header_line, header)
        if any(c[1] == role and c[2] == slot for c in columns):
            raise DataError(where, "duplicate column", header_line, header)
        columns.append((header, role, slot, 1.0 if unit is None else units[unit]))
    kinematic = [c for c in columns if c[1] != "candidate"]
    roles = {c[1] for c in kinematic}
    role = roles.pop() if len(roles) == 1 else "mixed"
    if role == "mixed" or len(kinematic) != (poe.n_joints if role == "joint" else len(_POSE)):
        given = ", ".join(c[0] for c in columns)
        raise DataError(where, f"columns {given}: expected either all {expected}", header_line)

    data = numbered[1:]
    if not data:
        raise DataError(where, "the header has no data rows after it", header_line)
    values = np.empty((len(data), len(kinematic)))
    candidates = np.zeros(len(data), dtype=int)
    bounded = _bounded_joints(poe)
    for r, (line_no, text) in enumerate(data):
        cells = csv_cells(where, line_no, text)
        if len(cells) != len(columns):
            raise DataError(where, f"{len(cells)} cells, expected {len(columns)}", line_no)
        for (header, kind, slot, scale), cell in zip(columns, cells, strict=True):
            value = _parse_number(cell.strip(), where, line_no, header)
            if kind == "candidate":
                if not value.is_integer() or not 0 <= value < 2**53:  # exact in a float, fits an int64
                    raise DataError(
                        where, f"{cell.strip()!r}: expected an integer index from 0 to 2**53 - 1", line_no, header
                    )
                candidates[r] = int(value)
                continue
            values[r, slot] = value * scale
            if kind == "joint" and bounded[slot]:
                _check_limit(poe, slot, values[r, slot], cell.strip(), where, line_no, header, scale)
    rows = np.array([line_no for line_no, _ in data])
    has_candidates = any(c[1] == "candidate" for c in columns)
    chosen = candidates if has_candidates else None
    if role == "joint":
        return Targets(joints=values, poses=None, rows=rows, candidates=chosen)
    q = values[:, 3:]
    norms = np.linalg.norm(q, axis=1)
    bad = np.abs(norms - 1) > QUATERNION_NORM_TOL
    if np.any(bad):
        r = int(np.flatnonzero(bad)[0])
        quaternion = [c[0] for c in kinematic if c[2] >= 3]
        raise DataError(where, f"quaternion norm {norms[r]:.9g} is not 1 (within 1e-6)", int(rows[r]), quaternion)
    poses = np.tile(np.eye(4), (len(values), 1, 1))
    poses[:, :3, :3] = quaternion_to_matrix(q / norms[:, None])
    poses[:, :3, 3] = values[:, :3]
    return Targets(joints=None, poses=poses, rows=rows, candidates=chosen)
