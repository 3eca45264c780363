"""One configurations file: the joint values a robot is to take, and the targets of a compensation.

The same CSV connects the commands: ``pincal select-poses`` writes it; ``select-poses
--candidates``, ``simulate --configurations`` and ``compensate --targets`` read it, and so they
read every file pincal writes that holds joints (a measurement file, a result folder's
``identification.csv``, the output of ``compensate``). It follows the rules of every pincal CSV
file (:mod:`pincal.measurements.csv_format`): ``#`` lines are comments, blank lines are skipped,
the first other line is the header, a bracket suffix gives the unit (``q1[deg]``, ``q3[mm]`` for
a prismatic joint; none means SI), columns come in any order, joint values lie inside the limits
(within 1e-9). Columns:

- one per joint, ``q1..qn`` or the joint names (all of them);
- optionally ``candidate``: an integer, the row's index in the candidate set it was selected
  from (written by ``select-poses``; read back, it is kept, never used for the kinematics);
- the other columns pincal writes (:data:`IGNORED_COLUMNS`: a measurement file's tool pose,
  ``target`` and ``weight``; compensate's ``converged``, ``status``, residuals): read past, and
  named in :attr:`Targets.ignored` so that the commands can say so. Any other column is an error.

A targets file (:func:`read_targets`, for ``compensate``) is a configurations file, or holds
tool poses: ``x, y, z`` (a length unit) and the unit quaternion ``qx, qy, qz, qw`` or the
rotation vector ``rx, ry, rz`` (an angle unit). A targets file with a full pose *and* joint
columns (a measurement file: the joints the robot stood at when it reached the pose) has pose
targets, and its joints are where the inverse kinematics starts (:attr:`Targets.start`). Any
problem is a :class:`~pincal.measurements.csv_format.DataError` naming the file, line and column.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.measurements.csv_format import (
    ANGLE_UNITS,
    COLUMN_PATTERN,
    LENGTH_UNITS,
    POSITION_COLUMNS,
    QUATERNION_COLUMNS,
    QUATERNION_NORM_TOL,
    ROTVEC_COLUMNS,
    DataError,
    bounded_joints,
    check_limit,
    content_lines,
    csv_cells,
    index_names,
    parse_number,
    quaternion_to_matrix,
    read_csv_lines,
)

#: The optional column that names each row's index in the candidate set it was selected from.
CANDIDATE_COLUMN = "candidate"

#: Columns of other pincal files that a configurations or targets file may hold; they are not
#: used (their cells are not read) and :attr:`Targets.ignored` names them: a measurement
#: file's reflector label and row weight, the per-target results ``pincal compensate`` writes.
IGNORED_COLUMNS = (
    "target",
    "weight",
    "converged",
    "outside_limits",
    "residual_position",
    "residual_angle",
    "uncompensated_position_error",
    "uncompensated_angle_error",
    "status",
)


@dataclass(frozen=True)
class Targets:
    """Targets read from a CSV file: either joint values or tool poses (the other is None).

    Attributes:
        joints: ``(N, n)`` program joint values [rad or m], or None.
        poses: ``(N, 4, 4)`` tool poses in the base frame [m], or None.
        rows: ``(N,)`` line number of each row in the file.
        candidates: ``(N,)`` the ``candidate`` column (index in a candidate set), or None.
        start: ``(N, n)`` joints where the inverse kinematics of pose targets starts (the
            joint columns of a file that also has a full pose) [rad or m], or None.
        ignored: the header cells of the columns that were read past (pose columns of a
            configurations file, :data:`IGNORED_COLUMNS`), in file order.
    """

    joints: Array | None
    poses: Array | None
    rows: np.ndarray
    candidates: np.ndarray | None = None
    start: Array | None = None
    ignored: tuple[str, ...] = ()

    @property
    def values(self) -> Array:
        """What :func:`~pincal.output.compensation.compensate` takes: the joints or the poses."""
        return self.joints if self.joints is not None else self.poses  # type: ignore[return-value]


def read_targets(path: str | os.PathLike[str], poe: PoeModel) -> Targets:
    """Read a targets CSV: joint columns, or a tool pose (``x, y, z`` and ``qx, qy, qz, qw`` or ``rx, ry, rz``).

    A file with a full pose and joint columns (a measurement file) gives pose targets whose
    inverse kinematics starts at its joints (:attr:`Targets.start`, not checked against the
    limits: they are only a start); without a full pose, the joints are the targets and pose
    columns such as a position-only file's ``x, y, z`` are ignored. Joint targets must lie
    inside the limits (within 1e-9); quaternions must have norm 1 within 1e-6 (they are
    normalised). The ``candidate`` column is kept, :data:`IGNORED_COLUMNS` are read past.

    Raises:
        DataError: one line naming the file, the line and the column of the first problem.
    """
    return _read(path, poe, poses_allowed=True)


def read_configurations(path: str | os.PathLike[str], poe: PoeModel) -> Targets:
    """Read a configurations CSV: its joint columns (``joints``), the ``candidate`` column if any.

    Pose columns (a measurement file's) and :data:`IGNORED_COLUMNS` are read past and named in
    :attr:`Targets.ignored`; ``poses`` is None.

    Raises:
        DataError: no joint columns, an unknown column, or any problem :func:`read_targets` reports.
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


@dataclass(frozen=True)
class _Column:
    header: str  # as written
    role: str  # "joint", "position", "quaternion", "rotvec", "candidate" or "ignored"
    slot: int
    scale: float


def _column(where: str, line: int, k: int, header: str, poe: PoeModel, expected: str) -> _Column:
    """What header cell ``k`` holds, checked: its role, slot and the SI size of its unit."""
    m = COLUMN_PATTERN.fullmatch(header)
    name, unit = (m["name"], m["unit"]) if m else (header, None)
    joint_labels = index_names(poe.n_joints)
    units: dict[str, float]
    if name in joint_labels or name in poe.joint_names:
        slot = joint_labels.index(name) if name in joint_labels else poe.joint_names.index(name)
        role, units = "joint", LENGTH_UNITS if poe.joint_kinds[slot] == PRISMATIC else ANGLE_UNITS
    elif name in POSITION_COLUMNS:
        role, slot, units = "position", POSITION_COLUMNS.index(name), LENGTH_UNITS
    elif name in QUATERNION_COLUMNS:
        role, slot, units = "quaternion", QUATERNION_COLUMNS.index(name), {}
    elif name in ROTVEC_COLUMNS:
        role, slot, units = "rotvec", ROTVEC_COLUMNS.index(name), ANGLE_UNITS
    elif name == CANDIDATE_COLUMN:
        role, slot, units = "candidate", 0, {}
    elif name in IGNORED_COLUMNS:
        return _Column(header, "ignored", k, 1.0)  # its unit is not checked: its cells are not read
    else:
        raise DataError(where, f"unknown column (header cell {k}); expected {expected}", line, header)
    if unit is not None and unit not in units:
        accepted = ", ".join(units) if units else f"none ({name} takes no unit)"
        raise DataError(where, f"unit {unit!r}; expected {accepted}", line, header)
    return _Column(header, role, slot, 1.0 if unit is None else units[unit])


def _read(path: str | os.PathLike[str], poe: PoeModel, poses_allowed: bool) -> Targets:
    where = str(path)
    numbered = content_lines(read_csv_lines(where))
    needed = f"joint columns {', '.join(index_names(poe.n_joints))} (or the joint names)"
    if poses_allowed:
        position, quaternion, rotvec = (", ".join(c) for c in (POSITION_COLUMNS, QUATERNION_COLUMNS, ROTVEC_COLUMNS))
        needed += f" or a tool pose: {position} with {quaternion} or {rotvec}"
    expected = f"{needed}, optionally {CANDIDATE_COLUMN!r}; read past: the other columns pincal writes "
    pose_columns = POSITION_COLUMNS + QUATERNION_COLUMNS + ROTVEC_COLUMNS
    expected += f"({', '.join((() if poses_allowed else pose_columns) + IGNORED_COLUMNS)})"
    if not numbered:
        raise DataError(where, f"no header row; expected {expected}")
    header_line, header_text = numbered[0]
    cells = [c.strip() for c in csv_cells(where, header_line, header_text)]
    columns = [_column(where, header_line, k, cell, poe, expected) for k, cell in enumerate(cells, start=1)]
    for k, c in enumerate(columns):
        if c.role != "ignored" and any(d.role == c.role and d.slot == c.slot for d in columns[:k]):
            raise DataError(where, "duplicate column", header_line, c.header)
    present = {role: sum(c.role == role for c in columns) for role in ("joint", "position", "quaternion", "rotvec")}
    if present["quaternion"] and present["rotvec"]:
        raise DataError(where, "both a quaternion and a rotation vector; give one orientation", header_line)
    for role, names in (("quaternion", QUATERNION_COLUMNS), ("rotvec", ROTVEC_COLUMNS)):
        if 0 < present[role] < len(names):
            raise DataError(where, f"give all of {', '.join(names)} or none of them", header_line)
    has_joints = present["joint"] == poe.n_joints
    if 0 < present["joint"] < poe.n_joints:
        given = ", ".join(c.header for c in columns if c.role == "joint")
        raise DataError(where, f"joint columns {given}: expected all {poe.n_joints} {needed}", header_line)
    full_pose = present["position"] == 3 and (present["quaternion"] or present["rotvec"]) > 0
    pose_targets = poses_allowed and full_pose
    if not pose_targets and not has_joints:
        given = ", ".join(c.header for c in columns)
        raise DataError(where, f"columns {given}: expected {needed}", header_line)
    pose_roles = ("position", "quaternion", "rotvec")
    read_roles = {"joint", "candidate"} | (set(pose_roles) if pose_targets else set())
    ignored = tuple(c.header for c in columns if c.role not in read_roles)

    data = numbered[1:]
    if not data:
        raise DataError(where, "the header has no data rows after it", header_line)
    joints = np.empty((len(data), poe.n_joints))
    pose = np.zeros((len(data), 7))  # x, y, z, then the quaternion or the rotation vector
    candidates = np.zeros(len(data), dtype=int)
    bounded = bounded_joints(poe)
    check_limits = not pose_targets  # start joints are only a start
    for r, (line_no, text) in enumerate(data):
        row = csv_cells(where, line_no, text)
        if len(row) != len(columns):
            raise DataError(where, f"{len(row)} cells, expected {len(columns)}", line_no)
        for c, cell in zip(columns, row, strict=True):
            if c.role not in read_roles:
                continue
            value = parse_number(cell.strip(), where, line_no, c.header)
            if c.role == "candidate":
                if not value.is_integer() or not 0 <= value < 2**53:  # exact in a float, fits an int64
                    raise DataError(
                        where, f"{cell.strip()!r}: expected an integer index from 0 to 2**53 - 1", line_no, c.header
                    )
                candidates[r] = int(value)
            elif c.role == "joint":
                joints[r, c.slot] = value * c.scale
                if check_limits and bounded[c.slot]:
                    check_limit(poe, c.slot, joints[r, c.slot], cell.strip(), where, line_no, c.header, c.scale)
            else:
                pose[r, c.slot + (0 if c.role == "position" else 3)] = value * c.scale
    rows = np.array([line_no for line_no, _ in data])
    chosen = candidates if any(c.role == "candidate" for c in columns) else None
    if not pose_targets:
        return Targets(joints=joints, poses=None, rows=rows, candidates=chosen, ignored=ignored)
    if present["quaternion"]:
        q = pose[:, 3:]
        norms = np.linalg.norm(q, axis=1)
        bad = np.abs(norms - 1) > QUATERNION_NORM_TOL
        if np.any(bad):
            r = int(np.flatnonzero(bad)[0])
            headers = [c.header for c in columns if c.role == "quaternion"]
            raise DataError(where, f"quaternion norm {norms[r]:.9g} is not 1 (within 1e-6)", int(rows[r]), headers)
        rotations = quaternion_to_matrix(q / norms[:, None])
    else:
        rotations = lie.exp3(pose[:, 3:6])
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    poses[:, :3, :3] = rotations
    poses[:, :3, 3] = pose[:, :3]
    start = joints if has_joints else None
    return Targets(joints=None, poses=poses, rows=rows, candidates=chosen, start=start, ignored=ignored)
