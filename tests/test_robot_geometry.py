"""Robot drawings: the magnified ghost model, the capsule chain, package folders."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pincal.exceptions import InputError
from pincal.measurements.simulation import random_truth
from pincal.view.robot_geometry import (
    capsule_geometry,
    chain_segments,
    magnified_model,
    package_dirs_for,
    visual_geometry,
)


@pytest.fixture
def pair(tx60):
    """The TX60 and a calibrated model 1 mm / 1 mrad away from it."""
    truth, _ = random_truth(tx60, 4)
    return tx60, truth


def test_magnified_model_interpolates_from_calibrated_to_nominal(pair):
    """Factor 0 is the calibrated model, factor 1 the nominal one (forward kinematics agree)."""
    nominal, calibrated = pair
    Q = nominal.random_configurations(20, 1)
    np.testing.assert_allclose(magnified_model(nominal, calibrated, 0.0).forward(Q), calibrated.forward(Q), atol=1e-12)
    np.testing.assert_allclose(magnified_model(nominal, calibrated, 1.0).forward(Q), nominal.forward(Q), atol=1e-12)


def test_magnified_model_scales_the_tool_deviation_linearly(pair):
    """To first order the ghost's tool departs f times as far as the nominal one: p_c + f (p_n - p_c)."""
    nominal, calibrated = pair
    Q = nominal.random_configurations(20, 2)
    pc, pn = calibrated.forward(Q)[:, :3, 3], nominal.forward(Q)[:, :3, 3]
    for f in (5.0, 20.0):
        pf = magnified_model(nominal, calibrated, f).forward(Q)[:, :3, 3]
        linear = f * (pn - pc)
        deviation = np.linalg.norm(pf - pc - linear, axis=1) / np.linalg.norm(linear, axis=1)
        assert deviation.max() < 0.02 * f, (f, deviation.max())  # second-order terms grow with f
    pf = magnified_model(nominal, calibrated, 20.0).forward(Q)[:, :3, 3]
    assert np.linalg.norm(pf - pc, axis=1).mean() > 10 * np.linalg.norm(pn - pc, axis=1).mean()


def test_magnified_model_builds_a_pinocchio_model(pair):
    """The ghost (x200) realises its twists in Pinocchio: the tool frame agrees with its POE forward kinematics."""
    nominal, calibrated = pair
    ghost = magnified_model(nominal, calibrated, 200.0)
    model = ghost.to_pinocchio()
    data = model.createData()
    theta = nominal.random_configurations(1, 3)[0]
    pin.framesForwardKinematics(model, data, ghost.to_q(theta))
    base, tool = model.getFrameId(ghost.base_frame), model.getFrameId(ghost.tool_frame)
    np.testing.assert_allclose((data.oMf[base].inverse() * data.oMf[tool]).homogeneous, ghost.forward(theta), atol=1e-9)


def test_capsules_join_the_joint_origins(tx60):
    """One capsule per link of non-zero length, ending at the joint origins; a sphere per joint."""
    model = tx60.model
    geometry = capsule_geometry(tx60, model)
    data, gdata = model.createData(), geometry.createData()
    q = tx60.to_q(tx60.random_configurations(1, 0)[0])
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geometry, gdata)
    links = [k for k, g in enumerate(geometry.geometryObjects) if g.name.startswith("link_")]
    joints = [k for k, g in enumerate(geometry.geometryObjects) if g.name.startswith("joint_")]
    assert len(joints) == tx60.n_joints
    segments = [s for s in chain_segments(tx60, model) if np.linalg.norm(s[1][1] - s[1][0]) > 1e-6]
    assert len(links) == len(segments)
    origins = np.array([data.oMi[j].translation for j in range(model.njoints)])
    tool = data.oMf[model.getFrameId(tx60.tool_frame)].translation
    ends = np.vstack([origins, tool])
    for k in links:
        g, M = geometry.geometryObjects[k], gdata.oMg[k]
        half = g.geometry.halfLength
        for end in (M.act(np.array([0, 0, half])), M.act(np.array([0, 0, -half]))):
            assert np.min(np.linalg.norm(ends - end, axis=1)) < 1e-9, g.name


def test_copied_urdf_needs_its_package_folder(copied_panda):
    """A copied Panda URDF's package:// meshes fail to load, and load once --package-dir names their folder."""
    urdf, _, package_root = copied_panda
    model = pin.buildModelFromUrdf(str(urdf))
    with pytest.raises(InputError, match=r"panda\.urdf: cannot load the robot's visual geometry .*could not be found"):
        visual_geometry(urdf, model)
    geometry = visual_geometry(urdf, model, package_dirs_for(urdf, [package_root]))
    assert len(geometry.geometryObjects) > 8
    assert package_dirs_for(urdf, [package_root])[0] == str(package_root.resolve())
