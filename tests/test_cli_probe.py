"""`pincal simulate --probe / --ball-bar`, then `calibrate --frame probe`, `export` and `view` on such files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pincal.cli import main
from pincal.measurements import read_measurements


def one_error_line(capsys, *expected: str) -> str:
    """The captured stderr is one line holding every expected text (no traceback)."""
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for text in expected:
        assert text in err, err
    return err


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """`pincal simulate --probe plane --ball-bar 300`: planes and pairs, SIMULATED."""
    path = tmp_path_factory.mktemp("probe") / "mixed.csv"
    argv = ["simulate", "--probe", "plane", "--ball-bar", "300", "--poses", "160", "--seed", "2", "--quiet"]
    assert main([*argv, "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def calibrated(mixed, tmp_path_factory):
    """`pincal calibrate --frame probe --split 60 --method lm` on the mixed file."""
    out = tmp_path_factory.mktemp("result") / "r"
    argv = ["calibrate", "--data", str(mixed), "--frame", "probe", "--split", "60", "--method", "lm"]
    argv += ["--error-model", "revolute", "--prior", "none", "--compliance", "none"]
    assert main([*argv, "--quiet", "--out", str(out)]) == 0
    return out


def test_simulated_probe_file_is_labelled_and_reads_back(mixed, tx60):
    """The file says SIMULATED, has no readings, and its planes and pairs read back (pairs of two rows)."""
    text = mixed.read_text()
    assert text.startswith("# simulated data, not real measurements") and "truth: nominal with each joint" in text
    mset = read_measurements(mixed, tx60)
    assert mset.is_simulated and not mset.has_readings
    kinds = {f.kind for f in mset.features}
    assert kinds == {"plane", "pair"}
    counts = np.bincount(mset.targets)
    assert all(counts[k] == 2 for k, f in enumerate(mset.features) if f.kind == "pair")
    assert {f.length_m for f in mset.features if f.kind == "pair"} == {0.3}


def test_calibrate_writes_gauge_and_features(calibrated, capsys):
    """report.json holds the probe frame, the tool point, the features and the gauge; the rows are written back."""
    report = json.loads((calibrated / "report.json").read_text())
    assert report["frame"] == "probe" and report["target_labels"] == ["tool point"]
    assert len(report["target_points_m"]) == 1 and report["data"]["simulated"]
    assert report["gauge"]["unobservable"] == [f"base {k} {a}" for k in ("translation", "rotation") for a in "xyz"]
    assert report["gauge"]["scale_factor"] == 1.0  # the bar fixes the scale
    planes = {k: v for k, v in report["features"].items() if v["kind"] == "plane"}
    assert len(planes) == 3 and all(abs(np.linalg.norm(v["normal"]) - 1) < 1e-12 for v in planes.values())
    assert (calibrated / "identification.csv").is_file() and (calibrated / "validation.csv").is_file()
    assert report["validation"]["after"]["rms_mm"] < 0.1


def test_export_and_view_of_a_probe_result(calibrated, mixed, tmp_path, capsys):
    """Export writes the calibrated URDF; view serves the result, and the rows against the robot (--frame probe)."""
    assert main(["export", str(calibrated), "--out", str(tmp_path / "c.urdf")]) == 0
    capsys.readouterr()
    assert main(["view", str(calibrated), "--duration", "0"]) == 0
    out = capsys.readouterr().out
    assert "nominal vs calibrated, errors magnified" in out and "(SIMULATED data)" in out
    assert main(["view", "tx60", "--data", str(mixed), "--frame", "probe", "--duration", "0"]) == 0
    assert "nominal model, errors magnified" in capsys.readouterr().out
    assert main(["view", "tx60", "--data", str(mixed), "--frame", "ball-bar", "--duration", "0"]) == 2
    one_error_line(capsys, "frame 'ball-bar' takes pairs only")


def test_view_of_a_probe_result_draws_features_and_bars(calibrated):
    """The scene of a probe result: three fitted planes and one bar per placement, each model's spread per summary.

    Every drawn distance is the error the report counts: the calibrated identification rows' RMS
    is the report's ``identification.after`` RMS; the bar placements are stated together.
    """
    from pincal.cli.view import scene_of_folder
    from pincal.view.features import spread_lines

    report = json.loads((calibrated / "report.json").read_text())
    scene, _ = scene_of_folder(calibrated)
    main_drawing = scene.main
    shapes = [f.shape for f in main_drawing.features]
    assert shapes.count("plane") == 3 and shapes.count("bar") == len(main_drawing.features) - 3
    assert main_drawing.summaries[0] == "ball bar" and len(main_drawing.summaries) == 4  # labels in natural order
    ident = ~scene.validation_rows
    for model, key in (("nominal", "before"), ("calibrated", "after")):
        errors = scene.errors_m(model)[ident] * 1e3
        np.testing.assert_allclose(np.sqrt(np.mean(errors**2)), report["identification"][key]["rms_mm"], rtol=1e-6)
    lines = spread_lines(scene)
    assert len(lines) == 4 and lines[0].startswith(f"ball bar ({shapes.count('bar')} placements): RMS distance")
    assert scene.feature_spread_m("calibrated").max() < scene.feature_spread_m("nominal").min()


def test_frame_errors_and_simulate_options(mixed, tmp_path, capsys):
    """A probe file without --frame probe, and --probe with --configurations, are one-line errors (exit 2)."""
    assert main(["calibrate", "--data", str(mixed), "--out", str(tmp_path / "x"), "--quiet"]) == 2
    one_error_line(capsys, "use frame 'probe' (--frame probe)")
    assert main(["calibrate", "--data", str(mixed), "--frame", "ball-bar", "--out", str(tmp_path / "y")]) == 2
    one_error_line(capsys, "frame 'ball-bar' takes pairs only", "plane")
    configurations = tmp_path / "c.csv"
    configurations.write_text("q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0\n0.1,0,0,0,0,0\n")
    argv = ["simulate", "--probe", "point", "--configurations", str(configurations), "--out", str(tmp_path / "s.csv")]
    assert main(argv) == 2
    one_error_line(capsys, "take no --configurations")
    assert main(["simulate", "--ball-bar", "-3", "--out", str(tmp_path / "b.csv")]) == 2
    one_error_line(capsys, "--ball-bar", "expected a number from 1 to 10000 mm")
