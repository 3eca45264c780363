"""POE models from Pinocchio models: Table 1, forward kinematics, the Pinocchio round trip."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_model, cached_poe, pinocchio_tool_poses

from pincal import ChainError, FrameNotFound, JointNotFound, PoeModel, ShapeError, UnsupportedJoint, lie, poe_forward

# Paper Table 1 (Qiao et al. 2024): axis w_i and a point q_i on it [mm], in the shoulder frame {S}.
TABLE1_W = np.array([[0, 0, 1], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]], dtype=float)
TABLE1_Q_MM = np.array([[0, 0, 0], [0, 0, 0], [0, 20, 290], [0, 20, 600], [0, 20, 600], [0, 20, 670]], dtype=float)
TABLE1_TOOL_MM = np.array([0, 20, 670], dtype=float)

ROBOTS = ["tx60", "ur5", "ur10", "panda"]


def table1_twists() -> np.ndarray:
    """Table 1 as Pinocchio-order twists in SI: v_i = -w_i x q_i."""
    q = TABLE1_Q_MM * 1e-3
    return np.hstack([-np.cross(TABLE1_W, q), TABLE1_W])


def test_tx60_twists_equal_table1(tx60):
    """The packaged TX60 in its shoulder frame gives the paper's Table 1 to 1e-12."""
    np.testing.assert_allclose(tx60.twists, table1_twists(), atol=1e-12, rtol=0)
    np.testing.assert_allclose(tx60.tool.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(tx60.tool.translation, TABLE1_TOOL_MM * 1e-3, atol=1e-12)
    assert tx60.joint_names == tuple(f"joint_{i}" for i in range(1, 7))
    assert tx60.joint_kinds == ("revolute",) * 6


def test_tx60_limits_from_the_urdf(tx60):
    """Joint limits come from the URDF (method.md section 3), in rad."""
    np.testing.assert_allclose(np.degrees(tx60.upper), [180, 127.5, 142.5, 270, 132.5, 270], atol=1e-12)
    np.testing.assert_allclose(np.degrees(tx60.lower), [-180, -127.5, -142.5, -270, -122.5, -270], atol=1e-12)


@pytest.mark.parametrize("robot", ROBOTS)
def test_forward_equals_pinocchio(robot):
    """forward() equals framesForwardKinematics to 1e-12 on 1000 random configurations."""
    poe = cached_poe(robot)
    Q = poe.random_configurations(1000, rng=1)
    assert np.all(Q >= poe.lower) and np.all(Q <= poe.upper)
    np.testing.assert_allclose(poe.forward(Q), pinocchio_tool_poses(poe, poe.model, Q), atol=1e-12, rtol=0)


@pytest.mark.parametrize("robot", ROBOTS)
def test_to_pinocchio_reproduces_forward(robot):
    """The model rebuilt by to_pinocchio() has the same tool poses (1e-12), nominal twists."""
    poe = cached_poe(robot)
    Q = poe.random_configurations(1000, rng=2)
    np.testing.assert_allclose(poe.forward(Q), pinocchio_tool_poses(poe, poe.to_pinocchio(), Q), atol=1e-12, rtol=0)


@pytest.mark.parametrize("robot", ROBOTS)
def test_to_pinocchio_keeps_the_source_model_for_nominal_twists(robot):
    """For nominal twists the rebuilt joint placements equal the source ones."""
    poe = cached_poe(robot)
    rebuilt = poe.to_pinocchio()
    for j in poe.joint_ids:
        np.testing.assert_allclose(
            rebuilt.jointPlacements[j].homogeneous, poe.model.jointPlacements[j].homogeneous, atol=1e-14
        )
        assert rebuilt.joints[j].shortname() == poe.model.joints[j].shortname()


@pytest.mark.parametrize("robot", ROBOTS)
def test_to_pinocchio_realises_perturbed_revolute_twists(robot):
    """Moved joint axes (still pure revolute) and a moved tool round-trip through Pinocchio."""
    poe = cached_poe(robot)
    rng = np.random.default_rng(3)
    twists = []
    for xi in poe.twists:
        small = lie.exp6(rng.normal(size=6) * 2e-3)  # a rigid move of the axis line
        twists.append(lie.adjoint(small) @ xi)
    moved = poe.replace_kinematics(twists, poe.tool * pin.exp6(rng.normal(size=6) * 2e-3))
    rebuilt = moved.to_pinocchio()
    Q = moved.random_configurations(300, rng=4)
    np.testing.assert_allclose(moved.forward(Q), pinocchio_tool_poses(moved, rebuilt, Q), atol=1e-12, rtol=0)
    for j in moved.joint_ids:  # joint types kept, placements moved by the size of the change only
        assert rebuilt.joints[j].shortname() == poe.model.joints[j].shortname()
        delta = pin.log6(poe.model.jointPlacements[j].inverse() * rebuilt.jointPlacements[j]).vector
        assert np.abs(delta).max() < 0.05


@pytest.mark.parametrize("robot", ROBOTS)
def test_to_pinocchio_realises_general_twists_with_gain_and_pitch(robot):
    """Twists with gains and pitches (the 42-parameter model) become helical joints plus to_q's gains."""
    poe = cached_poe(robot)
    rng = np.random.default_rng(5)
    general = poe.replace_kinematics(poe.twists + rng.normal(size=poe.twists.shape) * 1e-3, poe.tool)
    assert np.abs(general.gains - 1).max() > 1e-5
    Q = general.random_configurations(300, rng=6)
    np.testing.assert_allclose(
        general.forward(Q), pinocchio_tool_poses(general, general.to_pinocchio(), Q), atol=1e-12, rtol=0
    )


def test_from_pinocchio_of_rebuilt_model_recovers_twists(tx60):
    """from_pinocchio(to_pinocchio()) gives back moved revolute twists to 1e-14."""
    rng = np.random.default_rng(7)
    twists = [lie.adjoint(lie.exp6(rng.normal(size=6) * 1e-3)) @ xi for xi in tx60.twists]
    moved = tx60.replace_kinematics(twists, tx60.tool * pin.exp6(rng.normal(size=6) * 1e-3))
    again = PoeModel.from_pinocchio(moved.to_pinocchio(), "flange", "shoulder")
    np.testing.assert_allclose(again.twists, moved.twists, atol=1e-14)
    np.testing.assert_allclose(again.tool.homogeneous, moved.tool.homogeneous, atol=1e-14)


def test_forward_for_many_parameter_sets(tx60):
    """poe_forward evaluates P parameter sets at once, each equal to its own forward()."""
    rng = np.random.default_rng(8)
    P, N = 5, 40
    twists = tx60.twists + rng.normal(size=(P, 6, 6)) * 1e-3
    tools = np.stack([(tx60.tool * pin.exp6(rng.normal(size=6) * 1e-3)).homogeneous for _ in range(P)])
    Q = tx60.random_configurations(N, rng=9)
    T = poe_forward(twists, tools, Q)
    assert T.shape == (P, N, 4, 4)
    for p in range(P):
        np.testing.assert_allclose(T[p], tx60.replace_kinematics(twists[p], tools[p]).forward(Q), atol=1e-15)


@pytest.mark.parametrize(
    "twist_sets, tool_sets, joint_sets",
    [((), (), ()), ((4,), (), ()), ((), (4,), ()), ((), (), (3,)), ((3,), (3,), (3,)), ((2, 3), (3,), ())],
)
def test_small_and_large_batches_multiply_the_chain_alike(tx60, monkeypatch, twist_sets, tool_sets, joint_sets):
    """The stacked chain product of small batches equals the entry-by-entry one, for every broadcast of the inputs."""
    import pincal.kinematics.products as products

    rng = np.random.default_rng(3)
    twists = tx60.twists + rng.normal(size=twist_sets + (6, 6)) * 1e-3
    tools = np.broadcast_to(tx60.tool.homogeneous, tool_sets + (4, 4)).copy()
    tools[..., :3, 3] += rng.normal(size=tool_sets + (3,)) * 1e-3
    Q = np.broadcast_to(tx60.random_configurations(20, rng=4), joint_sets + (20, 6)) + rng.normal(
        size=joint_sets + (20, 6)
    )
    monkeypatch.setattr(products, "SMALL_BATCH", 10**9)
    stacked = products.poe_forward(twists, tools, Q)
    monkeypatch.setattr(products, "SMALL_BATCH", 0)
    entries = products.poe_forward(twists, tools, Q)
    assert stacked.shape == entries.shape == np.broadcast_shapes(twist_sets, tool_sets, joint_sets) + (20, 4, 4)
    np.testing.assert_allclose(stacked, entries, rtol=0, atol=1e-14)


def test_forward_single_configuration_and_pose(tx60):
    """A (n,) configuration gives a (4, 4) pose; pose() returns the same as pin.SE3."""
    theta = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])
    T = tx60.forward(theta)
    assert T.shape == (4, 4)
    np.testing.assert_array_equal(tx60.pose(theta).homogeneous, T)
    np.testing.assert_allclose(tx60.forward(np.zeros(6)), tx60.tool.homogeneous, atol=1e-15)


