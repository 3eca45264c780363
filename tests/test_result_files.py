"""Result reports on disk and the models rebuilt from them."""

import json
from pathlib import Path

import numpy as np
import pytest

from pincal.exceptions import InputError
from pincal.identification import calibrate
from pincal.measurements.datasets import load_default
from pincal.output.result_files import load_calibration, save_report


def test_report_round_trip_rebuilds_the_calibrated_model(tmp_path):
    """save_report + load_calibration give back the calibrated model's forward kinematics exactly."""
    nominal, mset = load_default()
    result = calibrate(nominal, mset.subset(np.arange(60)), method="lm")
    save_report(result, tmp_path / "report.json", robot_name="tx60")
    loaded = load_calibration(tmp_path)
    Q = nominal.random_configurations(50, 0)
    np.testing.assert_array_equal(loaded.model.forward(Q), result.model.forward(Q))
    assert loaded.error_model.name == "poe42" and loaded.urdf.name == "tx60.urdf"
    assert json.loads((tmp_path / "report.json").read_text())["robot"]["name"] == "tx60"


def test_bad_reports_are_named(tmp_path):
    """A missing report, bad JSON or a report without parameters raise InputError naming the file."""
    with pytest.raises(InputError, match="no such report"):
        load_calibration(tmp_path)
    (tmp_path / "report.json").write_text("{not json")
    with pytest.raises(InputError, match="not a JSON report"):
        load_calibration(tmp_path / "report.json")
    (tmp_path / "report.json").write_text(json.dumps({"robot": {"name": "tx60"}}))
    with pytest.raises(InputError, match="lacks"):
        load_calibration(tmp_path)
    with pytest.raises(InputError, match="exactly one"):
        save_report(None, tmp_path / "x.json")  # type: ignore[arg-type]


def _tampered(report: dict, change: str) -> str:
    """The report's JSON text after one tampering."""
    r = json.loads(json.dumps(report))
    if change == "nan-parameter":
        return json.dumps(r).replace(str(r["parameters"]["values"][3]), "NaN", 1)
    if change == "string-parameters":
        r["parameters"]["values"] = "0.1"
    elif change == "nested-parameters":
        r["parameters"]["values"] = [[0.0, 1.0]] * 3
    elif change == "short-parameters":
        r["parameters"]["values"] = r["parameters"]["values"][:-1]
    elif change == "robot-a-list":
        r["robot"] = ["tx60"]
    elif change == "frame-a-number":
        r["robot"]["tool_frame"] = 7
    elif change == "unknown-error-model":
        r["error_model"] = "poe99"
    elif change == "bool-parameter":
        r["parameters"]["values"][0] = True
        return json.dumps(r)
    elif change == "tracker-shape":
        r["tracker_from_base"] = [[1.0, 0.0], [0.0, 1.0]]
    elif change == "points-infinite":
        r["target_points_m"] = [[1e309, 0.0, 0.0]]
    elif change == "deep-nesting":
        return "[" * 100000 + "]" * 100000
    elif change == "not-an-object":
        return "[1, 2, 3]"
    return json.dumps(r)


TAMPERING = [
    "nan-parameter",
    "string-parameters",
    "nested-parameters",
    "short-parameters",
    "robot-a-list",
    "frame-a-number",
    "unknown-error-model",
    "tracker-shape",
    "points-infinite",
    "deep-nesting",
    "not-an-object",
]


@pytest.mark.parametrize("change", TAMPERING)
def test_tampered_reports_are_one_line_errors(tmp_path, change):
    """Wrong types, NaN, wrong shapes and deep nesting in report.json raise InputError, not a crash."""
    nominal, mset = load_default()
    result = calibrate(nominal, mset.subset(np.arange(60)), method="lm")
    report = save_report(result, tmp_path / "report.json", robot_name="tx60")
    (tmp_path / "report.json").write_text(_tampered(report, change))
    with pytest.raises(InputError, match=str(tmp_path / "report.json")):
        load_calibration(tmp_path)


def test_result_folders_keep_a_copy_of_the_nominal_urdf(tmp_path, capsys):
    """A URDF edited after the calibration: load_calibration, export and compensate use the folder's copy and warn."""
    import shutil

    from pincal.cli import main
    from pincal.output.result_files import NOMINAL_URDF

    urdf = tmp_path / "robot.urdf"
    shutil.copyfile(Path(__file__).parents[1] / "urdf" / "tx60.urdf", urdf)
    data = tmp_path / "d.csv"
    assert main(["simulate", "--out", str(data), "--poses", "30", "--quiet"]) == 0
    frames = ["--tool-frame", "flange", "--base-frame", "shoulder"]
    out = tmp_path / "R"
    argv = ["calibrate", "--urdf", str(urdf), *frames, "--data", str(data), "--out", str(out), "--method", "lm"]
    assert main([*argv, "--quiet"]) == 0
    capsys.readouterr()
    before = load_calibration(out)
    assert (out / NOMINAL_URDF).read_bytes() == urdf.read_bytes() and before.notes == ()
    assert before.urdf == urdf  # unchanged: the original (its relative mesh paths resolve there)
    Q = before.nominal.random_configurations(20, 0)

    text = urdf.read_text()
    urdf.write_text(text.replace('xyz="0 0 0.375"', 'xyz="0 0 0.385"', 1))  # 10 mm off
    assert text != urdf.read_text()
    after = load_calibration(out)
    np.testing.assert_array_equal(after.nominal.forward(Q), before.nominal.forward(Q))
    np.testing.assert_array_equal(after.model.forward(Q), before.model.forward(Q))
    assert after.urdf == out / NOMINAL_URDF and "changed since the calibration" in after.notes[0]
    assert main(["export", str(out), "--out", str(tmp_path / "x.urdf")]) == 0
    assert "changed since the calibration" in capsys.readouterr().err

    (out / NOMINAL_URDF).write_text(text.replace("0.375", "0.395", 1))  # the copy tampered with
    with pytest.raises(InputError, match="changed since the calibration"):
        load_calibration(out)
