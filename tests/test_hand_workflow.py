"""A sensor on the hand end to end: simulate, calibrate (API and CLI), report, export, view (SIMULATED data)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import cached_model

from pincal import calibrate, lie
from pincal.cli import main
from pincal.cli.common import sensor_pose_from_arguments
from pincal.exceptions import InputError
from pincal.identification.hand_campaigns import aligned_rms_mm, hand_versus_tracker
from pincal.measurements import read_measurements
from pincal.measurements.hand_simulation import inverse_kinematics, simulate_hand_campaign, wrap_into_limits
from pincal.measurements.simulation import TrackerNoise, random_truth

FAST = dict(method="lm", error_model="revolute", prior=None, compliance=None)


def test_hand_calibration_is_as_accurate_as_a_tracker_at_the_same_poses():
    """TX60, one target: the held-out error after a rigid fit is within 1.5x of a tracker's, far below nominal."""
    mount = np.eye(4)
    mount[2, 3] = 0.1
    c = hand_versus_tracker(cached_model("tx60"), "flange", "shoulder", mount, 40, 30, seed=0, **FAST)
    assert c.campaign.measurements.is_simulated
    assert c.hand_mm <= 1.5 * c.tracker_mm, (c.hand_mm, c.tracker_mm)
    assert c.hand_mm < c.nominal_mm / 50, (c.hand_mm, c.nominal_mm)
    assert c.hand.frame == "hand" and set(c.hand.kind_state) >= {"sensor_pose", "target_positions"}
    names = set(c.hand.fixed_parameters)
    assert {f"tool.{p}{a} [{u}]" for p, u in (("dv", "m"), ("dw", "rad")) for a in "xyz"} <= names
    assert len(names) == 12  # the tool (the mounting absorbs it) and the base (the target moves with it)


def test_aligned_error_forgives_the_base_and_optionally_the_scale():
    """aligned_rms_mm is 0 for points moved rigidly, the scale error's size without scale, 0 with it."""
    rng = np.random.default_rng(0)
    P = rng.normal(size=(40, 3))
    X = lie.exp6(rng.normal(size=6))
    assert aligned_rms_mm(P, lie.act(X, P)) < 1e-9
    assert aligned_rms_mm(1.001 * P, lie.act(X, P)) > 1.0
    assert aligned_rms_mm(1.001 * P, lie.act(X, P), scale=True) < 1e-9