def test_forward_rejects_wrong_joint_count(tx60):
    """Joint values with the wrong number of columns raise ShapeError naming the expected shape."""
    with pytest.raises(ShapeError, match=r"\(N, 6\)"):
        tx60.forward(np.zeros((3, 5)))


def test_unknown_frame_lists_valid_names():
    """A wrong frame name raises FrameNotFound whose message lists the valid frames."""
    with pytest.raises(FrameNotFound) as err:
        PoeModel.from_pinocchio(cached_model("tx60"), "tool0")
    assert "flange" in str(err.value) and "shoulder" in str(err.value)
    assert isinstance(err.value, ValueError)
    with pytest.raises(FrameNotFound, match="base frame 'nowhere'"):
        PoeModel.from_pinocchio(cached_model("tx60"), "flange", "nowhere")


def test_default_base_is_the_root_frame():
    """base_frame=None is the model's root frame, 'universe'."""
    poe = PoeModel.from_pinocchio(cached_model("ur5"), "tool0")
    assert poe.base_frame == "universe"


def test_base_frame_must_be_on_the_tool_path():
    """A base frame beside the chain (Panda finger) is a ChainError naming the usable joints."""
    with pytest.raises(ChainError, match="panda_joint1"):
        PoeModel.from_pinocchio(cached_model("panda"), "panda_hand_tcp", "panda_leftfinger")


