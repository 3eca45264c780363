"""Measurement sets: CSV reading and writing, every rejected input, identification/validation splits."""

from __future__ import annotations

import csv
import math
import os
import re
import stat
from contextlib import AbstractContextManager
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_poe

from pincal import InputError, PoeModel, lie
from pincal.measurements import DataError, MeasurementSet, read_measurements, write_measurements

JOINTS = "q1,q2,q3,q4,q5,q6"


def _tx60_set(n_configurations: int = 20, seed: int = 0, targets: int = 1, orientation: bool = True) -> MeasurementSet:
    """A TX60 set from forward kinematics; each configuration repeated once per target."""
    poe = cached_poe("tx60")
    Q = np.repeat(poe.random_configurations(n_configurations, np.random.default_rng(seed)), targets, axis=0)
    T = poe.forward(Q)
    target_ids = np.tile(np.arange(targets), n_configurations)
    positions = T[:, :3, 3] + 0.01 * target_ids[:, None]  # one reflector point per target
    return MeasurementSet(Q, positions, T[:, :3, :3] if orientation else None, targets=target_ids)


def _csv(tmp_path: Path, lines: list[str], name: str = "data.csv") -> Path:
    """Write the lines to a CSV file in tmp_path."""
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _error(path: Path, line: int | None, column: str | None, problem: str) -> AbstractContextManager[object]:
    """pytest.raises for an InputError naming the file, the line and the column, then the problem (a regex)."""
    where = str(path) + ("" if line is None else f", line {line}") + ("" if column is None else f", column '{column}'")
    return pytest.raises(InputError, match="^" + re.escape(where + ": ") + problem)


def _slider_poe() -> PoeModel:
    """A 3-joint chain: prismatic 'slide' [-0.5, 0.5] m, revolute 'turn' [-90, 90] deg, continuous 'spin'."""
    model = pin.Model()
    big = np.array([1e3])
    offset = pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0]))
    j1 = model.addJoint(0, pin.JointModelPZ(), pin.SE3.Identity(), "slide", big, big, np.array([-0.5]), np.array([0.5]))
    j2 = model.addJoint(j1, pin.JointModelRZ(), offset, "turn", big, big, np.array([-np.pi / 2]), np.array([np.pi / 2]))
    j3 = model.addJoint(j2, pin.JointModelRUBZ(), offset, "spin")
    model.addFrame(pin.Frame("tool", j3, offset, pin.FrameType.OP_FRAME))
    return PoeModel.from_pinocchio(model, "tool")


# A valid file; the tests below break one thing in it. Line numbers: header on 3, rows on 4 and 6.
BASE = [
    "# simulated TX60 data",
    "",
    f"{JOINTS.replace('q3', 'q3[deg]')},x[mm],y[mm],z[mm]",
    "0.1,0.2,10,0.4,0.5,0.6,100,200,300",
    "# a comment between rows",
    "0.2,0.2,20,0.4,0.5,0.6,110,200,300",
]
COLUMNS = BASE[2].split(",")


def _base_with(cell: str, value: str) -> list[str]:
    """BASE with one cell of line 6 replaced."""
    cells = BASE[5].split(",")
    cells[COLUMNS.index(cell)] = value
    return BASE[:5] + [",".join(cells)]


# ---------------------------------------------------------------------- round trips
@pytest.mark.parametrize(
    ("joint_unit", "length_unit", "orientation"),
    [("rad", "m", "quaternion"), ("deg", "mm", "quaternion"), ("rad", "m", "rotvec"), ("deg", "mm", "rotvec")],
)
def test_round_trip(tmp_path, joint_unit, length_unit, orientation):
    """Writing then reading gives the same joints, positions, rotations (1e-12), targets and weights."""
    poe = cached_poe("tx60")
    mset = _tx60_set(30, targets=2)
    mset = MeasurementSet(
        mset.joints, mset.positions, mset.rotations, mset.targets, np.linspace(0.5, 2.0, len(mset)), poe.joint_names
    )
    path = tmp_path / "tx60.csv"
    write_measurements(path, mset, joint_unit=joint_unit, length_unit=length_unit, orientation=orientation)
    back = read_measurements(path, poe)
    assert back.has_orientation and len(back) == len(mset)
    np.testing.assert_allclose(back.joints, mset.joints, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.positions, mset.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.rotations, mset.rotations, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.targets, mset.targets)
    np.testing.assert_array_equal(back.weights, mset.weights)
    assert back.joint_names == poe.joint_names and back.source == str(path)
    np.testing.assert_array_equal(back.rows, np.arange(2, len(mset) + 2))  # header on line 1


