"""The UR calibration file (ur_description's kinematics YAML): substituted into a UR5, it gives the calibrated tool0."""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from pincal import InputError, PoeModel, load_robot, robot_urdf_path
from pincal.cli import main
from pincal.kinematics.error_model import make_error_model
from pincal.kinematics.nearest_urdf import nearest_urdf_model
from pincal.output.export import export_urdf
from pincal.output.ros_kinematics import UR_JOINTS, UR_KEYS, ur_kinematics, write_ur_kinematics, yaml_number

N_CONFIGURATIONS = 200


@functools.cache
def ur5_urdf() -> Path:
    """example-robot-data's UR5 URDF (looked up once: the lookup loads the robot)."""
    return robot_urdf_path("ur5")


def substituted_urdf(source: Path, kinematics: Path, out: Path, prefix: str = "") -> Path:
    """The URDF ``source`` with the six UR joint origins replaced by the YAML's (what ur_macro.xacro does)."""
    entries = yaml.safe_load(kinematics.read_text())["kinematics"]
    tree = ET.parse(source)
    for joint_name, key in zip(UR_JOINTS, UR_KEYS, strict=True):
        joint = tree.getroot().find(f"joint[@name='{prefix}{joint_name}']")
        origin = joint.find("origin")
        e = entries[key]
        origin.set("xyz", f"{e['x']!r} {e['y']!r} {e['z']!r}")
        origin.set("rpy", f"{e['roll']!r} {e['pitch']!r} {e['yaw']!r}")
    tree.write(out)
    return out


def tool0_poses(urdf: Path, Q: np.ndarray) -> np.ndarray:
    """tool0 in the root frame by Pinocchio's forward kinematics of a URDF file, one configuration at a time."""
    model = pin.buildModelFromUrdf(str(urdf))
    data, frame = model.createData(), model.getFrameId("tool0")
    out = np.empty((len(Q), 4, 4))
    for k, q in enumerate(Q):
        pin.framesForwardKinematics(model, data, q)
        out[k] = data.oMf[frame].homogeneous
    return out


