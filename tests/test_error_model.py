"""Error models: parameter maps, the paper's table layout, analytic Jacobians against finite differences."""

import numpy as np
import pytest
from conftest import cached_model, cached_poe

from pincal import PoeModel, lie
from pincal.exceptions import InputError, ShapeError
from pincal.identification.kinds import BaseFrame
from pincal.identification.observability import observability
from pincal.identification.residuals import CalibrationProblem
from pincal.kinematics.error_model import Poe42, RevoluteErrors, make_error_model, spatial_jacobian
from pincal.measurements import MeasurementSet

ROBOTS = ["tx60", "panda"]  # a 6R arm and a 7-DoF arm
MODELS = ["poe42", "revolute"]


def configurations(poe: PoeModel, rng: np.random.Generator, n: int = 24) -> np.ndarray:
    """Random configurations, some with every joint exactly 0 and some with single joints at 0."""
    Q = poe.random_configurations(n, rng)
    Q[:3] = 0.0
    for k in range(poe.n_joints):
        Q[3 + k % (n - 3), k] = 0.0
    return Q


def measurement_set(poe: PoeModel, Q: np.ndarray, rng: np.random.Generator, orientation: bool) -> MeasurementSet:
    """Noisy measurements of a perturbed robot (the Jacobian does not care about their values)."""
    T = poe.forward(Q)
    positions = T[:, :3, 3] + rng.normal(scale=1e-3, size=(len(Q), 3))
    rotations = lie.exp3(rng.normal(scale=1e-2, size=(len(Q), 3))) @ T[:, :3, :3] if orientation else None
    return MeasurementSet(Q, positions, rotations)


def finite_difference_jacobian(problem: CalibrationProblem, p: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the weighted residual vector."""
    J = np.empty((problem.n_residuals, len(p)))
    for k in range(len(p)):
        e = np.zeros(len(p))
        e[k] = h
        J[:, k] = (problem.residuals(p + e) - problem.residuals(p - e)) / (2 * h)
    return J


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("orientation", [True, False])
def test_jacobian_matches_central_differences(robot, name, orientation):
    """The analytic residual Jacobian equals central differences to 1e-6 relative, per column."""
    rng = np.random.default_rng([ROBOTS.index(robot), MODELS.index(name), int(orientation)])
    poe = cached_poe(robot)
    em = make_error_model(name, poe)
    Q = configurations(poe, rng)
    mset = measurement_set(poe, Q, rng, orientation)
    problem = CalibrationProblem(em, BaseFrame(mset, tool_points=None if orientation else [[0.01, -0.02, 0.05]]))
    for p in (em.zero(), rng.normal(scale=2e-3, size=em.n_params)):
        r, J = problem.jacobian(p)
        np.testing.assert_allclose(r, problem.residuals(p), atol=1e-12)
        J_fd = finite_difference_jacobian(problem, p)
        col = np.linalg.norm(J_fd, axis=0)
        rel = np.linalg.norm(J - J_fd, axis=0) / col
        assert rel.max() <= 1e-6, (em.param_names[int(rel.argmax())], rel.max())


@pytest.mark.parametrize("name", MODELS)
def test_spatial_jacobian_is_the_twist_of_the_tool_pose(name, tx60):
    """spatial_jacobian's columns are log6(T(p + h e_k) T(p - h e_k)^-1) / 2h (on the manifold)."""
    rng = np.random.default_rng(1)
    em = make_error_model(name, tx60)
    Q = configurations(tx60, rng, n=10)
    p = rng.normal(scale=2e-3, size=em.n_params)
    T, J = spatial_jacobian(em, p, Q)
    np.testing.assert_allclose(T, em.poe(p).forward(Q), atol=1e-15)
    h = 1e-6
    for k in range(em.n_params):
        e = np.zeros(em.n_params)
        e[k] = h
        fd = lie.log6(em.poe(p + e).forward(Q) @ lie.inverse(em.poe(p - e).forward(Q))) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], fd, atol=2e-9 * max(1.0, np.abs(fd).max()))