def test_simulated_hand_readings_are_the_targets_in_the_true_sensor_frame(tx60):
    """Without noise each reading is the target in the true sensor frame; readings stay near the field of view."""
    truth, _ = random_truth(tx60, 1)
    mount = lie.exp6(np.array([0.0, 0.01, 0.12, 0.0, 0.3, 0.0]))
    true_mount = mount @ lie.exp6(np.full(6, 1e-3))
    c = simulate_hand_campaign(
        tx60, truth, mount, 12, 2, seed=3, noise=TrackerNoise(0.0, 0.0), orientation=True, true_sensor_pose=true_mount
    )
    m = c.measurements
    local = lie.inverse(truth.forward(m.joints) @ true_mount) @ c.targets[m.targets]
    np.testing.assert_allclose(m.positions, local[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(m.rotations, local[:, :3, :3], atol=1e-12)
    assert np.abs(m.positions).max() < 0.02 + 0.01  # the field of view, plus the truth's few-mm errors
    assert m.target_labels == ("T1", "T2") and m.is_simulated
    assert np.all((m.joints >= tx60.lower) & (m.joints <= tx60.upper))


def test_inverse_kinematics_reaches_poses_and_wraps_turns(tx60):
    """The damped least-squares IK reaches reachable poses from nearby starts; whole turns are wrapped into limits."""
    rng = np.random.default_rng(2)
    Q = tx60.random_configurations(10, rng) * 0.8
    got, error = inverse_kinematics(tx60, tx60.forward(Q), Q + rng.normal(scale=0.1, size=Q.shape))
    assert error.max() < 1e-10
    np.testing.assert_allclose(tx60.forward(got), tx60.forward(Q), atol=1e-9)
    turned = wrap_into_limits(tx60, Q + 2 * np.pi)  # joint 1's limits are +-pi: beyond them, brought back
    assert np.all((turned >= tx60.lower) & (turned <= tx60.upper))
    np.testing.assert_allclose(turned[:, 0], Q[:, 0], atol=1e-12)
    np.testing.assert_allclose(tx60.forward(turned), tx60.forward(Q), atol=1e-12)


def test_hand_plausibility_checks_do_not_misfire(tx60):
    """Hand readings spread over the sensor's field of view only: no scale-mismatch or other-frame warning."""
    truth, _ = random_truth(tx60, 4, angle_rad=3e-4, length_m=3e-4)
    mount = np.eye(4)
    mount[2, 3] = 0.1
    c = simulate_hand_campaign(tx60, truth, mount, 60, 1, seed=4)
    result = calibrate(tx60, c.measurements, frame="hand", sensor_pose=mount, **{**FAST, "error_model": "poe42"})
    codes = {w.code for w in result.warnings}
    assert not codes & {"scale-mismatch", "other-frame", "large-errors"}, codes
    assert result.identification_after.rms_mm < 0.03


@pytest.fixture(scope="module")
def hand_csv(tmp_path_factory):
    """`pincal simulate --frame hand`: one target, positions only, a sensor 120 mm along z turned 90 deg (SIMULATED)."""
    path = tmp_path_factory.mktemp("hand") / "hand.csv"
    pose = ["--sensor-pose", "0", "0", "120", "0", "0", "90"]
    args = ["simulate", "tx60", "--frame", "hand", "--out", str(path), "--poses", "50", "--position-only", *pose]
    assert main([*args, "--quiet"]) == 0
    return path


def test_cli_simulates_and_calibrates_a_sensor_on_the_hand(hand_csv, tmp_path, capsys):
    """`simulate --frame hand` writes a SIMULATED file; `calibrate --frame hand` reports the fit; `view` draws it."""
    text = hand_csv.read_text()
    assert text.startswith("# simulated data, not real measurements: a sensor on 'flange'")
    assert "calibrate with --frame hand" in text
    out = tmp_path / "res"
    fast = ["--method", "lm", "--error-model", "revolute", "--prior", "none", "--compliance", "none"]
    args = ["calibrate", "tx60", "--frame", "hand", "--data", str(hand_csv), "--split", "40", "--out", str(out)]
    assert main([*args, "--sensor-pose", "0", "0", "120", "0", "0", "90", *fast, "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["frame"] == "hand" and report["data"]["simulated"]
    state = report["kind_state"]
    assert state["target_labels"] == ["T1"] == report["target_labels"]
    pose = np.array(state["sensor_pose"])
    np.testing.assert_allclose(pose[:3, 3], [0, 0, 0.12], atol=5e-3)  # the truth's tool error shifts it a little
    np.testing.assert_allclose(pose[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=5e-3)
    assert report["validation"]["after"]["rms_mm"] < 0.05 < report["validation"]["before"]["rms_mm"]
    assert report["target_points_m"] is None and report["tracker_from_base"] is None
    assert main(["export", str(out), "--out", str(tmp_path / "x.urdf")]) == 0
    capsys.readouterr()
    assert main(["view", str(out), "--duration", "0"]) == 0  # the target drawn with the predictions around it
    assert "pincal view: pincal: nominal vs calibrated" in capsys.readouterr().out


def test_sensor_pose_arguments_parse_and_refuse(tmp_path, capsys):
    """--sensor-pose: mm and URDF rpy [deg] or a quaternion; a bad count or norm is a one-line error."""
    import argparse

    rpy = sensor_pose_from_arguments(argparse.Namespace(sensor_pose=[1, 2, 370, 0, 180, 0]))
    np.testing.assert_allclose(rpy, [[-1, 0, 0, 1e-3], [0, 1, 0, 2e-3], [0, 0, -1, 0.37], [0, 0, 0, 1]], atol=1e-12)
    quaternion = sensor_pose_from_arguments(argparse.Namespace(sensor_pose=[1, 2, 370, 0, 1, 0, 0]))
    np.testing.assert_allclose(quaternion, rpy, atol=1e-12)
    with pytest.raises(InputError, match="6 numbers"):
        sensor_pose_from_arguments(argparse.Namespace(sensor_pose=[1, 2, 3]))
    with pytest.raises(InputError, match="norm 1"):
        sensor_pose_from_arguments(argparse.Namespace(sensor_pose=[0, 0, 0, 0, 0, 0, 2]))
    data = tmp_path / "d.csv"
    assert main(["simulate", "tx60", "--out", str(data), "--poses", "10", "--quiet"]) == 0
    args = ["calibrate", "tx60", "--data", str(data), "--out", str(tmp_path / "r"), "--sensor-pose", "0", "0", "1"]
    assert main([*args, "0", "0", "0", "--quiet"]) == 2
    assert "frame 'base' takes no sensor_pose" in capsys.readouterr().err
    assert (
        main(["simulate", "tx60", "--out", str(tmp_path / "e.csv"), "--sensor-pose", "0", "0", "1", "0", "0", "0"]) == 2
    )
    assert "add --frame hand" in capsys.readouterr().err


def test_hand_rows_read_back_through_the_measurement_file(hand_csv, tx60):
    """The simulated hand file reads back as position-only rows of target T1 in mm (the readings, not tool points)."""
    m = read_measurements(hand_csv, tx60)
    assert len(m) == 50 and m.used_labels == ("T1",) and not m.has_orientation
    assert np.abs(m.positions).max() < 0.03