def test_base_frame_on_a_moving_link_shortens_the_chain():
    """With the base on link_2 the chain is joints 3..6 and matches Pinocchio."""
    model = cached_model("tx60")
    poe = PoeModel.from_pinocchio(model, "flange", "link_2")
    assert poe.joint_names == ("joint_3", "joint_4", "joint_5", "joint_6")
    Q = poe.random_configurations(100, rng=10)
    np.testing.assert_allclose(poe.forward(Q), pinocchio_tool_poses(poe, model, Q), atol=1e-12)


def test_locked_joints_off_the_chain():
    """Panda's fingers are locked: by name, by full configuration; chain joints cannot be locked."""
    model = cached_model("panda")
    poe = PoeModel.from_pinocchio(model, "panda_hand_tcp", locked={"panda_finger_joint1": 0.02})
    assert poe.n_joints == 7
    assert poe.locked_q[model.idx_qs[model.getJointId("panda_finger_joint1")]] == 0.02
    q_full = pin.neutral(model)
    q_full[-1] = 0.01
    assert PoeModel.from_pinocchio(model, "panda_hand_tcp", locked=q_full).locked_q[-1] == 0.01
    with pytest.raises(JointNotFound, match="panda_finger_joint1"):
        PoeModel.from_pinocchio(model, "panda_hand_tcp", locked={"finger": 0.0})
    with pytest.raises(ChainError, match="on the chain"):
        PoeModel.from_pinocchio(model, "panda_hand_tcp", locked={"panda_joint3": 0.0})
    with pytest.raises(ShapeError):
        PoeModel.from_pinocchio(model, "panda_hand_tcp", locked=np.zeros(3))
    # A frame on a finger: the chain then includes the finger's prismatic joint.
    finger = PoeModel.from_pinocchio(model, "panda_leftfinger")
    assert finger.joint_kinds[-1] == "prismatic" and finger.n_joints == 8
    Q = finger.random_configurations(200, rng=11)
    np.testing.assert_allclose(finger.forward(Q), pinocchio_tool_poses(finger, model, Q), atol=1e-12)


