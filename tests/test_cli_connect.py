"""Commands that connect: frames of a URDF, one configurations file between commands, a workspace, namespace."""

from __future__ import annotations

import csv
import json

import numpy as np
import pinocchio as pin
import pytest

import pincal
from pincal.cli import main
from pincal.kinematics.robots import TOOL_FRAME_WORDS, likely_tool_frames, load_robot, robot_urdf_path
from pincal.measurements import MeasurementSet
from pincal.measurements.configurations import read_configurations, read_targets, write_configurations
from pincal.measurements.datasets import tx60
from pincal.measurements.measurement_files import DataError, read_measurements
from pincal.measurements.simulation import floor_box


# ---------------------------------------------------------------------- 1. frames
def urdf_tool_frames(robot: str) -> list[str]:
    """The likely tool frames read from the URDF file by yourdfpy, not Pinocchio: the leaf links a joint moves.

    A leaf link is no joint's parent; it moves when the path from the root to it holds a
    non-fixed joint. Names holding a word of ``TOOL_FRAME_WORDS`` come first, the rest in the
    file's order (the documented rule).
    """
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(robot_urdf_path(robot)), load_meshes=False, build_scene_graph=False)
    joint_to = {j.child: j for j in urdf.robot.joints}
    parents = {j.parent for j in urdf.robot.joints}

    def moves(link: str) -> bool:
        while link in joint_to:
            if joint_to[link].type != "fixed":
                return True
            link = joint_to[link].parent
        return False

    leaves = [link.name for link in urdf.robot.links if link.name not in parents and moves(link.name)]
    tool_like = [name for name in leaves if any(w in name.lower() + "_" for w in TOOL_FRAME_WORDS)]
    return tool_like + [name for name in leaves if name not in tool_like]


def test_info_frames_of_a_urdf_lists_likely_tool_frames_first(capsys):
    """`info --urdf U --frames` lists every frame of the URDF; the likely tool frames (moving leaf links) first."""
    urdf = str(robot_urdf_path("panda"))
    assert urdf_tool_frames("panda") == ["panda_hand_tcp", "panda_leftfinger", "panda_rightfinger"]  # the helper
    for robot in ("panda", "ur10", "tx60", "ur5"):
        assert likely_tool_frames(load_robot(robot)) == urdf_tool_frames(robot), robot
    assert main(["info", "--urdf", urdf, "--frames"]) == 0
    out = capsys.readouterr().out
    assert f"likely tool frames: {', '.join(urdf_tool_frames('panda'))}\n" in out
    model = load_robot("panda")
    listed = [line.split()[1] for line in out.splitlines()[4:] if line.strip()]  # after the header and its rule
    assert listed == [f.name for f in model.frames] and len(listed) == model.nframes
    assert main(["info", "--urdf", urdf]) == 0  # no tool frame known: the frames, and what to give
    out = capsys.readouterr().out
    assert "panda_link3" in out and "give --tool-frame" in out
    assert main(["info", "--urdf", urdf, "--list"]) == 2
    assert "give --frames" in capsys.readouterr().err


def test_every_give_tool_frame_error_lists_the_likely_frames(tmp_path, capsys):
    """A command on a URDF without --tool-frame names the likely tool frames; a wrong frame lists them first."""
    urdf = str(robot_urdf_path("panda"))
    assert main(["simulate", "--urdf", urdf, "--out", str(tmp_path / "s.csv")]) == 2
    err = capsys.readouterr().err
    assert "give --tool-frame" in err and "likely tool frames: panda_hand_tcp" in err and "--frames" in err
    assert main(["info", "--urdf", urdf, "--tool-frame", "hand"]) == 2
    likely = urdf_tool_frames("panda")
    expected = likely + [f.name for f in load_robot("panda").frames if f.name not in likely]
    listed = capsys.readouterr().err.split("valid frames: ")[1].strip()
    assert len(expected) == 26 and listed == ", ".join(expected)  # all of them (the message shows up to 40)


