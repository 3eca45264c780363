"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from pincal import PoeModel, load_robot
from pincal.kinematics.robots import default_frames


@functools.cache
def cached_model(name: str) -> pin.Model:
    """A robot's pin.Model, loaded once (callers must not modify it)."""
    return load_robot(name)


@functools.cache
def cached_poe(name: str) -> PoeModel:
    """The POE model of a robot between its default frames."""
    frames = default_frames(name)
    assert frames is not None
    return PoeModel.from_pinocchio(cached_model(name), frames.tool, frames.base)


def pinocchio_tool_poses(poe: PoeModel, model: pin.Model, Q: np.ndarray) -> np.ndarray:
    """Tool poses in the base frame from Pinocchio's framesForwardKinematics, one by one."""
    data = model.createData()
    tool, base = model.getFrameId(poe.tool_frame), model.getFrameId(poe.base_frame)
    out = np.empty((len(Q), 4, 4))
    for k, q in enumerate(poe.to_q(Q)):
        pin.framesForwardKinematics(model, data, q)
        out[k] = (data.oMf[base].inverse() * data.oMf[tool]).homogeneous
    return out


@pytest.fixture
def tx60() -> PoeModel:
    """The packaged TX60 between 'shoulder' and 'flange'."""
    return cached_poe("tx60")


@pytest.fixture(scope="session")
def demo_folder(tmp_path_factory):
    """`pincal demo --out DIR --quiet`, run once for the whole test session (SIMULATED data)."""
    from pincal.cli import main

    out = tmp_path_factory.mktemp("demo") / "demo"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="session")
def copied_panda(tmp_path_factory):
    """A Panda URDF copied away from its meshes, calibrated by `pincal calibrate` (SIMULATED data).

    Its ``package://example-robot-data/...`` mesh paths do not resolve from the copy. Returns
    ``(urdf, result folder, the folder that holds the example-robot-data package)``.
    """
    import shutil

    from pincal.cli import main
    from pincal.kinematics.robots import robot_urdf_path

    source = robot_urdf_path("panda")
    root = tmp_path_factory.mktemp("panda")
    urdf = root / "panda.urdf"
    shutil.copy(source, urdf)
    data, out = root / "d.csv", root / "result"
    frame = ["--urdf", str(urdf), "--tool-frame", "panda_hand_tcp"]
    assert main(["simulate", *frame, "--out", str(data), "--poses", "40", "--quiet"]) == 0
    assert main(["calibrate", *frame, "--data", str(data), "--out", str(out), "--method", "lm", "--quiet"]) == 0
    package_root = next(p.parent for p in source.parents if p.name == "example-robot-data")
    return urdf, out, package_root


@pytest.fixture(scope="session")
def hand_folder(tmp_path_factory):
    """`pincal calibrate --frame hand` of a SIMULATED TX60 campaign: two targets, 60 views, 40 identify.

    A sensor 120 mm along the flange's z axis turned 90 deg about it reads positions; plain LM on
    the revolute model, rigid, so that the session pays for it once.
    """
    from pincal.cli import main

    root = tmp_path_factory.mktemp("hand")
    data, out = root / "hand.csv", root / "result"
    pose = ["--sensor-pose", "0", "0", "120", "0", "0", "90"]
    simulate = ["simulate", "tx60", "--frame", "hand", "--targets", "2", "--poses", "60", "--position-only", *pose]
    assert main([*simulate, "--out", str(data), "--quiet"]) == 0
    fast = ["--method", "lm", "--error-model", "revolute", "--prior", "none", "--compliance", "none"]
    calibrate = ["calibrate", "tx60", "--frame", "hand", "--data", str(data), "--split", "40", *pose, *fast]
    assert main([*calibrate, "--out", str(out), "--quiet"]) == 0
    return out
