"""`pincal demo`, `calibrate`, `simulate`, `view`: outputs, exit codes, whole-or-nothing folders."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import socket
from pathlib import Path

import numpy as np
import pytest

from pincal.cli import main
from pincal.cli.calibrate import ProgressBar
from pincal.identification.metrics import evaluate
from pincal.measurements import read_measurements
from pincal.measurements.datasets import default_campaign, default_data_path, load_default
from pincal.measurements.simulation import table2_truth

STATS_KEYS = {"acpe_mm", "acae_deg", "max_mm", "rms_mm", "n"}


def one_error_line(capsys, *expected: str) -> str:
    """The captured stderr is one line holding every expected text (no traceback)."""
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for text in expected:
        assert text in err, err
    return err


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small simulated TX60 campaign written by `pincal simulate`."""
    path = tmp_path_factory.mktemp("sim") / "campaign.csv"
    assert main(["simulate", "tx60", "--out", str(path), "--poses", "40", "--seed", "3", "--quiet"]) == 0
    return path


def test_demo_prints_the_table_and_says_simulated(demo_run):
    """The demo prints the SIMULATED label and the paper-style table; the progress bar goes to stderr."""
    out, err = demo_run.out, demo_run.err
    assert out.startswith("pincal demo: SIMULATED data, not real measurements")
    assert "110 identification / 50 validation rows (SIMULATED data)" in out
    assert "nominal model" in out and ("lm *" in out or "lm-probe *" in out)
    assert "valid ACPE [mm]" in out and "cross-validated RMS position error" in out
    assert "igwo  [" in err and "iterations, best fitness (eq. 13)" in err
    assert "wrote pincal-demo/: " in err and "igwo  [" not in out and "wrote " not in out


def test_demo_folder_holds_every_output(demo_folder):
    """report.json, the calibrated URDF and its sidecar, the rows used and the plots are written."""
    names = {p.name for p in demo_folder.iterdir()}
    expected = {"report.json", "calibrated.urdf", "identification.csv", "validation.csv", "convergence.png"}
    expected |= {f"{k}_{s}.png" for k in ("pose_errors", "histograms") for s in ("identification", "validation")}
    assert expected <= names
    report = json.loads((demo_folder / "report.json").read_text())
    assert report["files"]["calibrated_urdf"] == "calibrated.urdf"
    if report["files"]["sidecar"] is not None:
        assert (demo_folder / report["files"]["sidecar"]).is_file()
    assert not [p for p in demo_folder.parent.iterdir() if p.name.startswith(".")]  # no temporary folder left


def test_report_schema(demo_folder):
    """report.json has the documented keys; validation: before = the nominal model's error, after <= 1.05x the floor."""
    report = json.loads((demo_folder / "report.json").read_text())
    for part in ("identification", "validation"):
        for when in ("before", "after"):
            assert STATS_KEYS <= set(report[part][when])
    poe, data = load_default()
    _, validation = data.split(110, seed=0)
    nominal, floor = evaluate(poe, validation), evaluate(default_campaign(poe).truth, validation)  # floor: the truth
    before, after = report["validation"]["before"], report["validation"]["after"]
    assert before["acpe_mm"] == pytest.approx(nominal.acpe_mm, rel=1e-9)
    assert before["acae_deg"] == pytest.approx(nominal.acae_deg, rel=1e-9)
    assert after["acpe_mm"] <= 1.05 * floor.acpe_mm and after["acae_deg"] <= 1.05 * floor.acae_deg
    assert report["method"] == "igwo+lm" and report["error_model"] == "poe42" and report["n_parameters"] == 42
    assert {"O1", "O2", "O3", "O4", "O5"} <= set(report["observability"])
    assert len(report["parameters"]["values"]) == 42 and len(report["parameters"]["units"]) == 42
    assert {"lm-probe", "igwo", "lm", "total"} <= set(report["timing_s"])
    assert report["pincal_version"] and report["pinocchio_version"]
    assert report["data"]["simulated"] is True
    assert report["robot"]["name"] == "tx60"


def test_saved_rows_read_back_as_simulated(demo_folder):
    """The rows written into the folder keep their SIMULATED label and values."""
    poe, data = load_default()
    identification, _ = data.split(110, seed=0)
    saved = read_measurements(demo_folder / "identification.csv", poe)
    assert saved.is_simulated and len(saved) == 110
    np.testing.assert_allclose(saved.positions, identification.positions, atol=1e-15)
    np.testing.assert_allclose(saved.joints, identification.joints, atol=1e-15)