# ---------------------------------------------------------------------- 2. one configurations format
def test_select_poses_output_feeds_select_poses_simulate_and_compensate(tmp_path, capsys):
    """The file select-poses writes is read by select-poses --candidates, simulate --configurations, compensate."""
    first = tmp_path / "chosen.csv"
    assert main(["select-poses", "--k", "30", "--n-candidates", "300", "--out", str(first)]) == 0
    chosen = read_configurations(first, tx60())
    assert chosen.joints is not None and chosen.joints.shape == (30, 6) and chosen.candidates is not None
    again = tmp_path / "again.csv"
    assert main(["select-poses", "--k", "12", "--candidates", str(first), "--out", str(again)]) == 0
    sub = read_configurations(again, tx60())
    assert sub.candidates is not None and set(sub.candidates) <= set(chosen.candidates)  # the original numbers
    for q, c in zip(sub.joints, sub.candidates, strict=True):
        np.testing.assert_allclose(q, chosen.joints[list(chosen.candidates).index(c)], atol=1e-12)
    data = tmp_path / "d.csv"
    assert main(["simulate", "--configurations", str(first), "--out", str(data), "--quiet"]) == 0
    measured = read_measurements(data, tx60())
    np.testing.assert_allclose(measured.joints, chosen.joints, atol=1e-12)
    assert measured.is_simulated and "30 given configurations" in data.read_text()
    result = tmp_path / "r"
    assert main(["calibrate", "--data", str(data), "--split", "20", "--out", str(result), "--quiet"]) == 0
    capsys.readouterr()
    code = main(["compensate", str(result), "--targets", str(first), "--out", str(tmp_path / "c.csv")])
    # exit 1 exactly when a target is not ok; no ok command leaves the URDF's joint limits (checked from the file)
    lines = (tmp_path / "c.csv").read_text().splitlines()
    rows = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    joints = np.radians([[float(r[f"q{i}[deg]"]) for i in range(1, 7)] for r in rows])
    model = load_robot("tx60")
    outside = np.any((joints < model.lowerPositionLimit) | (joints > model.upperPositionLimit), axis=1)
    ok = np.array([r["status"] == "ok" for r in rows])
    assert len(rows) == 30 and not np.any(ok & outside)  # a command beyond a limit is never "ok"
    assert code == (0 if ok.all() else 1) and f"30 targets: {int(ok.sum())} ok" in capsys.readouterr().out
    assert not ok.all()  # selected poses sit at limits and near singularities: some corrections are refused
    report = json.loads((result / "report.json").read_text())
    assert report["split"] == {"identification_configurations": 20, "seed": 0}


def test_configurations_file_round_trip_and_errors(tmp_path):
    """write_configurations reads back to the same joints; a bad candidate cell names line and column."""
    poe = tx60()
    Q = poe.random_configurations(5, np.random.default_rng(1))
    path = write_configurations(tmp_path / "c.csv", poe, Q, candidates=[4, 3, 2, 1, 0], comment="test")
    got = read_targets(path, poe)
    np.testing.assert_allclose(got.joints, Q, atol=1e-13)
    assert list(got.candidates) == [4, 3, 2, 1, 0] and list(got.rows) == [3, 4, 5, 6, 7]
    text = path.read_text().replace(",2\n", ",2.5\n")
    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(DataError, match=r"line 5, column 'candidate': '2.5': expected an integer index"):
        read_configurations(tmp_path / "bad.csv", poe)
    (tmp_path / "poses.csv").write_text("x,y,z,qx,qy,qz,qw\n0,0,0.5,0,0,0,1\n")
    assert read_targets(tmp_path / "poses.csv", poe).poses is not None
    with pytest.raises(DataError, match="columns x, y, z, qx, qy, qz, qw: expected joint columns"):
        read_configurations(tmp_path / "poses.csv", poe)  # configurations are joints, not poses
    (tmp_path / "typo.csv").write_text("q1,q2,q3,q4,q5,q6,convergd\n0,0,0,0,0,0,1\n")
    with pytest.raises(DataError, match="column 'convergd': unknown column"):
        read_configurations(tmp_path / "typo.csv", poe)  # what pincal does not write is still an error