def pose_gaps(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and angle [rad] differences of two pose sets."""
    angle = [np.linalg.norm(pin.log3(a[:3, :3].T @ b[:3, :3])) for a, b in zip(A, B, strict=True)]
    return np.linalg.norm(A[:, :3, 3] - B[:, :3, 3], axis=1), np.array(angle)


@pytest.fixture(scope="module")
def ur5():
    """The nominal UR5 of example-robot-data (base: its root frame, tool: tool0)."""
    return PoeModel.from_pinocchio(load_robot("ur5"), "tool0")


def perturbed_origins_model(nominal: PoeModel, tmp_path: Path) -> PoeModel:
    """A calibrated UR5 (SIMULATED) whose truth is the URDF with its six joint origins moved by up to 2 mm / 2 mrad."""
    rng = np.random.default_rng(7)
    tree = ET.parse(ur5_urdf())
    for name in UR_JOINTS:
        origin = tree.getroot().find(f"joint[@name='{name}']/origin")
        xyz = np.array(origin.get("xyz").split(), dtype=float) + rng.uniform(-2e-3, 2e-3, 3)
        rpy = np.array(origin.get("rpy").split(), dtype=float) + rng.uniform(-2e-3, 2e-3, 3)
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
        origin.set("rpy", " ".join(repr(float(v)) for v in rpy))
    truth_urdf = tmp_path / "truth.urdf"
    tree.write(truth_urdf)
    truth = PoeModel.from_pinocchio(pin.buildModelFromUrdf(str(truth_urdf)), "tool0")
    return nominal.replace_kinematics(truth.twists, truth.tool)


def test_the_file_reproduces_a_calibration_it_can_hold_on_200_configurations(ur5, tmp_path):
    """Moved joint origins (all the file holds): the UR5 with the file substituted gives the calibrated URDF's tool0."""
    calibrated = perturbed_origins_model(ur5, tmp_path)
    urdf = export_urdf(calibrated, ur5_urdf(), tmp_path / "calibrated.urdf").urdf
    ur = write_ur_kinematics(calibrated, tmp_path / "k.yaml")
    assert ur.exact and ur.losses() == []
    rebuilt = substituted_urdf(ur5_urdf(), tmp_path / "k.yaml", tmp_path / "ur5_k.urdf")
    Q = ur5.random_configurations(N_CONFIGURATIONS, rng=3)
    position, angle = pose_gaps(tool0_poses(rebuilt, Q), tool0_poses(urdf, Q))
    assert position.max() < 1e-6 and angle.max() < 1e-6, (position.max(), angle.max())


def test_the_tool_side_it_cannot_hold_is_stated_and_is_a_fixed_correction(ur5, tmp_path):
    """Random axis and tool errors: the file misses tool0 by a constant C, stated with its size; tool0 * C is exact."""
    em = make_error_model("revolute", ur5)
    calibrated = em.poe(np.random.default_rng(1).normal(0.0, 1e-3, em.n_params))  # SIMULATED calibration
    urdf = export_urdf(calibrated, ur5_urdf(), tmp_path / "calibrated.urdf").urdf
    ur = write_ur_kinematics(calibrated, tmp_path / "k.yaml")
    rebuilt = substituted_urdf(ur5_urdf(), tmp_path / "k.yaml", tmp_path / "ur5_k.urdf")
    Q = ur5.random_configurations(N_CONFIGURATIONS, rng=4)
    file_poses, calibrated_poses = tool0_poses(rebuilt, Q), tool0_poses(urdf, Q)
    position, angle = pose_gaps(file_poses, calibrated_poses)
    assert position.min() > 1e-4  # the tool side is not held ...
    assert np.ptp(position) < 1e-9 and np.ptp(angle) < 1e-9  # ... and is the same at every configuration
    stated = ur.deviation
    assert abs(stated.max_mm - position.max() * 1e3) < 1e-6 and abs(np.radians(stated.max_deg) - angle.max()) < 1e-9
    corrected = file_poses @ ur.tool_correction.homogeneous
    position, angle = pose_gaps(corrected, calibrated_poses)
    assert position.max() < 1e-6 and angle.max() < 1e-6
    text = (tmp_path / "k.yaml").read_text()
    assert "# Not held: the tool side:" in text and f"{stated.max_mm:.4f} mm" in text


def test_gains_and_compliance_are_named_in_what_the_file_cannot_hold(ur5):
    """A poe42 calibration's joint gains and pitches are listed with their size among the losses."""
    em = make_error_model("poe42", ur5)
    ur = ur_kinematics(em.poe(np.random.default_rng(2).normal(0.0, 1e-3, em.n_params)))
    assert any(loss.startswith("joint gains (up to") for loss in ur.losses())
    assert ur.deviation.max_mm > ur.tool_side_only.max_mm


def test_the_nominal_file_is_the_urdf_s_own_origins(ur5):
    """The nominal UR5's file holds its URDF's joint origins and is exact."""
    ur = ur_kinematics(ur5)
    assert ur.exact
    np.testing.assert_allclose(ur.origins["shoulder"].translation, [0, 0, 0.089159], atol=1e-12)
    np.testing.assert_allclose(ur.origins["forearm"].translation, [0, -0.1197, 0.425], atol=1e-12)
    np.testing.assert_allclose(pin.rpy.matrixToRpy(ur.origins["upper_arm"].rotation), [0, np.pi / 2, 0], atol=1e-10)


def test_a_prefixed_ur_chain_is_accepted(ur5, tmp_path):
    """Joint names with a common tf_prefix (ur_description's tf_prefix) are a UR arm."""
    text = ur5_urdf().read_text()
    for name in UR_JOINTS:
        text = text.replace(f'"{name}"', f'"left_{name}"')
    urdf = tmp_path / "left.urdf"
    urdf.write_text(text)
    nominal = PoeModel.from_pinocchio(pin.buildModelFromUrdf(str(urdf)), "tool0")
    assert ur_kinematics(nominal).joint_names[0] == "left_shoulder_pan_joint"


def test_a_chain_that_is_not_a_ur_arm_is_refused(tx60):
    """The TX60 is no UR arm: a one-line error names the six joints expected."""
    with pytest.raises(InputError, match=r"expected the six revolute joints shoulder_pan_joint, .*wrist_3_joint"):
        ur_kinematics(tx60)


def test_numbers_read_back_as_floats():
    """Every written number reads back from YAML as the same float (1e-05 would be a string in YAML 1.1)."""
    for x in (1e-5, -2.5e-20, 0.0, 3.141592653589793, 1e22, 123.0):
        assert yaml.safe_load(yaml_number(x)) == x and isinstance(yaml.safe_load(yaml_number(x)), float)


def test_export_command_writes_the_file_from_a_ur5_result(ur5, tmp_path, capsys):
    """`pincal export R --format ur-kinematics --out k.yaml` from a UR5 result calibrated on SIMULATED data."""
    from pincal import calibrate
    from pincal.measurements.simulation import random_truth, simulate_campaign
    from pincal.output.result_files import save_report

    truth, _ = random_truth(ur5, 1, angle_rad=1e-3, length_m=1e-3)
    data = simulate_campaign(ur5, truth, n_poses=30, seed=1, label="SIMULATED UR5 campaign").measurements
    result = calibrate(ur5, data, method="lm", error_model="revolute", prior=None, compliance=None)
    out = tmp_path / "r"
    out.mkdir()
    save_report(result, out / "report.json", robot_name="ur5")
    assert main(["export", str(out), "--format", "ur-kinematics", "--out", str(tmp_path / "k.yaml")]) == 0
    printed = capsys.readouterr().out
    assert "ur_description kinematics: shoulder, upper_arm" in printed and "it cannot hold the tool side" in printed
    rebuilt = substituted_urdf(ur5_urdf(), tmp_path / "k.yaml", tmp_path / "ur5_k.urdf")
    Q = np.random.default_rng(0).uniform(-3, 3, (20, 6))
    position, _ = pose_gaps(tool0_poses(rebuilt, Q), result.model.forward(Q))
    assert f"max {position.max() * 1e3:.4f} mm" in printed  # the tool side: the same at every configuration
    assert yaml.safe_load((tmp_path / "k.yaml").read_text())["kinematics"]["hash"].startswith("pincal_")
    assert main(["export", str(out), "--format", "ur-kinematics", "--out", str(tmp_path / "k.yaml")]) == 2
    assert "exists; use --force" in capsys.readouterr().err


UR_LIKE = Path(__file__).parent / "data" / "ur_like" / "urdf" / "ur_like.urdf.xacro"


def test_xacro_round_trip_through_kinematics_params(tmp_path):
    """A UR-like xacro that reads its origins with xacro.load_yaml, as ur_description does, takes the file back."""
    from pincal import load_urdf

    nominal = PoeModel.from_pinocchio(load_urdf(UR_LIKE), "tool0")
    rng = np.random.default_rng(11)
    moved = nominal.replace_kinematics(nominal.twists + rng.uniform(-1e-3, 1e-3, (6, 6)), nominal.tool)
    calibrated, _ = nearest_urdf_model(moved)  # a SIMULATED calibration: moved axes, unit gains, no pitch
    ur = write_ur_kinematics(calibrated, tmp_path / "k.yaml")
    again = PoeModel.from_pinocchio(load_urdf(UR_LIKE, {"kinematics_params": str(tmp_path / "k.yaml")}), "tool0")
    Q = nominal.random_configurations(N_CONFIGURATIONS, rng=5)
    position, angle = pose_gaps(again.forward(Q) @ ur.tool_correction.homogeneous, calibrated.forward(Q))
    assert position.max() < 1e-9 and angle.max() < 1e-9
    position, _ = pose_gaps(again.forward(Q), calibrated.forward(Q))
    assert abs(position.max() * 1e3 - ur.deviation.max_mm) < 1e-9
