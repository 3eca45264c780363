"""The calibrated robot out: Pinocchio model, URDF export with its sidecar, and reloading both."""

from __future__ import annotations

import difflib
import functools
import hashlib
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_poe, pinocchio_tool_poses
from lxml import etree

import pincal
from pincal import lie
from pincal.cli import main
from pincal.exceptions import InputError
from pincal.measurements.datasets import load_default
from pincal.measurements.simulation import random_truth, simulate_campaign
from pincal.output.export import (
    default_sidecar_path,
    export_urdf,
    load_calibrated,
    matrix_from_rpy,
    model_deviation,
    nearest_urdf_model,
    rpy_from_matrix,
)
from pincal.output.result_files import save_report

N_CONFIGS = 1000


@functools.cache
def calibrated(robot: str, error_model: str) -> pincal.IdentificationResult:
    """A rigid calibration of the TX60 (embedded data) or the Panda (simulated truth), cached per session."""
    if robot == "tx60":
        nominal, mset = load_default()
        return pincal.calibrate(nominal, mset, method="lm", error_model=error_model, compliance=None)
    nominal = cached_poe(robot)
    truth, _ = random_truth(nominal, 11, error_model=error_model)
    campaign = simulate_campaign(nominal, truth, n_poses=80, seed=12)
    return pincal.calibrate(nominal, campaign.measurements, method="lm", error_model=error_model, compliance=None)


def exported(tmp_path: Path, robot: str, error_model: str) -> tuple[pincal.IdentificationResult, pincal.ExportReport]:
    result = calibrated(robot, error_model)
    report = export_urdf(result, pincal.robot_urdf_path(robot), tmp_path / f"{robot}_{error_model}.urdf")
    return result, report


def max_pose_gap(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """Largest position [m] and orientation [rad] difference of two pose stacks."""
    position = float(np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1).max())
    angle = float(np.linalg.norm(lie.log3(A[:, :3, :3] @ np.swapaxes(B[:, :3, :3], 1, 2)), axis=1).max())
    return position, angle


def yourdfpy_tool_poses(urdf: Path, poe: pincal.PoeModel, Q: np.ndarray) -> np.ndarray:
    """Tool poses in the base frame by yourdfpy's own forward kinematics, one configuration at a time."""
    import yourdfpy

    robot = yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=False, load_collision_meshes=False)
    base = poe.base_frame if poe.base_frame != "universe" else robot.base_link
    out = np.empty((len(Q), 4, 4))
    for k, q in enumerate(Q):
        robot.update_cfg(dict(zip(poe.joint_names, q, strict=True)))
        out[k] = robot.get_transform(poe.tool_frame, base)
    return out


@pytest.mark.parametrize("robot", ["tx60", "panda", "ur5"])
def test_urdf_structure_is_the_one_yourdfpy_reads(robot):
    """The export's own URDF reading (lxml) gives yourdfpy's parent links, types, child joints and mesh names."""
    import yourdfpy

    from pincal.output.export import _urdf_structure

    path = pincal.robot_urdf_path(robot)
    theirs = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
    ours = _urdf_structure(path)
    assert ours.parent_link == {j.name: j.parent for j in theirs.robot.joints}
    assert ours.joint_type == {j.name: j.type for j in theirs.robot.joints}
    assert ours.joint_of_child == {j.child: j.name for j in theirs.robot.joints}
    shapes = [s for link in theirs.robot.links for s in link.visuals + link.collisions]
    meshes = [s.geometry.mesh.filename for s in shapes if s.geometry is not None and s.geometry.mesh is not None]
    assert ours.mesh_paths == tuple(dict.fromkeys(meshes))
    assert len(ours.parent_link) >= 6


# ---------------------------------------------------------------------- Pinocchio model
@pytest.mark.parametrize("error_model", ["poe42", "revolute"])
def test_to_pinocchio_reproduces_calibrated_models(error_model):
    """result.model.to_pinocchio() at to_q(theta) gives the calibrated tool poses to 1e-12, both error models."""
    result = calibrated("tx60", error_model)
    Q = result.model.random_configurations(N_CONFIGS, rng=1)
    rebuilt = result.model.to_pinocchio()
    gap = max_pose_gap(result.model.forward(Q), pinocchio_tool_poses(result.model, rebuilt, Q))
    assert max(gap) < 1e-12


