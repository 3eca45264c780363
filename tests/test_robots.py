"""The packaged TX60 description and robot loading."""

import logging
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from pincal import InputError, RobotNotFound, known_robots, load_robot, load_urdf, robot_urdf_path

# method.md section 3: origin [m], axis, limits [deg], speed [deg/s], effort [N m].
TX60_JOINTS = {
    "joint_1": ((0, 0, 0.375), (0, 0, 1), (-180, 180), 435, 126),
    "joint_2": ((0, 0, 0), (0, 1, 0), (-127.5, 127.5), 410, 71),
    "joint_3": ((0, 0.02, 0.290), (0, 1, 0), (-142.5, 142.5), 540, 38),
    "joint_4": ((0, 0, 0), (0, 0, 1), (-270, 270), 995, 7),
    "joint_5": ((0, 0, 0.310), (0, 1, 0), (-122.5, 132.5), 1065, 8),
    "joint_6": ((0, 0, 0.070), (0, 0, 1), (-270, 270), 1445, 2),
}


def test_tx60_urdf_is_packaged():
    """The TX60 URDF is found next to the package (installed or from source)."""
    path = robot_urdf_path("tx60")
    assert path.is_file() and path.name == "tx60.urdf"


def test_tx60_urdf_matches_method_table():
    """Every joint's origin, axis, limits, speed and effort are those of method.md section 3."""
    root = ET.parse(robot_urdf_path("tx60")).getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, (xyz, axis, (lo, hi), speed, effort) in TX60_JOINTS.items():
        j = joints[name]
        assert j.get("type") == "revolute"
        np.testing.assert_allclose([float(x) for x in j.find("origin").get("xyz").split()], xyz, atol=0)
        np.testing.assert_allclose([float(x) for x in j.find("origin").get("rpy").split()], 0, atol=0)
        np.testing.assert_allclose([float(x) for x in j.find("axis").get("xyz").split()], axis, atol=0)
        limit = j.find("limit")
        np.testing.assert_allclose(np.degrees([float(limit.get("lower")), float(limit.get("upper"))]), [lo, hi])
        np.testing.assert_allclose(np.degrees(float(limit.get("velocity"))), speed)
        assert float(limit.get("effort")) == effort
    assert joints["shoulder_joint"].get("type") == "fixed"
    assert joints["flange_joint"].get("type") == "fixed"
    links = {link.get("name") for link in root.iter("link")}
    assert links == {"base_link", "shoulder", "flange"} | {f"link_{i}" for i in range(1, 7)}
    for link in root.iter("link"):
        if link.get("name").startswith("link_"):
            assert link.find("visual") is not None and link.find("inertial") is not None


def test_tx60_frames_in_pinocchio():
    """Frame shoulder is 0.375 m above base_link; flange is at (0, 0.020, 0.670) m in shoulder, same orientation."""
    model = load_robot("tx60")
    assert model.nq == 6
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    shoulder = data.oMf[model.getFrameId("shoulder")]
    flange = data.oMf[model.getFrameId("flange")]
    np.testing.assert_allclose(shoulder.translation, [0, 0, 0.375], atol=1e-15)
    np.testing.assert_allclose((shoulder.inverse() * flange).homogeneous[:3, 3], [0, 0.02, 0.67], atol=1e-15)
    np.testing.assert_allclose((shoulder.inverse() * flange).rotation, np.eye(3), atol=1e-15)


def test_tx60_loads_without_warnings(capfd, caplog):
    """Pinocchio and yourdfpy read the TX60 URDF without a warning, log record or stderr output."""
    path = str(robot_urdf_path("tx60"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with caplog.at_level(logging.WARNING):
            pin.buildModelFromUrdf(path)
            pin.buildGeomFromUrdf(pin.buildModelFromUrdf(path), path, pin.GeometryType.VISUAL)
            robot = yourdfpy.URDF.load(path, build_scene_graph=True, load_meshes=True)
    assert robot.validate()
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    out, err = capfd.readouterr()
    assert err == ""
    np.testing.assert_allclose(robot.get_transform("flange", "shoulder")[:3, 3], [0, 0.02, 0.67], atol=1e-15)


@pytest.mark.parametrize("name", ["ur5", "ur10", "panda"])
def test_load_robot_from_example_robot_data(name):
    """example-robot-data robots load as fixed-base pin.Models."""
    model = load_robot(name)
    assert isinstance(model, pin.Model) and model.nq >= 6
    assert robot_urdf_path(name).is_file()


@pytest.mark.parametrize("name", ["panda", "talos_arm", "solo8"])  # SRDF; rotor parameters; a free-flyer root
def test_load_robot_builds_example_robot_datas_model_without_its_meshes(name):
    """load_robot(name) equals example_robot_data.load(name).model field by field; robot_urdf_path is its URDF."""
    import example_robot_data as erd

    loader = erd.robots_loader.ROBOTS[name]()  # builds the robot with its meshes
    expected, model = loader.robot.model, load_robot(name)
    assert robot_urdf_path(name) == Path(loader.df_path)
    assert (model.nq, model.nv, list(model.names)) == (expected.nq, expected.nv, list(expected.names))
    assert [(f.name, f.parentJoint, f.parentFrame) for f in model.frames] == [
        (f.name, f.parentJoint, f.parentFrame) for f in expected.frames
    ]
    for a, b in zip(model.frames, expected.frames, strict=True):
        np.testing.assert_array_equal(a.placement.homogeneous, b.placement.homogeneous)
    for a, b in zip(model.jointPlacements, expected.jointPlacements, strict=True):
        np.testing.assert_array_equal(a.homogeneous, b.homogeneous)
    for a, b in zip(model.inertias, expected.inertias, strict=True):
        np.testing.assert_array_equal(a.toDynamicParameters(), b.toDynamicParameters())
    for field in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit", "rotorInertia"):
        np.testing.assert_array_equal(getattr(model, field), getattr(expected, field), err_msg=field)
    np.testing.assert_array_equal(model.rotorGearRatio, expected.rotorGearRatio)
    np.testing.assert_array_equal(model.armature, expected.armature)
    references = [(e.key(), np.array(e.data())) for e in model.referenceConfigurations]
    wanted = [(e.key(), np.array(e.data())) for e in expected.referenceConfigurations]
    assert [k for k, _ in references] == [k for k, _ in wanted] and (name == "ur10" or references)
    for (_, q), (_, q_expected) in zip(references, wanted, strict=True):
        np.testing.assert_array_equal(q, q_expected)
    assert name != "talos_arm" or np.abs(model.armature).max() > 0  # the rotor parameters were read


def test_unknown_robot_lists_names():
    """An unknown name raises RobotNotFound listing tx60 and the example-robot-data names."""
    with pytest.raises(RobotNotFound) as err:
        load_robot("tx61")
    assert "tx60" in str(err.value) and "ur10" in str(err.value)
    assert "tx60" in known_robots() and "panda" in known_robots()


def test_load_urdf_errors_name_the_file(tmp_path):
    """A missing or broken URDF raises InputError naming the file."""
    with pytest.raises(InputError, match="no such URDF file"):
        load_urdf(tmp_path / "missing.urdf")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'></robot>")
    with pytest.raises(InputError, match="broken.urdf"):
        load_urdf(broken)
