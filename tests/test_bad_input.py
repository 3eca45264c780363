"""Bad input of every kind: one line on stderr and exit 2, never a traceback or a hang (SIMULATED data)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pincal.cli import main
from pincal.identification.identifiability import observable_parameters

URDF = Path(__file__).parents[1] / "urdf" / "tx60.urdf"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small simulated TX60 campaign written by `pincal simulate`, and a result folder of it."""
    folder = tmp_path_factory.mktemp("bad-input")
    path = folder / "campaign.csv"
    assert main(["simulate", "tx60", "--out", str(path), "--poses", "30", "--seed", "5", "--quiet"]) == 0
    assert main(["calibrate", "--data", str(path), "--out", str(folder / "R"), "--method", "lm", "--quiet"]) == 0
    return path


def edited(campaign: Path, tmp_path: Path, edit) -> Path:
    """A copy of the campaign with ``edit(header, rows)`` applied to its header cells and row cells."""
    lines = campaign.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    header = lines[start].split(",")
    rows = [line.split(",") for line in lines[start + 1 :]]
    edit(header, rows)
    path = tmp_path / "edited.csv"
    path.write_text("\n".join(lines[:start] + [",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return path


def exits_2_in_one_line(capfd, argv: list[str], *expected: str) -> None:
    """The command exits 2 with one line on stderr (C++ output included) holding every expected text."""
    assert main(argv) == 2
    err = capfd.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for text in expected:
        assert text in err, err


def calibrate(data: Path, tmp_path: Path, *extra: str) -> list[str]:
    return ["calibrate", "--data", str(data), "--out", str(tmp_path / "out"), "--method", "lm", "--quiet", *extra]


def with_weights(value: str):
    def edit(header, rows):
        header.append("weight")
        for k, row in enumerate(rows):
            row.append(value if k % 2 else "1")

    return edit


@pytest.mark.parametrize("weight", ["1e300", "1e-300", "0", "-1"])
def test_extreme_weights_are_refused(campaign, tmp_path, capfd, weight):
    """Weights of 1e300, 1e-300, 0 or -1: exit 2 naming the allowed range, no output folder."""
    exits_2_in_one_line(capfd, calibrate(edited(campaign, tmp_path, with_weights(weight)), tmp_path), "weights")
    assert not (tmp_path / "out").exists()


def test_a_cell_of_1e300_is_refused(campaign, tmp_path, capfd):
    """A position of 1e300 mm: exit 2 naming the positions, not an SVD failure or a JSON inf."""

    def edit(header, rows):
        rows[2][6] = "1e300"

    exits_2_in_one_line(capfd, calibrate(edited(campaign, tmp_path, edit), tmp_path), "positions must be finite")


def test_non_ascii_digits_are_not_numbers(campaign, tmp_path, capfd):
    """Arabic-Indic and full-width digits, which float() accepts, are refused as numbers."""
    for cell in ("١٢٣", "１２３"):

        def edit(header, rows, cell=cell):
            rows[0][6] = cell

        exits_2_in_one_line(capfd, calibrate(edited(campaign, tmp_path, edit), tmp_path), "is not a number")


def test_cr_only_line_ends_are_read(campaign, tmp_path):
    """A file with old-Mac line ends (CR only) is read as rows, not as one empty line."""
    path = tmp_path / "cr.csv"
    path.write_bytes(campaign.read_bytes().replace(b"\n", b"\r"))
    assert main(calibrate(path, tmp_path)) == 0


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_pipes_and_devices_are_refused_without_hanging(campaign, tmp_path, capfd, kind):
    """A FIFO (which would block) or /dev/zero (which would fill memory) as --data: exit 2 at once."""
    if kind == "fifo":
        path = tmp_path / "fifo"
        os.mkfifo(path)
    else:
        path = Path("/dev/zero")
    exits_2_in_one_line(capfd, calibrate(path, tmp_path), "is not a regular file")


def test_disk_full_while_writing_is_one_line_and_no_folder(campaign, tmp_path, capfd, monkeypatch):
    """ENOSPC while writing the plots: exit 2, one line, and no result folder."""
    import pincal.view.plots

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pincal.view.plots, "write_result_plots", full)
    exits_2_in_one_line(capfd, calibrate(campaign, tmp_path), "No space left on device", "nothing was written")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "argv, text",
    [
        (["calibrate", "--data", "D", "--out", "O", "--seed", "-1"], "a seed is an integer from 0"),
        (["select-poses", "--k", "3", "--out", "O", "--seed", "-1"], "a seed is an integer from 0"),
        (["view", "R", "--duration", "-5"], "a duration is a finite number"),
        (["view", "R", "--duration", "nan"], "a duration is a finite number"),
        (["view", "R", "--duration", "inf"], "a duration is a finite number"),
        (["view", "R", "--port", "99999"], "a port is an integer from 1 to 65535"),
        (["view", "R", "--factor", "nan"], "expected a finite positive number"),
    ],
)
def test_bad_option_values_exit_2(campaign, tmp_path, capfd, argv, text):
    """Negative seeds, durations that are negative/NaN/inf, ports beyond 65535: exit 2 naming the option."""
    subst = {"D": str(campaign), "O": str(tmp_path / "out"), "R": str(campaign.parent / "R")}
    assert main([subst.get(a, a) for a in argv]) == 2  # argparse's error, as one line
    err = capfd.readouterr().err
    assert text in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_urdf_with_a_dtd_entity_is_one_line_with_the_reason(campaign, tmp_path, capfd):
    """A DTD entity urdfdom does not expand: one line holding urdfdom's reason, not its Error: lines first."""
    text = URDF.read_text()
    body = text[text.index("<robot") :]
    urdf = tmp_path / "dtd.urdf"
    urdf.write_text(
        '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY len "0.375">]>\n' + body.replace("0.375", "&len;")
    )
    argv = calibrate(campaign, tmp_path, "--urdf", str(urdf), "--tool-frame", "flange", "--base-frame", "shoulder")
    exits_2_in_one_line(capfd, argv, f"{urdf}: not a URDF Pinocchio can read", "&len;")
    assert ".cpp" not in capfd.readouterr().err


def test_a_zero_axis_is_refused_not_made_prismatic(campaign, tmp_path, capfd):
    """A URDF axis of 0 0 0 is an error naming the joint, not a prismatic joint."""
    urdf = tmp_path / "axis.urdf"
    urdf.write_text(URDF.read_text().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', 1))
    argv = calibrate(campaign, tmp_path, "--urdf", str(urdf), "--tool-frame", "flange", "--base-frame", "shoulder")
    exits_2_in_one_line(capfd, argv, "joint 'joint_1'", "its axis is zero")


def test_a_mesh_failure_names_the_mesh_not_a_cpp_file(tmp_path):
    """A mesh file that cannot be parsed: the message names the file, not coal's C++ source."""
    from pincal.exceptions import InputError
    from pincal.view.visualization import visual_geometry

    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "bad.stl").write_text("garbage")
    mesh = '<geometry><mesh filename="meshes/bad.stl"/></geometry>'
    text = re.sub(r"<geometry>.*?</geometry>", mesh, URDF.read_text(), count=1, flags=re.S)
    urdf = tmp_path / "mesh.urdf"
    urdf.write_text(text)
    with pytest.raises(InputError, match="bad.stl") as info:
        visual_geometry(urdf, pin.buildModelFromUrdf(str(urdf)))
    assert ".cpp" not in str(info.value)


def test_fewer_residuals_than_parameters_do_not_crash_the_observability_check(tx60):
    """4 full poses (24 residuals) for 42 parameters: at most 24 free parameters, no shape error."""
    from pincal.identification.residuals import CalibrationProblem
    from pincal.kinematics.error_model import make_error_model
    from pincal.measurements import MeasurementSet

    Q = tx60.random_configurations(4, np.random.default_rng(0))
    T = tx60.forward(Q)
    problem = CalibrationProblem(make_error_model("poe42", tx60), MeasurementSet(Q, T[:, :3, 3], T[:, :3, :3]))
    free = observable_parameters(problem)
    assert 0 < free.sum() <= 24