def build_mixed_chain() -> pin.Model:
    """A hand-built chain with every supported joint type and a fixed frame mid-chain."""
    model = pin.Model()
    rng = np.random.default_rng(12)
    axis = rng.normal(size=3)
    joints = [
        pin.JointModelRX(),
        pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)),
        pin.JointModelPZ(),
        pin.JointModelRUBY(),  # continuous
        pin.JointModelPrismaticUnaligned(np.array([0.6, 0.0, 0.8])),
        pin.JointModelHelicalUnaligned(np.array([0.0, 1.0, 0.0]), 0.01),
        pin.JointModelRY(),
    ]
    parent = 0
    for k, jm in enumerate(joints):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.2)
        parent = model.addJoint(parent, jm, placement, f"j{k}")
        if k == 2:
            model.addFrame(pin.Frame("mid_fixed", parent, 0, pin.SE3.Random(), pin.FrameType.OP_FRAME), False)
    model.addFrame(pin.Frame("tool", parent, 0, pin.SE3.Random(), pin.FrameType.OP_FRAME), False)
    model.lowerPositionLimit[:] = -1.0
    model.upperPositionLimit[:] = 1.0
    return model


def test_every_joint_type_and_fixed_frames():
    """RX, unaligned revolute, PZ, continuous, unaligned prismatic, helical and RY match Pinocchio."""
    model = build_mixed_chain()
    poe = PoeModel.from_pinocchio(model, "tool")
    assert poe.joint_kinds == ("revolute", "revolute", "prismatic", "revolute", "prismatic", "revolute", "revolute")
    Q = poe.random_configurations(1000, rng=13)
    np.testing.assert_allclose(poe.forward(Q), pinocchio_tool_poses(poe, model, Q), atol=1e-12)
    np.testing.assert_allclose(poe.forward(Q), pinocchio_tool_poses(poe, poe.to_pinocchio(), Q), atol=1e-12)
    np.testing.assert_allclose(poe.from_q(poe.to_q(Q)), Q, atol=1e-15)
    # A base frame mid-chain on a fixed frame.
    mid = PoeModel.from_pinocchio(model, "tool", "mid_fixed")
    assert mid.n_joints == 4
    np.testing.assert_allclose(mid.forward(Q[:, 3:]), pinocchio_tool_poses(mid, model, Q[:, 3:]), atol=1e-12)


def test_multi_dof_joint_on_the_chain_is_unsupported():
    """A spherical joint on the chain raises UnsupportedJoint naming it."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.addFrame(pin.Frame("tool", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME), False)
    with pytest.raises(UnsupportedJoint, match="'ball'"):
        PoeModel.from_pinocchio(model, "tool")


def test_calibrated_joint_frames_stay_close_and_carry_the_twists(tx60):
    """Each rebuilt joint frame maps its local axis onto the new twist and moves only a little."""
    rng = np.random.default_rng(14)
    twists = [lie.adjoint(lie.exp6(rng.normal(size=6) * 1e-3)) @ xi for xi in tx60.twists]
    moved = tx60.replace_kinematics(twists, tx60.tool)
    frames = moved.calibrated_joint_frames()
    for k in range(6):
        np.testing.assert_allclose(lie.adjoint(frames[k]) @ tx60.local_axes[k], moved.twists[k], atol=1e-15)
        change = lie.log6(lie.inverse(tx60.joint_frames[k]) @ frames[k])
        assert np.abs(change).max() < 1e-2