def test_existing_folder_needs_force_and_force_replaces_it_whole(demo_folder, campaign, tmp_path, capsys):
    """Without --force exit 2 (a file pincal did not write); --force replaces the folder whole; a non-result never."""
    folder = tmp_path / "result"
    shutil.copytree(demo_folder, folder)
    (folder / "stale.txt").write_text("old")  # an untouched demo result would be replaced without --force
    assert main(["demo", "--out", str(folder), "--quiet"]) == 2
    one_error_line(capsys, str(folder), "stale.txt, which pincal did not write")
    argv = ["calibrate", "--data", str(campaign), "--method", "lm", "--out", str(folder), "--quiet", "--force"]
    assert main(argv) == 0
    assert json.loads((folder / "report.json").read_text())["method"] == "lm"
    assert not (folder / "stale.txt").exists() and not (folder / "validation.csv").exists()  # the demo's, unsplit now
    other = tmp_path / "not-a-result"
    other.mkdir()
    (other / "precious.txt").write_text("keep")
    assert main(["demo", "--out", str(other), "--quiet", "--force"]) == 2
    one_error_line(capsys, "not a pincal result folder")
    assert (other / "precious.txt").read_text() == "keep"


def test_failure_leaves_no_folder(campaign, tmp_path, monkeypatch, capsys):
    """An error while writing (exit 2, one line) leaves neither the output folder nor a temporary one."""
    import pincal.view.plots

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pincal.view.plots, "write_result_plots", broken)
    argv = ["calibrate", "--data", str(campaign), "--method", "lm", "--out", str(tmp_path / "out"), "--quiet"]
    assert main(argv) == 2
    one_error_line(capsys, "disk full", "nothing was written")
    assert list(tmp_path.iterdir()) == []


