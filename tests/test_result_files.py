"""Result reports on disk and the models rebuilt from them."""

import json

import numpy as np
import pytest

from pincal.datasets import load_default
from pincal.exceptions import InputError
from pincal.identification import calibrate
from pincal.result_files import load_calibration, save_report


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