def test_written_header_units(tmp_path):
    """The header carries units only when not SI, and target/weight only when not all default."""
    mset = _tx60_set(3)
    path = tmp_path / "a.csv"
    write_measurements(path, mset)
    assert path.read_text().splitlines()[0] == f"{JOINTS},x,y,z,qx,qy,qz,qw"
    write_measurements(path, mset, joint_unit="deg", length_unit="um", orientation="rotvec")
    expected = ",".join(f"q{i}[deg]" for i in range(1, 7)) + ",x[um],y[um],z[um],rx[deg],ry[deg],rz[deg]"
    assert path.read_text().splitlines()[0] == expected
    write_measurements(path, _tx60_set(3, targets=2), orientation=None)
    assert path.read_text().splitlines()[0] == f"{JOINTS},x,y,z,target"


def test_comment_written_before_header(tmp_path):
    """A multi-line comment becomes '# ' lines before the header and the rows keep their line numbers."""
    path = tmp_path / "a.csv"
    write_measurements(path, _tx60_set(4), comment="simulated TX60 data\n\nnoise 0.01 mm")
    lines = path.read_text().splitlines()
    assert lines[:3] == ["# simulated TX60 data", "#", "# noise 0.01 mm"]
    assert lines[3].startswith("q1,")
    np.testing.assert_array_equal(read_measurements(path, cached_poe("tx60")).rows, [5, 6, 7, 8])


def test_quaternions_match_pinocchio(tmp_path):
    """Written quaternions equal pin.Quaternion(R) up to sign, with qw >= 0, also near half turns."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]], dtype=float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.array([np.pi, np.pi - 1e-9, 1e-12, 0.0, 2.0])
    R = lie.exp3(axes * angles[:, None])
    mset = MeasurementSet(np.zeros((5, 6)) + np.arange(5)[:, None] * 0.01, np.zeros((5, 3)), R)
    path = tmp_path / "a.csv"
    write_measurements(path, mset)
    with path.open() as f:
        rows = list(csv.DictReader(f))
    for r, row in zip(R, rows, strict=True):
        q = np.array([float(row[c]) for c in ("qx", "qy", "qz", "qw")])
        ref = pin.Quaternion(r).coeffs()
        assert q[3] >= 0
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-15
        assert abs(np.linalg.norm(q) - 1) < 1e-15


@pytest.mark.parametrize("orientation", ["quaternion", "rotvec"])
def test_round_trip_half_turns(tmp_path, orientation):
    """Rotations at and near pi (and the identity) survive a round trip to 1e-12."""
    axes = np.array([[1, 0, 0], [0, 0, -1], [1, 1, 0], [1, -2, 3]], dtype=float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.array([np.pi, np.pi, np.pi - 1e-10, 0.0])
    R = lie.exp3(axes * angles[:, None])
    mset = MeasurementSet(np.arange(24).reshape(4, 6) * 0.01, np.ones((4, 3)), R)
    path = tmp_path / "a.csv"
    write_measurements(path, mset, joint_unit="deg", orientation=orientation)
    np.testing.assert_allclose(read_measurements(path, cached_poe("tx60")).rotations, R, rtol=0, atol=1e-12)


def test_position_only_file(tmp_path):
    """A file without orientation columns reads as a position-only set, and writes back as one."""
    poe = cached_poe("tx60")
    back = read_measurements(_csv(tmp_path, BASE), poe)
    assert back.rotations is None and not back.has_orientation
    np.testing.assert_allclose(back.positions, [[0.1, 0.2, 0.3], [0.11, 0.2, 0.3]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.joints[:, 2], np.radians([10, 20]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(back.rows, [4, 6])
    np.testing.assert_array_equal(back.targets, [0, 0])
    np.testing.assert_array_equal(back.weights, [1, 1])
    path = tmp_path / "again.csv"
    write_measurements(path, back, length_unit="mm")
    assert path.read_text().splitlines()[0] == f"{JOINTS},x[mm],y[mm],z[mm]"
    np.testing.assert_allclose(read_measurements(path, poe).positions, back.positions, rtol=0, atol=1e-15)


def test_multi_target_file(tmp_path):
    """One configuration on three rows with targets 0, 1, 2 is one configuration and three targets."""
    lines = [f"{JOINTS},x,y,z,target,weight"] + [f"0.1,0.2,0.3,0.4,0.5,0.6,0.{k},0.2,0.3,{k},1" for k in range(3)]
    back = read_measurements(_csv(tmp_path, lines), cached_poe("tx60"))
    np.testing.assert_array_equal(back.targets, [0, 1, 2])
    assert back.n_targets == 3 and back.n_configurations == 1 and len(back) == 3
    np.testing.assert_array_equal(back.configuration_ids, [0, 0, 0])


def test_joint_name_headers_in_any_order(tmp_path):
    """Columns named after the model's joints, shuffled and with units, map to chain order."""
    poe = cached_poe("tx60")
    order = [4, 1, 5, 0, 3, 2]
    header = ",".join(f"{poe.joint_names[i]}[deg]" if i % 2 else poe.joint_names[i] for i in order)
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    cells = [repr(float(np.degrees(q[i]) if i % 2 else q[i])) for i in order]
    back = read_measurements(_csv(tmp_path, [f"x,{header},y,z", f"1,{','.join(cells)},2,3"]), poe)
    np.testing.assert_allclose(back.joints, [q], rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.positions, [[1, 2, 3]])