def test_every_pincal_file_with_joints_feeds_back(tmp_path, capsys):
    """Measurement files and compensate's output feed back as configurations; the columns read past are named."""
    poe = tx60()
    full, points = tmp_path / "full.csv", tmp_path / "points.csv"
    assert main(["simulate", "--poses", "12", "--out", str(full), "--quiet"]) == 0
    assert main(["simulate", "--poses", "12", "--position-only", "--out", str(points), "--quiet"]) == 0
    measured = read_measurements(full, poe)
    got = read_configurations(full, poe)
    np.testing.assert_allclose(got.joints, measured.joints, atol=1e-13)
    assert got.ignored == ("x[mm]", "y[mm]", "z[mm]", "qx", "qy", "qz", "qw") and got.poses is None
    assert read_configurations(points, poe).ignored == ("x[mm]", "y[mm]", "z[mm]")
    assert "sigma 0.01 mm per axis" in points.read_text() and " deg per axis" not in points.read_text()
    as_targets = read_targets(points, poe)  # no full pose: the joints are the targets
    assert as_targets.poses is None and as_targets.ignored == ("x[mm]", "y[mm]", "z[mm]")
    # compensate's output holds the commands, and its per-target results are read past
    result = tmp_path / "r"
    assert main(["calibrate", "--data", str(full), "--method", "lm", "--error-model", "revolute", "--prior", "none",
                 "--compliance", "none", "--out", str(result), "--quiet"]) == 0  # fmt: skip
    commands = tmp_path / "c.csv"
    assert main(["compensate", str(result), "--targets", str(full), "--out", str(commands)]) in (0, 1)
    again = read_configurations(commands, poe)
    written = np.radians([[float(c) for c in line.split(",")[:6]] for line in commands.read_text().splitlines()[4:]])
    np.testing.assert_allclose(again.joints, written, atol=1e-13)
    assert again.ignored[0] == "converged" and again.ignored[-1] == "status" and len(again.ignored) == 7
    capsys.readouterr()
    assert main(["simulate", "--configurations", str(commands), "--out", str(tmp_path / "s.csv")]) == 0
    assert f"{commands}: columns not used here: converged, outside_limits" in capsys.readouterr().err
    assert main(["select-poses", "--candidates", str(commands), "--k", "3", "--out", str(tmp_path / "k.csv")]) == 0
    assert main(["compensate", str(result), "--targets", str(commands), "--out", str(tmp_path / "c2.csv")]) in (0, 1)
    assert "columns not used here: converged" in capsys.readouterr().err


# ---------------------------------------------------------------------- 7. workspace
def test_z_min_and_box_keep_the_tool_above_the_floor(tmp_path, capsys):
    """Simulate and select-poses on a UR10 with --z-min keep every tool origin above it; --box bounds all axes."""
    ur10 = pincal.PoeModel.from_pinocchio(load_robot("ur10"), "tool0")
    data = tmp_path / "d.csv"
    assert main(["simulate", "ur10", "--poses", "50", "--z-min", "-100", "--out", str(data), "--quiet"]) == 0
    z = read_measurements(data, ur10).positions[:, 2]
    assert z.min() >= -0.1 and "tool origin z >= -0.1 m" in data.read_text()
    free = tmp_path / "free.csv"
    assert main(["simulate", "ur10", "--poses", "50", "--z-min", "none", "--out", str(free)]) == 0
    assert read_measurements(free, ur10).positions[:, 2].min() < -0.1  # without a floor it is crossed
    assert "random poses anywhere inside the joint limits" in capsys.readouterr().err
    out = tmp_path / "sel.csv"
    box = ["--box", "-800", "-800", "0", "800", "800", "1200"]
    assert main(["select-poses", "ur10", "--k", "20", "--n-candidates", "300", *box, "--out", str(out)]) == 0
    p = ur10.forward(read_configurations(out, ur10).joints)[:, :3, 3]
    assert np.all(p >= [-0.8, -0.8, 0.0]) and np.all(p <= [0.8, 0.8, 1.2])
    assert "tool origin in the box" in out.read_text()
    bad = ["simulate", "--configurations", str(out), "--z-min", "5000", "--out", str(tmp_path / "x.csv")]
    assert main(["simulate", "ur10", *bad[1:]]) == 2
    assert main(["select-poses", "--k", "3", "--box", "0", "0", "0", "0", "1", "1", "--out", str(tmp_path / "y")]) == 2