def test_twist_coefficient_matrix_closed_form(tx60):
    """A_i = theta Jl(theta xi) equals method.md's closed form (Okamura and Park) for non-unit w."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        xi = rng.normal(size=6)
        xi[3:] *= rng.uniform(0.5, 1.5) / np.linalg.norm(xi[3:])  # |w| != 1: a gain
        theta = rng.uniform(-3, 3)
        wn = np.linalg.norm(xi[3:])
        phi = wn * theta
        O = lie.ad(xi)  # noqa: E741
        O2 = O @ O
        A = (
            theta * np.eye(6)
            + (4 - phi * np.sin(phi) - 4 * np.cos(phi)) / (2 * wn**2) * O
            + (4 * phi - 5 * np.sin(phi) + phi * np.cos(phi)) / (2 * wn**3) * O2
            + (2 - phi * np.sin(phi) - 2 * np.cos(phi)) / (2 * wn**4) * (O2 @ O)
            + (2 * phi - 3 * np.sin(phi) + phi * np.cos(phi)) / (2 * wn**5) * (O2 @ O2)
        )
        np.testing.assert_allclose(theta * lie.left_jacobian6(theta * xi), A, atol=1e-12)


def test_parameter_counts():
    """poe42 has 6n + 6 parameters; revolute 4 per revolute, 2 per prismatic joint, 6 for the tool."""
    assert Poe42(cached_poe("tx60")).n_params == 42
    assert RevoluteErrors(cached_poe("tx60")).n_params == 30
    assert RevoluteErrors(cached_poe("panda")).n_params == 34
    finger = PoeModel.from_pinocchio(cached_model("panda"), "panda_leftfinger")  # 7 revolute + 1 prismatic
    assert RevoluteErrors(finger).n_params == 7 * 4 + 2 + 6
    em = Poe42(cached_poe("tx60"))
    assert em.param_names[0] == "joint_1.dvx [m]" and em.param_names[-1] == "tool.dwz [rad]"
    assert em.param_units.count("rad") == 21


def test_revolute_model_keeps_joints_revolute_and_inverts(tx60):
    """Any revolute-model estimate has unit axes and zero pitch; parameters_of inverts poe()."""
    rng = np.random.default_rng(3)
    em = RevoluteErrors(tx60)
    for _ in range(20):
        p = rng.normal(scale=5e-3, size=em.n_params)
        poe = em.poe(p)
        w, v = poe.twists[:, 3:], poe.twists[:, :3]
        np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, atol=1e-15)
        np.testing.assert_allclose(np.einsum("ij,ij->i", w, v), 0.0, atol=1e-15)
        np.testing.assert_allclose(em.parameters_of(poe), p, atol=1e-13)


def test_revolute_model_rejects_gains():
    """A twist with a gain is not representable in the revolute model: InputError naming the joint."""
    em = RevoluteErrors(cached_poe("tx60"))
    twists = cached_poe("tx60").twists.copy()
    twists[2, 3:] *= 1.001
    with pytest.raises(InputError, match="joint_3"):
        em.joint_parameters(twists)


@pytest.mark.parametrize("name", MODELS)
def test_paper_table_layout(name, tx60):
    """to_paper_table: rows dw [rad] then dv [mm], columns xi_1..xi_6 and xi_SH; poe42 round-trips."""
    rng = np.random.default_rng(4)
    em = make_error_model(name, tx60)
    p = rng.normal(scale=1e-3, size=em.n_params)
    table = em.to_paper_table(p)
    assert table.shape == (6, 7)
    delta = em.poe(p).twists - tx60.twists
    np.testing.assert_allclose(table[:3, :6], delta[:, 3:].T, atol=1e-16)
    np.testing.assert_allclose(table[3:, :6], delta[:, :3].T * 1e3, atol=1e-13)
    np.testing.assert_allclose(table[:3, 6], p[-3:], atol=0)
    np.testing.assert_allclose(table[3:, 6], p[-6:-3] * 1e3, atol=0)
    np.testing.assert_allclose(em.from_paper_table(table), p, atol=1e-13)
    with pytest.raises(ShapeError):
        em.from_paper_table(np.zeros((6, 6)))


def test_tool_is_a_right_perturbation(tx60):
    """The tool block moves g_SH as g_SH exp(dxi_SH) (method.md section 12)."""
    em = Poe42(tx60)
    p = em.zero()
    p[-6:] = [1e-3, -2e-3, 3e-3, 1e-3, 2e-3, -1e-3]
    np.testing.assert_allclose(em.tool(p), tx60.tool_matrix @ lie.exp6(p[-6:]), atol=0)


def test_batched_twists_match_single(tx60):
    """twists/tool of (P, B) parameters equal those of each row."""
    rng = np.random.default_rng(5)
    for name in MODELS:
        em = make_error_model(name, tx60)
        P = rng.normal(scale=1e-3, size=(4, em.n_params))
        tw, tools = em.twists(P), em.tool(P)
        for k in range(4):
            np.testing.assert_allclose(tw[k], em.twists(P[k]), atol=0)
            np.testing.assert_allclose(tools[k], em.tool(P[k]), atol=0)
    with pytest.raises(ShapeError):
        Poe42(tx60).twists(np.zeros(41))


@pytest.mark.parametrize("robot", ROBOTS)
def test_revolute_jacobian_full_rank_and_poe42_singular_values(robot):
    """On a generic pose set the revolute Jacobian has full column rank; poe42's singular values are reported."""
    rng = np.random.default_rng(6)
    poe = cached_poe(robot)
    Q = poe.random_configurations(60, rng)
    mset = measurement_set(poe, Q, rng, orientation=True)
    rev = observability(CalibrationProblem(RevoluteErrors(poe), mset))
    assert rev.rank == RevoluteErrors(poe).n_params
    assert rev.O2 > 1e-4
    full = observability(CalibrationProblem(Poe42(poe), mset))
    assert len(full.singular_values) == 6 * poe.n_joints + 6
    assert np.all(np.diff(full.singular_values) <= 0)
    assert full.to_dict()["singular_values"][0] == full.singular_values[0]


def test_unknown_error_model_name(tx60):
    """An unknown error-model name lists the valid ones."""
    with pytest.raises(InputError, match="poe42, revolute"):
        make_error_model("dh", tx60)


@pytest.mark.parametrize("name", MODELS)
def test_jacobian_on_a_chain_with_prismatic_helical_and_continuous_joints(name):
    """Both models' Jacobians match central differences on every joint type (1e-6 relative)."""
    from test_poe import build_mixed_chain

    poe = PoeModel.from_pinocchio(build_mixed_chain(), "tool")
    rng = np.random.default_rng(11)
    em = make_error_model(name, poe)
    problem = CalibrationProblem(em, measurement_set(poe, configurations(poe, rng), rng, orientation=True))
    p = rng.normal(scale=2e-3, size=em.n_params)
    r, J = problem.jacobian(p)
    J_fd = finite_difference_jacobian(problem, p)
    rel = np.linalg.norm(J - J_fd, axis=0) / np.linalg.norm(J_fd, axis=0)
    assert rel.max() <= 1e-6, (em.param_names[int(rel.argmax())], rel.max())
    if name == "revolute":
        assert em.n_params == 5 * 4 + 2 * 2 + 6
        np.testing.assert_allclose(em.parameters_of(em.poe(p)), p, atol=1e-12)