def test_whitespace_comments_and_units(tmp_path):
    """Whitespace around names and values is stripped; comments and blank lines count in line numbers."""
    lines = [
        "",
        "  # indented comment",
        " q1 , q2,q3,q4,q5,q6 [deg] , x [mm], y[um] ,z , rx[deg],ry,rz ",
        "",
        " 0.1 , 0.2 ,0.3,0.4,0.5, 90 , 1000 , 1e6 ,  1.5, 90, 0, 0",
        "# done",
    ]
    back = read_measurements(_csv(tmp_path, lines), cached_poe("tx60"))
    np.testing.assert_allclose(back.joints, [[0.1, 0.2, 0.3, 0.4, 0.5, np.pi / 2]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.positions, [[1.0, 1.0, 1.5]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.rotations[0], lie.exp3([np.pi / 2, 0, 0]), atol=1e-15)
    np.testing.assert_array_equal(back.rows, [5])


def test_quaternion_is_normalised(tmp_path):
    """A quaternion whose norm is within 1e-6 of 1 is accepted and normalised; order is (qx, qy, qz, qw)."""
    s = math.sqrt(0.5) * (1 + 5e-7)
    lines = [f"{JOINTS},x,y,z,qw,qx,qy,qz", f"0.1,0.2,0.3,0.4,0.5,0.6,1,2,3,{s!r},0,0,{s!r}"]
    back = read_measurements(_csv(tmp_path, lines), cached_poe("tx60"))
    np.testing.assert_allclose(back.rotations[0], lie.exp3([0, 0, np.pi / 2]), atol=1e-15)


def test_target_written_as_float_is_accepted(tmp_path):
    """A target written as '2.0' (as a spreadsheet may) is reflector "2"."""
    lines = [f"{JOINTS},x,y,z,target", "0.1,0.2,0.3,0.4,0.5,0.6,1,2,3,2.0"]
    back = read_measurements(_csv(tmp_path, lines), cached_poe("tx60"))
    assert back.target_labels == ("2",)
    np.testing.assert_array_equal(back.targets, [0])


@pytest.mark.parametrize(
    ("cells", "labels"),
    [
        (["1", "2", "3"], ("1", "2", "3")),
        (["7", "100001", "3"], ("3", "7", "100001")),
        (["SMR1", "SMR10", "SMR2"], ("SMR1", "SMR2", "SMR10")),
    ],
)
def test_targets_are_labels_kept_as_given(tmp_path, cells, labels):
    """Reflector ids are labels (1-based, gaps, names), in natural order, and written back as given."""
    rows = [f"0.1,0.2,0.3,0.4,0.5,0.6,{k},2,3,{c}" for k, c in enumerate(cells)]
    path = _csv(tmp_path, [f"{JOINTS},x,y,z,target", *rows])
    back = read_measurements(path, cached_poe("tx60"))
    assert back.target_labels == labels and back.n_targets == 3
    assert [back.target_labels[t] for t in back.targets] == cells
    write_measurements(tmp_path / "again.csv", back)
    again = read_measurements(tmp_path / "again.csv", cached_poe("tx60"))
    assert again.target_labels == labels
    np.testing.assert_array_equal(again.targets, back.targets)


def test_joint_values_just_beyond_limits_are_accepted_with_a_warning(tmp_path):
    """A value beyond a limit by <= 2 % of the range is read and named in warnings; check_limits=False skips."""
    lines = [f"{JOINTS},x,y,z", "3.2,0.2,0.3,0.4,0.5,0.6,1,2,3", "0.1,0.2,0.3,0.4,0.5,0.6,1,2,3"]
    path = _csv(tmp_path, lines)
    back = read_measurements(path, cached_poe("tx60"))
    assert back.joints[0, 0] == 3.2
    (warning,) = back.warnings
    assert warning.code == "joints-beyond-limits" and "line 2, joint 'joint_1'" in warning.evidence
    far = _csv(tmp_path, [f"{JOINTS},x,y,z", "4.5,0.2,0.3,0.4,0.5,0.6,1,2,3"])
    with pytest.raises(DataError, match="a unit error"):
        read_measurements(far, cached_poe("tx60"))
    assert read_measurements(far, cached_poe("tx60"), check_limits=False).warnings == ()


def test_joint_limits_tolerance(tmp_path):
    """A joint value within 1e-9 of its limit is accepted; continuous joints have no limits to check."""
    poe = cached_poe("tx60")
    upper = float(poe.upper[1]) + 5e-10
    lines = [f"{JOINTS},x,y,z", f"0,{upper!r},0,0,0,0,1,2,3"]
    assert read_measurements(_csv(tmp_path, lines), poe).joints[0, 1] == upper
    slider = _slider_poe()
    back = read_measurements(_csv(tmp_path, ["q1[mm],q2[deg],q3,x,y,z", "-500,90,10,1,2,3"], "s.csv"), slider)
    np.testing.assert_allclose(back.joints, [[-0.5, np.pi / 2, 10.0]], rtol=0, atol=1e-15)


def test_prismatic_joint_units(tmp_path):
    """Prismatic joints read in m/mm/um and are written in the length unit."""
    slider = _slider_poe()
    back = read_measurements(_csv(tmp_path, ["slide[um],turn,spin[deg],x,y,z", "250000,0.5,720,1,2,3"]), slider)
    np.testing.assert_allclose(back.joints, [[0.25, 0.5, 4 * np.pi]], rtol=0, atol=1e-15)
    path = tmp_path / "out.csv"
    write_measurements(path, back, joint_unit="deg", length_unit="mm", joint_kinds=slider.joint_kinds)
    assert path.read_text().splitlines()[0] == "q1[mm],q2[deg],q3[deg],x[mm],y[mm],z[mm]"
    np.testing.assert_allclose(read_measurements(path, slider).joints, back.joints, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------- rejected files
def test_missing_file(tmp_path):
    """A file that does not exist is named in the error."""
    with _error(tmp_path / "nope.csv", None, None, "no such file"):
        read_measurements(tmp_path / "nope.csv", cached_poe("tx60"))


def test_directory_instead_of_file(tmp_path):
    """A directory given as the file is rejected by name."""
    with _error(tmp_path, None, None, "is a directory"):
        read_measurements(tmp_path, cached_poe("tx60"))


def test_not_utf8(tmp_path):
    """A file that is not UTF-8 text names the line of the first bad byte."""
    path = tmp_path / "data.csv"
    path.write_bytes("\n".join(BASE).encode() + b"\n0.3,0.2,\xe9,0.4,0.5,0.6,1,2,3\n")
    with pytest.raises(DataError, match=re.escape(f"{path}, line 7: not UTF-8 text (byte 0xe9")) as info:
        read_measurements(path, cached_poe("tx60"))
    assert info.value.line == 7 and info.value.path == str(path)


@pytest.mark.parametrize("lines", [[], ["# only a comment", "", "  "]], ids=["empty", "comments only"])
def test_no_header(tmp_path, lines):
    """An empty file, or one holding only comments and blank lines, has no header."""
    path = tmp_path / "data.csv"
    path.write_text("\n".join(lines))
    with _error(path, None, None, "no header row"):
        read_measurements(path, cached_poe("tx60"))


def test_header_without_rows(tmp_path):
    """A header followed only by comments is an empty data set, reported at the header's line."""
    path = _csv(tmp_path, BASE[:3] + ["# nothing measured"])
    with _error(path, 3, None, "the header has no data rows"):
        read_measurements(path, cached_poe("tx60"))


@pytest.mark.parametrize(
    ("header", "column", "problem"),
    [
        (f"{JOINTS},x,y", "z", "required column missing; a file needs x, y, z"),
        (f"{JOINTS},x,y,z,temperature", "temperature", r"unknown column; accepted columns: q1\.\.q6 or joint_1, "),
        (f"{JOINTS},x,y,z,q0", "q0", "unknown column"),
        (f"{JOINTS},X,y,z", "X", "unknown column"),  # names are case-sensitive
        ("q1;q2;q3;q4;q5;q6;x;y;z", "q1;q2;q3;q4;q5;q6;x;y;z", r"unknown column \(columns must be separated by commas"),
        (f"{JOINTS},x,y,z,x[mm]", "x[mm]", "duplicate column, also given as 'x'"),
        (f"{JOINTS},q2[deg],x,y,z", "q2[deg]", "duplicate column, also given as 'q2'"),
        (f"q1,{JOINTS[3:].replace('q2', 'joint_2')},x,y,z", "joint_2", r"joint columns mix the q1\.\.qn style"),
        (f"{JOINTS},x,y,z,qx,qy,qz", "qw", "column missing: give all of qx, qy, qz, qw or none"),
        (f"{JOINTS},x,y,z,rx,rz", "ry", "column missing: give all of rx, ry, rz or none"),
        (f"{JOINTS},x,y,z,,", None, "header cell 10 is empty"),
        (f"{JOINTS.replace('q1', 'q1[mm]')},x,y,z", "q1[mm]", "length unit 'mm' on revolute joint 'joint_1'; expected"),
        (f"{JOINTS.replace('q1', 'q1[grad]')},x,y,z", "q1[grad]", "unknown unit 'grad'; expected one of rad, deg"),
        (f"{JOINTS},x[deg],y,z", "x[deg]", "angle unit 'deg' on a position; expected one of m, mm, um"),
        (f"{JOINTS},x,y,z,rx[m],ry,rz", "rx[m]", "length unit 'm' on a rotation vector; expected one of rad, deg"),
        (f"{JOINTS},x,y,z,qx[rad],qy,qz,qw", "qx[rad]", "a quaternion column takes no unit"),
        (f"{JOINTS},x,y,z,target[mm]", "target[mm]", "a target column takes no unit"),
        (f"{JOINTS},x,y,z,weight[m]", "weight[m]", "a weight column takes no unit"),
    ],
)
def test_bad_header_column(tmp_path, header, column, problem):
    """Each header problem names the file, the header's line (3) and the column."""
    path = _csv(tmp_path, ["# comment", "", header, "1,2,3"])
    with _error(path, 3, column, problem):
        read_measurements(path, cached_poe("tx60"))


def test_both_orientations(tmp_path):
    """A quaternion and a rotation vector at once is an error naming both groups."""
    path = _csv(tmp_path, ["", f"{JOINTS},x,y,z,qx,qy,qz,qw,rx,ry,rz", "1"])
    with pytest.raises(InputError, match=re.escape(f"{path}, line 2, columns 'qx', 'rx': both a quaternion")):
        read_measurements(path, cached_poe("tx60"))


@pytest.mark.parametrize(
    ("joints", "found"),
    [
        ("q1,q2,q3,q4,q5", r"found 5 \(missing: q6\)"),
        (f"{JOINTS},q7", r"found 7 \(not joints of the 6-joint chain: q7\)"),
        ("joint_1,joint_2,joint_4,joint_5,joint_6", r"found 5 \(missing: joint_3\)"),
        ("q1,q2,q3,q4,q5,q7", r"found 6 \(missing: q6; not joints of the 6-joint chain: q7\)"),
        ("", "found 0"),
    ],
)
def test_wrong_joint_count(tmp_path, joints, found):
    """A header with the wrong joint columns says how many are expected, in which names, and what it found."""
    path = _csv(tmp_path, ["# c", ",".join(filter(None, [joints, "x", "y", "z"])), "1"])
    with _error(path, 2, None, r"expected 6 joint columns q1\.\.q6 or joint_1, \.\.\., joint_6, " + found):
        read_measurements(path, cached_poe("tx60"))


@pytest.mark.parametrize(
    ("column", "value", "problem"),
    [
        ("q3[deg]", "abc", "'abc' is not a number"),
        ("x[mm]", "", "empty cell, expected a number"),
        ("q2", "1_0", "'1_0' is not a number"),
        ("q1", "nan", "'nan' is not a finite number"),
        ("y[mm]", "inf", "'inf' is not a finite number"),
        ("z[mm]", "-Infinity", "'-Infinity' is not a finite number"),
        ("q3[deg]", "150", r"150 deg is outside the limits \[-142\.5, 142\.5\] deg of joint 'joint_3'"),
        ("q1", "3.3", r"3\.3 rad is outside the limits \[-3\.14159, 3\.14159\] rad of joint 'joint_1' by more than 2%"),
        ("q5", "-2.3", r"-2\.3 rad is outside the limits \[-2\.13803, 2\.31256\] rad of joint 'joint_5' by more"),
    ],
)
def test_bad_cell(tmp_path, column, value, problem):
    """A bad value names the file, its line (6, after a comment line) and its column."""
    path = _csv(tmp_path, _base_with(column, value))
    with _error(path, 6, column, problem):
        read_measurements(path, cached_poe("tx60"))


@pytest.mark.parametrize(
    ("header", "value", "column", "problem"),
    [
        ("q1[mm]", "600", "q1[mm]", r"600 mm is outside the limits \[-500, 500\] mm of joint 'slide'"),
        ("q1[deg]", "0", "q1[deg]", "angle unit 'deg' on prismatic joint 'slide'; expected one of m, mm, um"),
    ],
)
def test_bad_prismatic_column(tmp_path, header, value, column, problem):
    """Prismatic joints take length units and report their limits in the column's unit."""
    path = _csv(tmp_path, [f"{header},q2,q3,x,y,z", "0,0,0,1,2,3", f"{value},0.1,0,1,2,3"])
    with _error(path, 1 if "unit" in problem else 3, column, problem):
        read_measurements(path, _slider_poe())


@pytest.mark.parametrize("cells", [BASE[5].rsplit(",", 1)[0], BASE[5] + ",7"], ids=["too few", "too many"])
def test_wrong_cell_count(tmp_path, cells):
    """A row with the wrong number of cells names its line and the header's."""
    path = _csv(tmp_path, BASE[:5] + [cells])
    n = len(cells.split(","))
    with _error(path, 6, None, re.escape(f"{n} cells, expected 9 (one per column of the header on line 3)")):
        read_measurements(path, cached_poe("tx60"))


def test_duplicate_rows(tmp_path):
    """Two rows with the same values after parsing ('10' and '1e1') name both lines."""
    duplicate = BASE[3].replace(",10,", ",1e1,").replace("100", "100.000")
    path = _csv(tmp_path, BASE + [duplicate])
    with _error(path, 7, None, "duplicate row: every value equals those of line 4"):
        read_measurements(path, cached_poe("tx60"))


def test_same_configuration_other_target_is_not_duplicate(tmp_path):
    """Rows differing only by target are two reflectors, not duplicates."""
    lines = [f"{JOINTS},x,y,z,target", "0,0,0,0,0,0,1,2,3,0", "0,0,0,0,0,0,1,2,3,1"]
    assert read_measurements(_csv(tmp_path, lines), cached_poe("tx60")).n_configurations == 1


def test_quaternion_not_unit(tmp_path):
    """A quaternion whose norm is off by more than 1e-6 names the line and the four columns."""
    lines = [f"{JOINTS},x,y,z,qx,qy,qz,qw", "0,0,0,0,0,0,1,2,3,0,0,0,1", "# c", "0,0,0,0,0,0,1,2,3,0,0,0,1.00001"]
    path = _csv(tmp_path, lines)
    where = f"{path}, line 4, columns 'qx', 'qy', 'qz', 'qw': quaternion norm 1.00001 differs from 1 by more than 1e-06"
    with pytest.raises(InputError, match=re.escape(where)):
        read_measurements(path, cached_poe("tx60"))


@pytest.mark.parametrize(
    ("column", "value", "problem"),
    [
        ("target", "1.5", "'1.5': expected a reflector label, an integer or a name"),
        ("target", "SMR 1", "'SMR 1': expected a reflector label, an integer or a name"),
        ("target", "", "empty cell, expected a reflector label"),
        ("weight", "0", "'0': expected a positive weight"),
        ("weight", "-2.5", "'-2.5': expected a positive weight"),
        ("weight", "heavy", "'heavy' is not a number"),
        ("weight", "nan", "'nan' is not a finite number"),
    ],
)
def test_bad_target_or_weight(tmp_path, column, value, problem):
    """Targets must be labels (integers or names) and weights positive numbers; the error names line and column."""
    cells = {"target": "1", "weight": "1"} | {column: value}
    bad_row = f"0,0,0,0,0,0,1,2,3,{cells['weight']},{cells['target']}"
    path = _csv(tmp_path, [f"{JOINTS},x,y,z,weight,target", "0,0,0,0,0,0,1,2,3,1,0", bad_row])
    with _error(path, 3, column, re.escape(problem)):
        read_measurements(path, cached_poe("tx60"))


# ---------------------------------------------------------------------- writing
def test_writer_rejects_bad_options(tmp_path):
    """Unknown units, orientations or joint kinds raise InputError and write nothing."""
    mset = _tx60_set(2)
    for kwargs, problem in [
        ({"joint_unit": "grad"}, "joint_unit 'grad': expected one of rad, deg"),
        ({"length_unit": "cm"}, "length_unit 'cm': expected one of m, mm, um"),
        ({"orientation": "euler"}, "orientation 'euler': expected 'quaternion', 'rotvec' or None"),
        ({"joint_kinds": ["revolute"]}, "joint_kinds ('revolute',): expected 6 of 'revolute', 'prismatic'"),
    ]:
        with pytest.raises(InputError, match=re.escape(problem)):
            write_measurements(tmp_path / "a.csv", mset, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_writer_missing_folder_leaves_nothing(tmp_path):
    """Writing into a folder that does not exist raises InputError and creates nothing."""
    path = tmp_path / "missing" / "a.csv"
    with pytest.raises(InputError, match=re.escape(f"{path}: cannot write, the folder")):
        write_measurements(path, _tx60_set(2))
    assert list(tmp_path.iterdir()) == []


def test_writer_replaces_whole_file(tmp_path):
    """Writing over a longer file replaces it whole, keeps its permissions and leaves no temporary file."""
    path = tmp_path / "a.csv"
    write_measurements(path, _tx60_set(50))
    path.chmod(0o640)
    write_measurements(path, _tx60_set(3, seed=1))
    assert len(read_measurements(path, cached_poe("tx60"))) == 3
    assert len(path.read_text().splitlines()) == 4
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv"]


def test_writer_new_file_mode_follows_umask(tmp_path):
    """A new file gets the usual permissions (0o666 minus the umask), not the temporary file's 0o600."""
    umask = os.umask(0o022)
    try:
        write_measurements(tmp_path / "a.csv", _tx60_set(2))
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "a.csv").stat().st_mode) == 0o644


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_writer_failure_keeps_old_file(tmp_path, monkeypatch, failing):
    """A failure while writing or renaming leaves the old file intact and no temporary file behind."""
    path = tmp_path / "a.csv"
    write_measurements(path, _tx60_set(5))
    before = path.read_bytes()

    def fail(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, failing, fail)
    with pytest.raises(InputError, match=re.escape(f"{path}: cannot write: No space left on device")):
        write_measurements(path, _tx60_set(8, seed=3))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv"]


# ---------------------------------------------------------------------- the MeasurementSet itself
def test_set_validation():
    """Non-integer numeric targets, indices outside the labels and non-finite values are rejected clearly."""
    Q, p = np.zeros((2, 6)), np.zeros((2, 3))
    with pytest.raises(InputError, match="numeric targets must be integers"):
        MeasurementSet(Q, p, targets=[0.5, 1.0])
    with pytest.raises(InputError, match="row 1: target index 2 outside the 2 target_labels"):
        MeasurementSet(Q, p, targets=[0, 2], target_labels=("a", "b"))
    assert MeasurementSet(Q, p, targets=[3, -1]).target_labels == ("-1", "3")
    with pytest.raises(InputError, match="joints must be finite; row 1"):
        MeasurementSet(np.array([[0.0] * 6, [np.nan] * 6]), p)
    with pytest.raises(InputError, match="positions must be finite; row 0"):
        MeasurementSet(Q, np.array([[np.inf, 0, 0], [0, 0, 0]]))


def test_empty_subset():
    """subset([]) gives an empty set instead of an indexing error."""
    empty = _tx60_set(3).subset([])
    assert len(empty) == 0 and empty.rotations.shape == (0, 3, 3)


# ---------------------------------------------------------------------- splits
def test_default_split_sizes():
    """160 configurations split 110/50 by default, as in the paper."""
    mset = _tx60_set(160)
    identification, validation = mset.split()
    assert (len(identification), len(validation)) == (110, 50)
    assert mset.n_configurations == 160


def test_split_is_seeded():
    """The same seed gives the same split, another seed another one."""
    mset = _tx60_set(40)
    a, b, c = mset.split(seed=3), mset.split(seed=3), mset.split(seed=4)
    np.testing.assert_array_equal(a[0].rows, b[0].rows)
    assert not np.array_equal(a[0].rows, c[0].rows)


def test_split_partitions_rows():
    """Identification and validation rows are disjoint, in file order, and together all rows."""
    mset = _tx60_set(30, targets=2)
    identification, validation = mset.split(n_identification=20, seed=7)
    assert set(identification.rows).isdisjoint(validation.rows)
    assert sorted([*identification.rows, *validation.rows]) == list(mset.rows)
    assert list(identification.rows) == sorted(identification.rows)


def test_split_keeps_configurations_together():
    """All rows of one configuration (one per reflector) fall on the same side; sizes count configurations."""
    mset = _tx60_set(160, targets=3)
    rng = np.random.default_rng(0)
    mset = mset.subset(rng.permutation(len(mset)))  # rows of one configuration need not be adjacent
    identification, validation = mset.split()
    assert (identification.n_configurations, validation.n_configurations) == (110, 50)
    assert (len(identification), len(validation)) == (330, 150)
    sides = [{tuple(q) for q in s.joints.tolist()} for s in (identification, validation)]
    assert sides[0].isdisjoint(sides[1])


@pytest.mark.parametrize("n", [0, 10, -1, 2.5, True])
def test_split_rejects_bad_size(n):
    """n_identification must be an integer in [1, n_configurations - 1]."""
    with pytest.raises(InputError, match=r"expected an integer number of configurations in \[1, 9\]"):
        _tx60_set(10).split(n_identification=n)


def test_split_needs_two_configurations():
    """A set of one configuration (on several rows) cannot be split."""
    with pytest.raises(InputError, match="at least 2 configurations; the set has 1 in 3 rows"):
        _tx60_set(1, targets=3).split()


def test_random_splits_are_distinct():
    """random_splits gives k distinct seeded splits, split i being split(seed + i) for a large set."""
    mset = _tx60_set(160)
    splits = mset.random_splits(5, seed=10)
    assert len({tuple(s[0].rows) for s in splits}) == 5
    for i, (identification, validation) in enumerate(splits):
        assert (len(identification), len(validation)) == (110, 50)
        np.testing.assert_array_equal(identification.rows, mset.split(seed=10 + i)[0].rows)


def test_random_splits_small_set():
    """With few configurations every possible split can be drawn once; asking for more is an error."""
    mset = _tx60_set(4)
    splits = mset.random_splits(6, n_identification=2)  # comb(4, 2) = 6
    assert len({tuple(s[0].rows) for s in splits}) == 6
    with pytest.raises(InputError, match="only 6 distinct splits"):
        mset.random_splits(7, n_identification=2)
    with pytest.raises(InputError, match="positive integer"):
        mset.random_splits(0)


@pytest.mark.parametrize(
    "matrix",
    [np.zeros((3, 3)), 2.0 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.random.default_rng(0).normal(size=(3, 3))],
    ids=["zero", "scaled", "reflection", "random"],
)
def test_measurement_set_refuses_matrices_that_are_not_rotations(matrix):
    """Zero, scaled, reflected and random 3x3 matrices are refused as orientations, naming the matrix."""
    rotations = np.repeat(np.eye(3)[None], 4, axis=0)
    rotations[2] = matrix
    with pytest.raises(InputError, match=r"matrix 2 is not a rotation"):
        MeasurementSet(np.zeros((4, 6)), np.zeros((4, 3)), rotations)


def test_rotations_within_the_tolerance_are_accepted():
    """A rotation perturbed by 1e-9 (rounding in a file) is accepted."""
    rotations = np.repeat(np.eye(3)[None], 2, axis=0) + 1e-9
    assert MeasurementSet(np.zeros((2, 6)), np.zeros((2, 3)), rotations).has_orientation


def test_rows_of_another_robot_are_refused(tx60):
    """Rows naming other joints than the chain's are refused by the calibration problem."""
    from pincal.identification.residuals import CalibrationProblem
    from pincal.kinematics.error_model import make_error_model

    names = ("shoulder_pan_joint", "a", "b", "c", "d", "e")
    rows = MeasurementSet(np.zeros((20, 6)), np.zeros((20, 3)), joint_names=names, source="ur5.csv")
    with pytest.raises(InputError, match=r"ur5.csv: joints \['shoulder_pan_joint'"):
        CalibrationProblem(make_error_model("poe42", tx60), rows)