def test_random_poses_stay_above_the_robots_floor_by_default(tmp_path, capsys):
    """Without --z-min or --box, random poses keep the tool above the root frame's xy plane, and say so."""
    ur5 = pincal.PoeModel.from_pinocchio(load_robot("ur5"), "tool0")
    out = tmp_path / "sel.csv"
    assert main(["select-poses", "ur5", "--k", "8", "--n-candidates", "60", "--out", str(out)]) == 0
    assert "tool origin z >= 0 mm (base frame), above the robot's floor" in capsys.readouterr().out
    assert ur5.forward(read_configurations(out, ur5).joints)[:, 2, 3].min() >= 0
    data = tmp_path / "d.csv"
    assert main(["simulate", "ur5", "--poses", "20", "--out", str(data)]) == 0
    assert "--z-min none for no limit" in capsys.readouterr().err
    assert read_measurements(data, ur5).positions[:, 2].min() >= 0 and "tool origin z >= 0 m" in data.read_text()
    tx60_floor = floor_box(tx60())  # base frame: the shoulder, 375 mm above base_link's floor
    assert tx60_floor is not None and tx60_floor[0][2] == pytest.approx(-0.375, abs=1e-9)
    model = load_robot("tx60")
    placement = pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0, 0), np.zeros(3))
    model.addFrame(pin.Frame("tilted", 0, 0, placement, pin.FrameType.OP_FRAME))
    assert floor_box(pincal.PoeModel.from_pinocchio(model, "flange", "tilted")) is None  # no floor height there