# ---------------------------------------------------------------------- round trips
@pytest.mark.parametrize("robot", ["tx60", "panda"])
def test_revolute_export_round_trips_in_pinocchio_and_yourdfpy(tmp_path, robot):
    """A revolute-model URDF reloaded in Pinocchio and in yourdfpy gives the calibrated tool poses to 1e-9."""
    result, report = exported(tmp_path, robot, "revolute")
    model = result.model
    Q = model.random_configurations(N_CONFIGS, rng=2)
    reloaded = pin.buildModelFromUrdf(str(report.urdf))
    assert max(max_pose_gap(model.forward(Q), pinocchio_tool_poses(model, reloaded, Q))) <= 1e-9
    assert max(max_pose_gap(model.forward(Q), yourdfpy_tool_poses(report.urdf, model, Q))) <= 1e-9
    assert report.urdf_exact and report.urdf_only.max_mm < 1e-9
    assert max(report.round_trip_position_m, report.round_trip_angle_rad) <= 1e-12


@pytest.mark.parametrize("robot", ["tx60", "panda"])
def test_poe42_export_sidecar_restores_the_exact_model(tmp_path, robot):
    """URDF + sidecar restore the 42-parameter model to 1e-9; the URDF alone is the nearest revolute model."""
    result, report = exported(tmp_path, robot, "poe42")
    model = result.model
    assert report.sidecar == default_sidecar_path(report.urdf) and report.sidecar.is_file()
    Q = model.random_configurations(N_CONFIGS, rng=3)
    restored = load_calibrated(report.urdf)
    assert max(max_pose_gap(model.forward(Q), restored.forward(Q))) <= 1e-9
    nearest, residues = nearest_urdf_model(model)
    alone = pincal.PoeModel.from_pinocchio(pin.buildModelFromUrdf(str(report.urdf)), model.tool_frame, model.base_frame)
    assert max(max_pose_gap(nearest.forward(Q), alone.forward(Q))) <= 1e-9
    assert max(max_pose_gap(nearest.forward(Q), yourdfpy_tool_poses(report.urdf, model, Q))) <= 1e-9
    # The URDF joints are pure: unit axes, no pitch; the sidecar holds the gains and pitches.
    np.testing.assert_allclose(np.linalg.norm(alone.twists[:, 3:], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", alone.twists[:, :3], alone.twists[:, 3:]), 0.0, atol=1e-12)
    sidecar = json.loads(report.sidecar.read_text())
    assert sidecar["format"] == "pincal-calibration-sidecar" and sidecar["format_version"] == 1
    np.testing.assert_allclose([j["gain"] for j in sidecar["joints"]], model.gains, rtol=0, atol=1e-15)
    pitches = np.einsum("ij,ij->i", model.twists[:, :3], model.twists[:, 3:]) / model.gains**2
    np.testing.assert_allclose([j["pitch_m_per_rad"] for j in sidecar["joints"]], pitches, rtol=1e-12, atol=1e-18)
    assert [r.gain for r in residues] == [j["gain"] for j in sidecar["joints"]]
    # The report's URDF-only figures: the written file reloaded by Pinocchio against the calibrated
    # model on the same 1000 configurations, computed here; between exact and the nominal URDF.
    Q = model.random_configurations(N_CONFIGS, rng=0)
    reloaded = pin.buildModelFromUrdf(str(report.urdf))  # driven by the joint readings, as a URDF user does
    T_model, T_urdf = model.forward(Q), pinocchio_tool_poses(result.nominal, reloaded, Q)
    gaps_mm = np.linalg.norm(T_model[:, :3, 3] - T_urdf[:, :3, 3], axis=1) * 1e3
    angles = np.degrees(np.linalg.norm(lie.log3(T_model[:, :3, :3] @ np.swapaxes(T_urdf[:, :3, :3], 1, 2)), axis=1))
    u = report.urdf_only
    expected = [gaps_mm.mean(), gaps_mm.max(), angles.max()]
    np.testing.assert_allclose([u.acpe_mm, u.max_mm, u.max_deg], expected, rtol=1e-6)
    assert not report.urdf_exact and u.acpe_mm > 1e-3  # gains and pitches dropped: not exact
    assert u.acpe_mm < model_deviation(model, result.nominal, N_CONFIGS, 0).acpe_mm  # closer than the nominal URDF


# ---------------------------------------------------------------------- what changes in the file
@pytest.mark.parametrize(("robot", "error_model"), [("tx60", "poe42"), ("panda", "revolute")])
def test_only_the_chain_origins_change(tmp_path, robot, error_model):
    """Byte for byte, the output is the input plus one comment and the chain's and tool joint's <origin> lines."""
    _, report = exported(tmp_path, robot, error_model)
    source = pincal.robot_urdf_path(robot)
    before, after = source.read_text().splitlines(), report.urdf.read_text().splitlines()
    changed_lines = []
    for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(None, before, after, autojunk=False).get_opcodes():
        if tag == "insert":
            assert [line.strip()[:4] for line in after[j1:j2]] == ["<!--"] and j1 <= 1
        elif tag == "replace":
            assert i2 - i1 == j2 - j1
            changed_lines += list(zip(before[i1:i2], after[j1:j2], strict=True))
        else:
            assert tag == "equal"
    assert all(a.strip().startswith("<origin") and b.strip().startswith("<origin") for a, b in changed_lines)
    assert len(changed_lines) == len(report.changed_joints) == cached_poe(robot).n_joints + 1
    # Element for element: every joint not listed, every link, mesh path and material is identical.
    old, new = etree.parse(str(source)).getroot(), etree.parse(str(report.urdf)).getroot()
    for a, b in zip(old, new, strict=True):
        if a.tag == "joint" and a.get("name") in report.changed_joints:
            for x, y in zip(a, b, strict=True):
                assert x.tag == y.tag and (x.tag == "origin" or etree.tostring(x) == etree.tostring(y))
        else:
            assert etree.tostring(a) == etree.tostring(b)
    assert before.count("package://") == after.count("package://") and report.relative_mesh_paths == ()


@pytest.mark.parametrize(("robot", "error_model"), [("tx60", "poe42"), ("tx60", "revolute"), ("panda", "poe42")])
def test_joint_frames_move_by_the_identified_errors_only(tmp_path, robot, error_model):
    """Each joint frame turns by the axis tilt only and its origin moves by its distance to the new axis line."""
    result, report = exported(tmp_path, robot, error_model)
    nominal = result.nominal
    urdf = pincal.PoeModel.from_pinocchio(
        pin.buildModelFromUrdf(str(report.urdf)), nominal.tool_frame, nominal.base_frame
    )
    nearest, _ = nearest_urdf_model(result.model)
    for k in range(nominal.n_joints):
        old, new = nominal.joint_frames[k], urdf.joint_frames[k]
        w0, w = nominal.twists[k, 3:], nearest.twists[k, 3:]
        tilt = np.arctan2(np.linalg.norm(np.cross(w0, w)), w0 @ w)
        turn = np.linalg.norm(lie.log3(new[:3, :3] @ old[:3, :3].T))
        np.testing.assert_allclose(turn, tilt, rtol=1e-9, atol=1e-13)
        dv, dw = nearest.twists[k, :3] - nominal.twists[k, :3], w - w0
        p0 = old[:3, 3]
        distance = np.linalg.norm(nearest.twists[k, :3] - np.cross(p0, w))  # |v(p0)|: p0's distance to the line
        moved = np.linalg.norm(new[:3, 3] - p0)
        np.testing.assert_allclose(moved, distance, rtol=1e-9, atol=1e-13)
        assert moved <= np.linalg.norm(dv) + np.linalg.norm(p0) * np.linalg.norm(dw) + 1e-13
        assert tilt <= np.linalg.norm(result.model.twists[k, 3:] - w0) / (1 - 2e-2) + 1e-13
    # In the file itself: every changed origin moved by at most millimetres and milliradians.
    old_tree, new_tree = etree.parse(str(pincal.robot_urdf_path(robot))), etree.parse(str(report.urdf))
    for name in report.changed_joints:
        a, b = (t.find(f"joint[@name='{name}']/origin") for t in (old_tree, new_tree))
        xyz = [np.array(e.get("xyz").split(), dtype=float) for e in (a, b)]
        rpy = [np.array(e.get("rpy").split(), dtype=float) for e in (a, b)]
        assert np.linalg.norm(xyz[1] - xyz[0]) < 5e-3
        assert np.linalg.norm(lie.log3(matrix_from_rpy(rpy[1]) @ matrix_from_rpy(rpy[0]).T)) < 5e-3


def test_nominal_export_keeps_the_file(tmp_path):
    """Exporting the nominal model changes no origin: the output is the input plus the comment line."""
    nominal = cached_poe("tx60")
    report = export_urdf(nominal, pincal.robot_urdf_path("tx60"), tmp_path / "same.urdf")
    assert report.changed_joints == () and report.urdf_exact and report.error_model is None
    lines = report.urdf.read_text().splitlines()
    assert lines[1].startswith("<!-- calibrated by pincal") and "no joint origin changed" in lines[1]
    assert lines[:1] + lines[2:] == pincal.robot_urdf_path("tx60").read_text().splitlines()


# ---------------------------------------------------------------------- numbers
def test_rpy_round_trips_at_every_pitch():
    """rpy_from_matrix rebuilds the rotation (Pinocchio's rpyToMatrix) to 2e-15, also at pitch = +-pi/2."""
    rng = np.random.default_rng(4)
    angles = rng.uniform(-np.pi, np.pi, size=(3000, 3))
    angles[::3, 1] = np.pi / 2 * rng.choice([-1.0, 1.0], size=1000)
    angles[1::3, 1] = np.pi / 2 - 10.0 ** rng.uniform(-16, -4, size=1000)
    for rpy in angles:
        R = pin.rpy.rpyToMatrix(*rpy)
        out = rpy_from_matrix(R)
        assert np.abs(pin.rpy.rpyToMatrix(*out) - R).max() < 2e-15
        assert np.abs(matrix_from_rpy(out) - R).max() < 2e-15
        assert abs(out[1]) <= np.pi / 2


def test_prismatic_joint_with_rotation_round_trips(tmp_path):
    """A prismatic joint with gain and rotation restores to 1e-9; meshes relative to the input are flagged."""
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(
        """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/><link name="arm"/><link name="tip"/>
  <link name="carriage"><visual><geometry><mesh filename="meshes/carriage.stl"/></geometry></visual></link>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="carriage"/>
    <origin xyz="0.1 0 0.2" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="turn" type="continuous"><parent link="carriage"/><child link="arm"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.3 0 0"/></joint>
</robot>
"""
    )
    nominal = pincal.PoeModel.from_pinocchio(pin.buildModelFromUrdf(str(urdf)), "tip")
    model, _ = random_truth(nominal, 5, error_model="poe42")
    report = export_urdf(model, urdf, tmp_path / "out.urdf")
    assert report.changed_joints == ("slide", "turn", "tip_joint") and report.relative_mesh_paths == ()
    (tmp_path / "elsewhere").mkdir()
    away = export_urdf(model, urdf, tmp_path / "elsewhere" / "out.urdf")
    assert away.relative_mesh_paths == ("meshes/carriage.stl",) and "copy the meshes" in away.summary()
    assert '<origin xyz="' in report.urdf.read_text().split('name="turn"')[1].split("</joint>")[0]
    Q = model.random_configurations(N_CONFIGS, rng=6)
    assert max(max_pose_gap(model.forward(Q), load_calibrated(report.urdf).forward(Q))) <= 1e-9


# ---------------------------------------------------------------------- refusals
def test_bad_exports_are_refused_and_leave_no_file(tmp_path, monkeypatch):
    """Wrong URDF, existing output, output = input, a failing check: InputError or nothing written."""
    result = calibrated("tx60", "revolute")
    source = pincal.robot_urdf_path("tx60")
    digest = hashlib.sha256(source.read_bytes()).hexdigest()
    with pytest.raises(InputError, match="not the URDF of the calibrated robot"):
        export_urdf(result, pincal.robot_urdf_path("panda"), tmp_path / "x.urdf")
    with pytest.raises(InputError, match="would replace the input"):
        export_urdf(result, source, source, overwrite=True)
    with pytest.raises(InputError, match="does not exist"):
        export_urdf(result, source, tmp_path / "missing" / "x.urdf")
    (tmp_path / "x.urdf").write_text("old")
    with pytest.raises(InputError, match="exists"):
        export_urdf(result, source, tmp_path / "x.urdf")
    assert (tmp_path / "x.urdf").read_text() == "old"

    def broken(path):
        raise InputError(f"{path}: simulated failure")

    monkeypatch.setattr("pincal.output.export.load_checked_sidecar", lambda *args: broken(args[0]))
    with pytest.raises(InputError, match="simulated failure"):
        export_urdf(result, source, tmp_path / "y.urdf")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.urdf"]
    assert hashlib.sha256(source.read_bytes()).hexdigest() == digest


def test_tool_frame_on_a_moving_link_is_refused(tmp_path):
    """A tool frame that is a chain joint's child link cannot move in a URDF: the error says what to do."""
    poe = pincal.PoeModel.from_pinocchio(pincal.load_robot("tx60"), "link_6", "shoulder")
    moved = poe.replace_kinematics(poe.twists, poe.tool * pin.exp6(np.full(6, 1e-4)))
    with pytest.raises(InputError, match="not a link attached by a fixed joint"):
        export_urdf(moved, pincal.robot_urdf_path("tx60"), tmp_path / "x.urdf")


def test_calibrate_refuses_a_joint_frame_as_tool_before_fitting(tmp_path, capsys):
    """`calibrate --tool-frame wrist_3_link` (FIGAROH's UR10 frame) exits 2 before any fit, naming tool0 instead."""
    from pincal.cli import main

    data = tmp_path / "d.csv"
    chain = ["ur10", "--tool-frame", "wrist_3_link"]
    assert main(["simulate", *chain, "--out", str(data), "--poses", "12", "--position-only", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["calibrate", *chain, "--data", str(data), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "iterations" not in err, err  # one line, no progress bar: nothing was fitted
    assert "'wrist_3_link' is the frame of joint 'wrist_3_joint' itself" in err and "ee_link, tool0" in err
    assert not (tmp_path / "r").exists()
    from pincal.kinematics.robots import check_tool_frame

    check_tool_frame(pincal.load_robot("ur10"), "tool0")  # a link on a fixed joint passes


def test_load_calibrated_without_or_with_a_foreign_sidecar(tmp_path):
    """Without a sidecar the URDF's own chain is returned; a sidecar of another URDF is refused."""
    source = pincal.robot_urdf_path("tx60")
    alone = load_calibrated(source, tool_frame="flange", base_frame="shoulder")
    np.testing.assert_allclose(alone.twists, cached_poe("tx60").twists, atol=1e-15)
    with pytest.raises(InputError, match="give tool_frame"):
        load_calibrated(source)
    _, report = exported(tmp_path, "tx60", "poe42")
    with pytest.raises(InputError, match="differs by .* from the one this sidecar was written for"):
        load_calibrated(source, report.sidecar)
    with pytest.raises(InputError, match="the sidecar's tool_frame is 'flange'"):
        load_calibrated(report.urdf, tool_frame="link_6")
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(InputError, match="not a pincal sidecar"):
        load_calibrated(report.urdf, tmp_path / "bad.json")


# ---------------------------------------------------------------------- command line
def test_cli_export_writes_then_refuses_to_overwrite(tmp_path, capsys):
    """`pincal export DIR --out F` writes the URDF and sidecar; again without --force exits 2 in one line."""
    save_report(calibrated("tx60", "poe42"), tmp_path / "report.json", robot_name="tx60")
    out = tmp_path / "tx60_calibrated.urdf"
    assert main(["export", str(tmp_path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "URDF alone vs the calibrated model" in printed and "mm" in printed
    assert out.is_file() and default_sidecar_path(out).is_file()
    stamp = out.read_bytes()
    assert main(["export", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == stamp
    assert (
        main(["export", str(tmp_path), "--out", str(out), "--force", "--urdf-in", str(pincal.robot_urdf_path("tx60"))])
        == 0
    )
    assert main(["export", str(tmp_path / "nowhere"), "--out", str(tmp_path / "z.urdf")]) == 2
    assert "no such report" in capsys.readouterr().err


@pytest.mark.parametrize(
    "key, value",
    [
        ("gain", 0.0),
        ("gain", -1.0),
        ("gain", 1e308),
        ("gain", "NaN"),
        ("pitch_m_per_rad", "NaN"),
        ("urdf_twist", "NaN"),
    ],
)
def test_sidecars_with_impossible_values_are_refused(tmp_path, key, value):
    """Gains of 0, -1, 1e308 or NaN, a NaN pitch and a NaN URDF twist in a sidecar are refused, naming the joint."""
    _, report = exported(tmp_path, "tx60", "poe42")
    data = json.loads(report.sidecar.read_text())
    joint = data["joints"][2]
    if key == "urdf_twist":
        joint[key][0] = value
    else:
        joint[key] = value
    text = json.dumps(data).replace('"NaN"', "NaN")
    report.sidecar.write_text(text)
    with pytest.raises(InputError, match=r"joint .joint_3.: gain|NaN is not a number"):
        load_calibrated(report.urdf)