def test_calibrate_with_split_and_validation_file(campaign, tmp_path, capsys):
    """`pincal calibrate` on simulated CSVs: --split and --validation; inputs are not modified."""
    before = digest(campaign)
    out = tmp_path / "split"
    argv = ["calibrate", "tx60", "--data", str(campaign), "--split", "30", "--method", "lm", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["identification"]["after"]["n"] == 30 and report["validation"]["after"]["n"] == 10
    assert report["method"] == "lm" and report["data"]["simulated"] is True
    assert digest(campaign) == before
    assert "10 validation rows (SIMULATED data)" in capsys.readouterr().out

    out2 = tmp_path / "valfile"
    argv = ["calibrate", "--data", str(campaign), "--validation", str(campaign), "--error-model", "revolute"]
    assert main([*argv, "--method", "lm", "--out", str(out2), "--quiet"]) == 0
    report = json.loads((out2 / "report.json").read_text())
    assert report["error_model"] == "revolute" and report["validation"]["after"]["n"] == 40


def test_calibrate_from_a_urdf_file(campaign, tmp_path):
    """--urdf with --tool-frame/--base-frame records the URDF path in the report."""
    from pincal.kinematics.robots import robot_urdf_path

    urdf = robot_urdf_path("tx60")
    out = tmp_path / "urdf"
    argv = ["calibrate", "--urdf", str(urdf), "--tool-frame", "flange", "--base-frame", "shoulder"]
    assert main([*argv, "--data", str(campaign), "--method", "lm", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["robot"]["urdf"] == str(urdf.resolve()) and report["robot"]["name"] is None


def test_bad_data_exits_2_naming_file_line_and_column(campaign, tmp_path, capsys):
    """A bad cell: exit 2, one line with file, line and column; no output folder, input untouched."""
    bad = tmp_path / "bad.csv"
    lines = campaign.read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    cells = lines[header + 3].split(",")
    cells[2] = "abc"
    lines[header + 3] = ",".join(cells)
    bad.write_text("\n".join(lines) + "\n")
    before = digest(bad)
    out = tmp_path / "out"
    assert main(["calibrate", "--data", str(bad), "--out", str(out), "--quiet"]) == 2
    one_error_line(capsys, f"{bad}, line {header + 4}, column 'q3[deg]'", "'abc' is not a number")
    assert not out.exists() and digest(bad) == before


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate", "--data", "/nonexistent.csv", "--out", "OUT"], "/nonexistent.csv"),
        (["calibrate", "--data", "CAMPAIGN", "--split", "30", "--validation", "CAMPAIGN", "--out", "OUT"], "not both"),
        (["calibrate", "--data", "CAMPAIGN", "--split", "400", "--out", "OUT"], "n_identification = 400"),
        (["simulate", "ur5", "--poses", "1", "--out", "NEW"], "--poses 1: need at least 2 configurations"),
        (["simulate", "--out", "CAMPAIGN"], "exists; use --force"),
        (["simulate", "--noise-mm", "-1", "--out", "NEW"], "argument --noise-mm: -1: expected a number from 0"),
        (["view"], "give a result folder, or a robot and --data"),
        (["view", "/nonexistent-folder"], "is not a result folder"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, message, campaign, tmp_path, capsys):
    """Bad input anywhere: exit 2 and one line naming the problem."""
    subst = {"CAMPAIGN": str(campaign), "OUT": str(tmp_path / "out"), "NEW": str(tmp_path / "new.csv")}
    assert main([subst.get(a, a) for a in argv]) == 2
    one_error_line(capsys, message)
    assert not (tmp_path / "out").exists() and not (tmp_path / "new.csv").exists()


def test_input_inside_the_output_folder_is_refused(tmp_path, capsys):
    """--force never replaces a folder that holds one of the inputs."""
    folder = tmp_path / "result"
    folder.mkdir()
    (folder / "report.json").write_text("{}")
    data = folder / "data.csv"
    data.write_bytes(default_data_path().read_bytes())
    assert main(["calibrate", "--data", str(data), "--out", str(folder), "--force", "--quiet"]) == 2
    one_error_line(capsys, "lies inside the output folder")
    assert data.is_file()


def test_simulate_writes_a_labelled_campaign_equal_to_the_embedded_one(tmp_path):
    """`pincal simulate tx60` with defaults reproduces the embedded data; its comment starts 'simulated'."""
    path = tmp_path / "tx60.csv"
    assert main(["simulate", "--out", str(path), "--quiet"]) == 0
    assert path.read_text().startswith("# simulated data, not real measurements")
    poe, embedded = load_default()
    data = read_measurements(path, poe)
    assert data.is_simulated and len(data) == 160
    np.testing.assert_allclose(data.positions, embedded.positions, atol=1e-12)
    np.testing.assert_allclose(data.joints, embedded.joints, atol=1e-12)
    assert default_data_path().read_text() != path.read_text()  # same rows, its own comment


def test_simulate_other_robots_position_only(tmp_path):
    """A 6-joint UR5 with random errors, position only, with outliers."""
    path = tmp_path / "ur5.csv"
    argv = ["simulate", "ur5", "--truth", "random", "--poses", "20", "--position-only", "--outliers", "2"]
    assert main([*argv, "--out", str(path), "--quiet"]) == 0
    text = path.read_text()
    assert "2 outliers of 5 mm" in text and "qx" not in text.splitlines()[-21]


def test_progress_bar_writes_one_line_off_a_terminal():
    """Off a terminal the bar writes one final line for the global stage and nothing for LM."""
    stream = io.StringIO()
    bar = ProgressBar(stream)
    bar("lm", 1, 100, 1.0)
    for k in range(1, 21):
        bar("igwo", k, 100, 10.0 / k)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("igwo  [######") and "20/100 iterations" in lines[0]


def test_quiet_writes_nothing_on_stderr(campaign, tmp_path, capsys):
    """--quiet: no progress bar and no messages, the table still printed (test_demo_prints_... sees both without it)."""
    argv = ["calibrate", "--data", str(campaign), "--method", "igwo+lm", "--error-model", "poe42", "--prior", "none"]
    assert main([*argv, "--compliance", "none", "--out", str(tmp_path / "q"), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and "nominal model" in captured.out and "igwo" in captured.out


def test_view_command_serves_for_a_duration(demo_folder, capsys):
    """`pincal view DIR --duration` prints the localhost URL and exits 0."""
    assert main(["view", str(demo_folder), "--duration", "0.2", "--pose", "3"]) == 0
    out = capsys.readouterr().out
    assert "errors magnified x200 (nominal) and x5000 (calibrated) (SIMULATED data)" in out
    assert "open http://127.0.0.1:" in out


def test_view_of_a_data_set_against_a_robot(campaign, capsys):
    """`pincal view tx60 --data D.csv` shows the nominal model alone."""
    assert main(["view", "tx60", "--data", str(campaign), "--duration", "0.1"]) == 0
    assert "pincal: nominal model, errors magnified" in capsys.readouterr().out
    assert main(["view", "tx60", "--data", str(campaign), "--pose", "41", "--duration", "0.1"]) == 2
    one_error_line(capsys, "--pose 41: the data hold 40 configurations")


def test_demo_view_serves_the_written_folder(tmp_path, capsys):
    """`pincal demo --view --port P` serves on P the view of the folder it just wrote; SIGTERM stops it (exit 0)."""
    import signal
    import sys
    import threading
    import time
    import urllib.request

    with socket.socket() as probe:  # a free port
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    base = f"http://127.0.0.1:{port}/pincal/"
    seen: dict[str, object] = {}
    main_thread = threading.main_thread().ident
    previous = signal.getsignal(signal.SIGTERM)

    def visit() -> None:  # a user: wait for the printed address, read the page and the state, stop the server
        deadline = time.monotonic() + 120
        printed = sys.stdout  # capsys's buffer (the server listens before the page has its title)
        while time.monotonic() < deadline and base not in printed.getvalue():
            time.sleep(0.2)
        while time.monotonic() < deadline and "page" not in seen:
            try:
                seen["page"] = urllib.request.urlopen(base, timeout=5).read().decode()
                seen["state"] = json.loads(urllib.request.urlopen(base + "state", timeout=5).read())
            except OSError:
                time.sleep(0.2)
        # SIGTERM once `serve` has turned it into KeyboardInterrupt; else SIGINT (main returns 130)
        stop = signal.SIGTERM if signal.getsignal(signal.SIGTERM) is not previous else signal.SIGINT
        signal.pthread_kill(main_thread, stop)

    visitor = threading.Thread(target=visit, daemon=True)
    visitor.start()
    try:
        code = main(["demo", "--out", str(tmp_path / "v"), "--quiet", "--view", "--port", str(port)])
    finally:
        visitor.join(timeout=30)
        signal.signal(signal.SIGTERM, previous)
    assert code == 0 and "page" in seen, capsys.readouterr().err
    assert f"open http://127.0.0.1:{port}/pincal/" in capsys.readouterr().out
    assert "<title>pincal: nominal vs calibrated, errors magnified x200 (nominal) and x5000" in seen["page"]
    assert (tmp_path / "v" / "report.json").is_file()  # the folder written, then served
    assert seen["state"]["summary"].startswith("all 160 poses: mean position error nominal 0.6")
    assert seen["state"]["caption"].startswith("pose 1 of 160 (identification)")


@pytest.mark.real_plots
def test_a_position_only_result_folder_gets_its_figures_drawn(tmp_path):
    """Position-only rows, split: every figure of the folder is drawn (a real PNG of its size), not a placeholder."""
    from matplotlib.image import imread

    data, out = tmp_path / "p.csv", tmp_path / "out"
    assert main(["simulate", "--poses", "30", "--position-only", "--out", str(data), "--quiet"]) == 0
    argv = ["calibrate", "--data", str(data), "--split", "20", "--method", "lm", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert len(report["files"]["plots"]) == 6 and report["identification"]["after"]["acae_deg"] is None
    for name in report["files"]["plots"]:
        assert imread(out / name).shape[0] > 200, name  # drawn, not a 1 x 1 placeholder


def test_calibrate_tracker_frame_data_with_outliers(tmp_path):
    """--frame tracker estimates the registration; --outliers reject lists the gross rows."""
    from dataclasses import replace

    from pincal import lie
    from pincal.measurements import write_measurements

    path = tmp_path / "base.csv"
    argv = ["simulate", "--poses", "60", "--seed", "5", "--outliers", "3", "--out", str(path), "--quiet"]
    assert main(argv) == 0
    poe, _ = load_default()
    data = read_measurements(path, poe)
    T_tb = lie.exp6(np.array([1.5, -0.4, 0.2, 0.1, 0.05, 2.0]))  # tracker 1.5 m away, turned 2 rad
    moved = replace(data, positions=lie.act(T_tb, data.positions), rotations=T_tb[:3, :3] @ data.rotations)
    tracker_csv = tmp_path / "tracker.csv"
    write_measurements(tracker_csv, moved, joint_unit="deg", length_unit="mm", comment="simulated, tracker frame")
    out = tmp_path / "out"
    argv = ["calibrate", "--data", str(tracker_csv), "--frame", "tracker", "--outliers", "reject", "--method", "lm"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["frame"] == "tracker" and report["outliers"]["n_rejected"] == 3
    np.testing.assert_allclose(report["tracker_from_base"], T_tb, atol=1e-3)
    # the noise floor: the truth (simulate's Table 2 errors) on the rows kept, in the base frame
    truth = table2_truth(poe)
    rejected = [r["index"] for r in report["outliers"]["rejected"]]  # rows of the file given, in order
    kept = data.subset(np.setdiff1d(np.arange(len(data)), rejected))
    gross = np.linalg.norm(lie.act(truth.forward(data.joints), np.zeros(3)) - data.positions, axis=1) > 1e-3
    assert sorted(rejected) == np.flatnonzero(gross).tolist()  # the three 5 mm outliers simulate added
    floor = evaluate(truth, kept)
    assert report["identification"]["after"]["acpe_mm"] <= 1.05 * floor.acpe_mm
    from pincal.cli.view import scene_of_folder

    scene, _ = scene_of_folder(out)  # the view re-expresses the tracker rows in the base frame
    errors = np.linalg.norm(scene.predicted_calibrated - scene.measured, axis=1)
    truth_errors = np.linalg.norm(lie.act(truth.forward(data.joints), np.zeros(3)) - data.positions, axis=1)
    assert np.median(errors) <= 1.10 * np.median(truth_errors)  # the rows back in the base frame, to the noise
