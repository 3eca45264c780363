"""DH and modified DH (Hayati's beta) tables: rebuilt from their files, they reproduce the TX60's calibrated model."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import cached_poe

from pincal import InputError, PoeModel, load_urdf
from pincal.cli import main
from pincal.kinematics.error_model import make_error_model
from pincal.output.dh import dh_table
from pincal.output.dh_files import read_dh_table, write_dh_table
from pincal.output.result_files import load_calibration


def rot(axis: str, angle: float) -> np.ndarray:
    """4x4 rotation about a coordinate axis, written out (not pincal's)."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    T = np.eye(4)
    T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
    return T


def move(axis: str, length: float) -> np.ndarray:
    """4x4 translation along a coordinate axis."""
    T = np.eye(4)
    T["xyz".index(axis), 3] = length
    return T


def pose(x, y, z, roll, pitch, yaw) -> np.ndarray:
    """4x4 of xyz and URDF rpy, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    T = rot("z", yaw) @ rot("y", pitch) @ rot("x", roll)
    T[:3, 3] = x, y, z
    return T


def read_file(path: Path) -> tuple[str, np.ndarray, list[dict], np.ndarray]:
    """(convention, base, rows, tool) read with the csv / yaml modules alone."""
    if path.suffix == ".csv":
        lines = [line for line in path.read_text().splitlines() if not line.startswith("#")]
        table = list(csv.DictReader(lines))
        convention = table[0]["convention"]
        keys = ("x[m]", "y[m]", "z[m]", "roll[rad]", "pitch[rad]", "yaw[rad]")
        base, tool = (pose(*(float(r[k]) for k in keys)) for r in (table[0], table[-1]))
        names = ("a", "alpha", "d", "theta_offset", "beta")
        units = ("[m]", "[rad]", "[m]", "[rad]", "[rad]")
        rows = [{n: float(r[n + u]) for n, u in zip(names, units, strict=True)} for r in table[1:-1]]
        return convention, base, rows, tool
    data = yaml.safe_load(path.read_text())
    fields = ("x", "y", "z", "roll", "pitch", "yaw")
    return (
        data["convention"],
        pose(*(data["base"][k] for k in fields)),
        data["joints"],
        pose(*(data["tool"][k] for k in fields)),
    )


def table_forward(path: Path, Q: np.ndarray) -> np.ndarray:
    """Tool poses rebuilt from a table file by the formulas of its convention (docs/reference/csv-formats.md)."""
    convention, base, rows, tool = read_file(path)
    out = np.empty((len(Q), 4, 4))
    for k, q in enumerate(Q):
        T = base.copy()
        for row, qi in zip(rows, q, strict=True):
            theta = qi + row["theta_offset"]
            if convention == "dh":
                T = T @ rot("z", theta) @ move("z", row["d"]) @ move("x", row["a"]) @ rot("x", row["alpha"])
            else:
                T = T @ rot("x", row["alpha"]) @ move("x", row["a"]) @ rot("y", row["beta"])
                T = T @ rot("z", theta) @ move("z", row["d"])
        out[k] = T @ tool
    return out


def gaps(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """Max position [m] and angle [rad] differences of two pose sets."""
    angles = [np.linalg.norm(pin.log3(a[:3, :3].T @ b[:3, :3])) for a, b in zip(A, B, strict=True)]
    return float(np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1).max()), float(max(angles))


@pytest.fixture(scope="module")
def tx60_revolute():
    """A calibrated TX60 (SIMULATED: random revolute-model errors of 1 mm / 1 mrad), all a DH table can hold."""
    em = make_error_model("revolute", cached_poe("tx60"))
    return em.poe(np.random.default_rng(5).uniform(-1e-3, 1e-3, em.n_params))


@pytest.mark.parametrize("convention", ["dh", "mdh"])
@pytest.mark.parametrize("suffix", [".csv", ".yaml"])
def test_the_table_file_reproduces_the_calibrated_tx60(tx60_revolute, tmp_path, convention, suffix):
    """Rebuilt from the file by its formulas, the table gives the calibrated TX60's tool pose within 1e-9."""
    path = tmp_path / f"tx60{suffix}"
    table = write_dh_table(tx60_revolute, path, convention)
    Q = tx60_revolute.random_configurations(200, rng=1)
    position, angle = gaps(table_forward(path, Q), tx60_revolute.forward(Q))
    assert position < 1e-9 and angle < 1e-9, (position, angle)
    assert table.residual is not None and table.residual.max_mm < 1e-6
    back = read_dh_table(path)
    assert back.convention == convention and np.abs(back.forward(Q) - table.forward(Q)).max() < 1e-12


def test_the_modified_table_uses_beta_for_the_parallel_axes_and_stays_small(tx60_revolute):
    """TX60 axes 2 and 3 are parallel: the modified table tilts by beta there, the standard one puts frames far away."""
    modified, standard = dh_table(tx60_revolute, "mdh"), dh_table(tx60_revolute, "dh")
    betas = [row.beta for row in modified.rows]
    assert betas[2] != 0.0 and all(b == 0.0 for k, b in enumerate(betas) if k != 2)
    assert max(max(abs(r.a), abs(r.d)) for r in modified.rows) < 1.0 and not modified.warnings
    assert max(abs(r.d) for r in standard.rows) > 10.0
    assert (
        len(standard.warnings) == 1
        and "axes 2 and 3" in standard.warnings[0]
        and "--format mdh" in standard.warnings[0]
    )


def test_nominal_tables_are_the_tx60_s_textbook_ones(tx60):
    """The nominal TX60's modified table: a = 0.29 m after the parallel axes, d = 0.02 and 0.31 m, no beta."""
    rows = dh_table(tx60, "mdh").rows
    assert [round(r.a, 12) for r in rows] == [0.0, 0.0, 0.29, 0.0, 0.0, 0.0]
    assert [round(r.d, 12) for r in rows] == [0.0, 0.0, 0.02, 0.31, 0.0, 0.0]
    assert all(r.beta == 0.0 for r in rows)
    assert [round(abs(r.alpha), 12) for r in rows] == [0.0, round(math.pi / 2, 12), 0.0] + [round(math.pi / 2, 12)] * 3


def test_the_demo_s_residual_is_stated_and_true(demo_folder, tmp_path, capsys):
    """`export --format dh/mdh` on the demo (poe42, SIMULATED): the residual printed is the file's against the model."""
    loaded = load_calibration(demo_folder)
    Q = loaded.model.random_configurations(1000, rng=0)
    for convention in ("dh", "mdh"):
        path = tmp_path / f"demo_{convention}.yaml"
        assert main(["export", str(demo_folder), "--format", convention, "--out", str(path)]) == 0
        printed = capsys.readouterr().out
        rebuilt = table_forward(path, Q)
        distance = np.linalg.norm(rebuilt[:, :3, 3] - loaded.model.forward(Q)[:, :3, 3], axis=1)
        assert f"max {distance.max() * 1e3:.4f} mm" in printed and f"mean {distance.mean() * 1e3:.4f} mm" in printed
        assert "it cannot hold joint gains" in printed
        assert 1e-4 < distance.max() < 1e-2  # the gains and pitches dropped: stated, not zero


def test_a_prismatic_chain_and_unknown_suffixes_are_refused(tmp_path, demo_folder, capsys):
    """No DH table for a prismatic joint; a file that is not .csv/.yaml needs --table-format."""
    urdf = tmp_path / "slide.urdf"
    urdf.write_text(
        '<robot name="slide"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="r" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        '<joint name="p" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0.1 0 0"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(InputError, match="joint 'p' is prismatic"):
        dh_table(PoeModel.from_pinocchio(load_urdf(urdf), "c"))
    assert main(["export", str(demo_folder), "--format", "dh", "--out", str(tmp_path / "t.txt")]) == 2
    assert "a DH table is written as .csv, .yaml or .yml" in capsys.readouterr().err
    assert (
        main(["export", str(demo_folder), "--format", "dh", "--out", str(tmp_path / "t.txt"), "--table-format", "csv"])
        == 0
    )
    assert read_dh_table(tmp_path / "t.txt", "csv").convention == "dh"


def test_a_damaged_table_file_is_refused(tmp_path, tx60_revolute):
    """A table whose number is not one, or whose header is not the format's, names the row."""
    path = tmp_path / "t.csv"
    write_dh_table(tx60_revolute, path, "mdh")
    path.write_text(path.read_text().replace(",joint_3,", ",joint_3,x", 1))
    with pytest.raises(InputError, match=r"row '3'.* is not a number"):
        read_dh_table(path)
    path.write_text("row,joint\n")
    with pytest.raises(InputError, match="expected the header"):
        read_dh_table(path)
