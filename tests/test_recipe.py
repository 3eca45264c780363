"""The README's "Your robot" recipe, run as written on a SIMULATED UR5, ends in a URDF worth having."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

import pincal
from pincal.cli import main
from pincal.measurements.measurement_files import read_measurements
from pincal.output.sidecar import load_calibrated

README = Path(__file__).resolve().parents[1] / "README.md"


def recipe_commands() -> list[list[str]]:
    """The ``pincal`` commands of the README's "Your robot" bash block, comments removed."""
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Your robot") :]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block is not None, "the README's 'Your robot' section has no bash block"
    commands = []
    for line in block.group(1).splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("pincal "):
            commands.append(shlex.split(line)[1:])
    return commands


def position_errors_mm(poe: pincal.PoeModel, mset) -> np.ndarray:
    """Distance of each row's measured tool origin to the model's prediction [mm]."""
    return np.linalg.norm(poe.forward(mset.joints)[:, :3, 3] - mset.positions, axis=1) * 1e3


@pytest.mark.parametrize("robot", ["ur5"])
def test_the_readme_recipe_ends_in_a_urdf_that_keeps_the_improvement(robot, tmp_path, monkeypatch):
    """README recipe (select-poses, simulate in place of measuring, calibrate, view, export): URDF keeps >= 90 %."""
    monkeypatch.chdir(tmp_path)
    urdf = str(pincal.robot_urdf_path(robot))
    commands = [[urdf if a == "my_robot.urdf" else a for a in argv] for argv in recipe_commands()]
    names = [argv[0] for argv in commands]
    assert names == ["info", "select-poses", "calibrate", "view", "export"], names
    for argv in commands:
        if argv[0] == "calibrate":  # the robot is simulated: measured where select-poses said (SIMULATED)
            simulate = ["simulate", "--urdf", urdf, "--tool-frame", "tool0", "--configurations", "poses.csv"]
            assert main([*simulate, "--out", "measured.csv", "--quiet"]) == 0
        if argv[0] == "view":
            argv = [*argv, "--duration", "0"]
        assert main([*argv, "--quiet"] if argv[0] == "calibrate" else argv) == 0, argv
    report = json.loads((tmp_path / "result" / "report.json").read_text())
    assert not [w["code"] for w in report["warnings"] if w["code"] in ("few-configurations", "urdf-loses-improvement")]
    nominal = pincal.PoeModel.from_pinocchio(pincal.load_robot(robot), "tool0")
    validation = read_measurements(tmp_path / "result" / "validation.csv", nominal)
    calibrated = load_calibrated(tmp_path / "my_robot_calibrated.urdf")
    urdf_alone = pincal.PoeModel.from_pinocchio(pincal.load_urdf(tmp_path / "my_robot_calibrated.urdf"), "tool0")
    before = position_errors_mm(nominal, validation).mean()
    after = position_errors_mm(calibrated, validation).mean()
    alone = position_errors_mm(urdf_alone, validation).mean()
    assert after < 0.05 * before  # the calibration pays: 2 mm of placement errors down to the noise
    kept = (before - alone) / (before - after)
    assert kept >= 0.9, (before, after, alone)


def test_a_model_no_urdf_holds_exports_its_best_urdf_exact_fit(tmp_path):
    """Table 2's twist errors (gains, pitches): the URDF holds the revolute refit, better than the nearest URDF."""
    from pincal.kinematics.nearest_urdf import nearest_urdf_model
    from pincal.measurements.datasets import load_default
    from pincal.output.export import export_urdf, model_deviation

    tx60, data = load_default()  # SIMULATED: the paper's Table 2 errors, which include joint gains and pitches
    ident, valid = data.split(110, seed=0)
    result = pincal.calibrate(tx60, ident, validation=valid, method="lm")
    assert result.error_model.name == "poe42" and result.urdf is not None
    assert result.urdf.error_model.name == "revolute"
    nearest, _ = nearest_urdf_model(result.model)
    nearest_error = position_errors_mm(nearest, valid).mean()
    assert result.urdf.validation.acpe_mm < 0.5 * nearest_error  # the refit keeps far more than the nearest URDF
    report = export_urdf(result, pincal.robot_urdf_path("tx60"), tmp_path / "c.urdf")
    assert report.urdf_fit == result.urdf.candidate and "the calibrated model whole" in report.summary()
    sidecar = json.loads((tmp_path / "c.calibration.json").read_text())
    assert sidecar["format_version"] == 3
    restored = load_calibrated(tmp_path / "c.urdf")
    assert model_deviation(result.model, restored).max_mm < 1e-9
    alone = pincal.PoeModel.from_pinocchio(pincal.load_urdf(tmp_path / "c.urdf"), "flange", "shoulder")
    assert model_deviation(result.urdf.model, alone).max_mm < 1e-9
    lines = result.table().splitlines()
    assert any(line.startswith("calibrated.urdf alone (revolute") for line in lines)