# ---------------------------------------------------------------------- 4, 6, 8
def test_demo_refuses_an_existing_folder_before_printing(tmp_path, capsys):
    """`pincal demo` into an existing folder fails before its banner."""
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("mine")
    assert main(["demo", "--out", str(tmp_path / "x")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "exists" in captured.err
    assert (tmp_path / "x" / "keep.txt").read_text() == "mine"


def test_demo_runs_again_over_its_own_untouched_result(demo_folder, tmp_path, capsys):
    """A second `pincal demo` replaces the first one's folder; one with a file of the user's, or edited, stays."""
    import os
    import shutil

    out = tmp_path / "pincal-demo"
    shutil.copytree(demo_folder, out)  # copy2: the files keep their times
    assert main(["demo", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "replacing" in captured.err and "previous pincal demo" in captured.err
    assert (out / "report.json").is_file() and "results in" in captured.out
    (out / "notes.txt").write_text("mine")
    assert main(["demo", "--out", str(out)]) == 2
    assert "it holds notes.txt, which pincal did not write" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    urdf = out / "calibrated.urdf"
    later = (out / "report.json").stat().st_mtime_ns + 10**9
    os.utime(urdf, ns=(later, later))  # edited after the run
    assert main(["demo", "--out", str(out)]) == 2
    assert "calibrated.urdf changed after the run" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "report.json").write_text('{"robot": {"name": "ur5", "urdf": null}, "files": {}}')
    assert main(["demo", "--out", str(other)]) == 2
    assert "its report is not that of the embedded TX60 campaign" in capsys.readouterr().err


def test_measurement_set_from_poses_and_a_clean_namespace():
    """from_poses takes (N, 4, 4) or pin.SE3 lists; the namespace holds only __all__ (no importlib leaks)."""
    poe = tx60()
    Q = poe.random_configurations(4, np.random.default_rng(2))
    T = poe.forward(Q)
    a = MeasurementSet.from_poses(Q, T)
    b = MeasurementSet.from_poses(Q, [pin.SE3(t) for t in T])
    np.testing.assert_allclose(a.positions, T[:, :3, 3])
    np.testing.assert_allclose(b.rotations, T[:, :3, :3])
    with pytest.raises(pincal.InputError, match="from_poses"):
        MeasurementSet(Q, [pin.SE3(t) for t in T])
    with pytest.raises(pincal.ShapeError, match=r"\(N, 4, 4\)"):
        MeasurementSet.from_poses(Q, T[:, :3])
    skewed = T.copy()
    skewed[1, :3, :3] *= 1.01
    with pytest.raises(pincal.InputError, match="pose 1"):
        MeasurementSet.from_poses(Q, skewed)
    import types

    public = {n for n in dir(pincal) if not n.startswith("_") and not isinstance(getattr(pincal, n), types.ModuleType)}
    modules = {n for n in pincal.__all__ if isinstance(getattr(pincal, n), types.ModuleType)}  # pincal.lie
    assert public == set(pincal.__all__) - {"__version__"} - modules
    assert not hasattr(pincal, "version") and not hasattr(pincal, "PackageNotFoundError")


def test_sources_say_simulated_once_and_tables_have_no_negative_zero(tmp_path, capsys):
    """A simulated file read back has one "simulated" label; info tables never print -0.000."""
    data = tmp_path / "d.csv"
    assert main(["simulate", "--poses", "10", "--out", str(data), "--quiet"]) == 0
    source = read_measurements(data, tx60()).source
    assert source.startswith(f"simulated, read from {data}: ")
    assert "simulated" not in source.removeprefix(f"simulated, read from {data}: ").lower()
    assert main(["info", "ur10"]) == 0
    out = capsys.readouterr().out
    assert not any(cell.strip("(),").startswith("-0.0") and float(cell.strip("(),")) == 0 for cell in out.split())


def test_error_model_name_states_its_count():
    """poe42 on a 7-joint arm says 6n + 6 = 48 parameters."""
    panda = pincal.PoeModel.from_pinocchio(load_robot("panda"), "panda_hand_tcp")
    assert pincal.make_error_model("poe42", panda).describe() == "poe42 (6n + 6 = 48 parameters for 7 joints)"


def test_every_option_with_a_default_states_it_in_its_help():
    """Each option that has a default value says "default" in its --help text."""
    import argparse

    from pincal.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, command in sub.choices.items():
        for action in command._actions:
            flags = isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction))
            if flags or not action.option_strings or action.default in (None, argparse.SUPPRESS):
                continue
            if "default" not in (action.help or ""):
                missing.append(f"{name} {action.option_strings[0]}")
    assert not missing, missing


def test_view_pose_number_is_the_api_pose_number(demo_folder, monkeypatch):
    """`pincal view DIR --pose 3` hands pose number 3 to the view, as CalibrationView.show_pose(3) takes it."""
    import pincal.cli.view as view_command

    served = {}

    def fake_serve(scene, urdf, port=None, pose=1, duration=None, package_dirs=None):
        served["pose"] = pose
        return 0

    monkeypatch.setattr(view_command, "serve", fake_serve)
    assert main(["view", str(demo_folder)]) == 0 and served["pose"] == 1  # the first pose is number 1
    assert main(["view", str(demo_folder), "--pose", "3"]) == 0 and served["pose"] == 3
