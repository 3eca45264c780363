"""Batched Lie helpers against Pinocchio's own functions, near angle 0 and pi included."""

import math

import mpmath
import numpy as np
import pinocchio as pin
import pytest

from pincal import lie

RNG = np.random.default_rng(20240101)

# Rotation angles [rad] that stress the series and the near-pi branches.
SPECIAL_ANGLES = [0.0, 1e-12, 1e-9, 1e-6, 1e-3, 1e-2, 0.0999, 0.1, 0.5, 2.0, 3.0, np.pi - 1e-6, np.pi - 1e-9]


def random_unit(n: int) -> np.ndarray:
    u = RNG.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def twists_with_angles(angles, per_angle: int = 20) -> np.ndarray:
    """Random twists whose angular part has exactly the given norms."""
    out = []
    for a in angles:
        w = random_unit(per_angle) * a
        v = RNG.normal(size=(per_angle, 3))
        out.append(np.hstack([v, w]))
    return np.vstack(out)


def mp_expm(X: np.ndarray) -> np.ndarray:
    """Matrix exponential in 40-digit arithmetic: a reference independent of any closed form."""
    with mpmath.workdps(40):
        return np.array(mpmath.expm(mpmath.matrix(X.tolist())).tolist(), dtype=float)


def series_left_jacobian(xi: np.ndarray) -> np.ndarray:
    """sum_k ad(xi)^k / (k+1)!, 40 terms: a reference independent of the closed form."""
    ad = lie.ad(xi)
    S, P = np.zeros((6, 6)), np.eye(6)
    for k in range(40):
        S += P / math.factorial(k + 1)
        P = P @ ad
    return S


def test_hat_vee_round_trip():
    """hat3/vee3 and hat6/vee6 invert each other and hat3 is the cross product."""
    w, x = RNG.normal(size=(50, 3)), RNG.normal(size=(50, 3))
    np.testing.assert_allclose(lie.vee3(lie.hat3(w)), w, atol=0)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", lie.hat3(w), x), np.cross(w, x), atol=1e-15)
    np.testing.assert_allclose(lie.cross(w, x), np.cross(w, x), atol=1e-15)
    xi = RNG.normal(size=(7, 3, 6))
    np.testing.assert_allclose(lie.vee6(lie.hat6(xi)), xi, atol=0)


def test_exp3_matches_pinocchio():
    """exp3 equals pin.exp3 for angles from 0 to pi."""
    for a in SPECIAL_ANGLES:
        w = random_unit(10) * a
        R = lie.exp3(w)
        for k in range(10):
            np.testing.assert_allclose(R[k], pin.exp3(w[k]), atol=1e-15, rtol=0)


def test_log3_matches_pinocchio_and_inverts_exp3():
    """log3 equals pin.log3 and log3(exp3(w)) = w for angles up to within 1e-9 of pi."""
    for a in SPECIAL_ANGLES:
        w = random_unit(10) * a
        R = lie.exp3(w)
        got = lie.log3(R)
        np.testing.assert_allclose(got, w, atol=2e-15 if a < 3 else 1e-13, rtol=0)
        for k in range(10):
            # pin.log3 loses up to ~1e-8 within 1e-9 of pi; compare where it is accurate.
            tol = 1e-14 if a < 3 else 1e-7
            np.testing.assert_allclose(got[k], pin.log3(R[k]), atol=tol, rtol=0)


def test_log3_at_exactly_pi():
    """At exactly pi log3 returns a vector of norm pi whose exponential is the rotation."""
    for axis in [*random_unit(10), np.array([1.0, 0, 0]), np.array([0, 0, -1.0])]:
        R = pin.exp3(axis * np.pi)
        w = lie.log3(R)
        assert abs(np.linalg.norm(w) - np.pi) < 1e-14
        np.testing.assert_allclose(lie.exp3(w), R, atol=1e-15)
        np.testing.assert_allclose(np.abs(w), np.abs(axis * np.pi), atol=1e-14)


def test_exp6_matches_pinocchio_and_high_precision():
    """exp6 equals a 40-digit expm to 1e-15 and pin.exp6 to pin's own precision."""
    xi = twists_with_angles(SPECIAL_ANGLES, per_angle=8)
    T = lie.exp6(xi)
    for k in range(len(xi)):
        np.testing.assert_allclose(T[k], mp_expm(lie.hat6(xi[k])), atol=1.5e-15, rtol=0)
        # pin.exp6 errs by up to ~2e-14 around 1e-3 rad (measured against expm).
        np.testing.assert_allclose(T[k], pin.exp6(xi[k]).homogeneous, atol=5e-14, rtol=0)


def test_one_element_paths_equal_the_batched_ones():
    """exp6, log6 and log3 of a single twist, transform or rotation equal the batched results to 1 ulp-level."""
    xi = twists_with_angles(SPECIAL_ANGLES, per_angle=8)
    for x in xi:
        T = lie.exp6(x)
        np.testing.assert_allclose(T, lie.exp6(x[None])[0], atol=1e-15, rtol=0)
        np.testing.assert_allclose(T, mp_expm(lie.hat6(x)), atol=1.5e-15, rtol=0)
        np.testing.assert_allclose(lie.log6(T), lie.log6(T[None])[0], atol=1e-15, rtol=0)
        np.testing.assert_allclose(lie.log3(T[:3, :3]), lie.log3(T[None, :3, :3])[0], atol=1e-15, rtol=0)


def test_exp6_pure_translation():
    """A twist with zero angular part is a pure translation by v."""
    v = RNG.normal(size=(5, 3))
    T = lie.exp6(np.hstack([v, np.zeros((5, 3))]))
    np.testing.assert_array_equal(T[:, :3, :3], np.broadcast_to(np.eye(3), (5, 3, 3)))
    np.testing.assert_array_equal(T[:, :3, 3], v)


def test_log6_matches_pinocchio_and_inverts_exp6():
    """log6 equals pin.log6 and exp6(log6(T)) = T, within 1e-9 of pi included."""
    xi = twists_with_angles(SPECIAL_ANGLES)
    T = lie.exp6(xi)
    got = lie.log6(T)
    np.testing.assert_allclose(lie.exp6(got), T, atol=4e-15, rtol=0)
    np.testing.assert_allclose(got, xi, atol=1e-12, rtol=0)
    for k in range(len(xi)):
        near_pi = np.linalg.norm(xi[k, 3:]) > 3
        # pin.log6 keeps ~1e-8 near pi (its exp6(log6) round trip errs by 4e-11); ours 1e-15.
        np.testing.assert_allclose(got[k], pin.log6(pin.SE3(T[k])).vector, atol=1e-7 if near_pi else 1e-13)


def test_adjoint_matches_se3_action():
    """adjoint(T) equals pin.SE3.action and maps twists like pin.SE3.act on a Motion."""
    T = lie.exp6(RNG.normal(size=(20, 6)))
    Ad = lie.adjoint(T)
    xi = RNG.normal(size=6)
    for k in range(20):
        M = pin.SE3(T[k])
        np.testing.assert_allclose(Ad[k], M.action, atol=1e-15)
        np.testing.assert_allclose(Ad[k] @ xi, M.act(pin.Motion(xi)).vector, atol=1e-14)


def test_ad_matches_motion_action():
    """ad(xi) equals pin.Motion(xi).action (the Lie bracket matrix)."""
    xi = RNG.normal(size=(20, 6))
    A = lie.ad(xi)
    for k in range(20):
        np.testing.assert_allclose(A[k], pin.Motion(xi[k]).action, atol=0)


def test_act_and_inverse_match_se3():
    """act() equals pin.SE3.act on points; inverse() equals pin.SE3.inverse."""
    T = lie.exp6(RNG.normal(size=(20, 6)))
    p = RNG.normal(size=(20, 3))
    got = lie.act(T, p)
    Tinv = lie.inverse(T)
    for k in range(20):
        M = pin.SE3(T[k])
        np.testing.assert_allclose(got[k], M.act(p[k]), atol=1e-15)
        np.testing.assert_allclose(Tinv[k], M.inverse().homogeneous, atol=1e-15)


@pytest.mark.parametrize("angle", SPECIAL_ANGLES + [4.0, 6.0])
def test_se3_jacobians_match_series_and_pinocchio(angle):
    """left/right_jacobian6 equal the power series to 1e-14 and pin.Jexp6 to its own precision."""
    for xi in twists_with_angles([angle], per_angle=5):
        Jl = lie.left_jacobian6(xi)
        np.testing.assert_allclose(Jl, series_left_jacobian(xi), atol=2e-14 * max(1.0, np.abs(Jl).max()))
        # pin.Jexp6 loses digits for angles around 1e-3 (3.5e-8 measured); elsewhere ~1e-13.
        tol = 1e-7 if 1e-5 < angle < 0.2 else 1e-12
        np.testing.assert_allclose(Jl, pin.Jexp6(-xi), atol=tol * np.abs(Jl).max())
        np.testing.assert_allclose(lie.right_jacobian6(xi), pin.Jexp6(xi), atol=tol * np.abs(Jl).max())


def test_left_jacobian6_is_the_differential_of_exp():
    """exp(xi + d) = exp(J_l(xi) d) exp(xi) to second order (finite differences)."""
    for xi in twists_with_angles([1e-9, 0.05, 1.0, 3.0], per_angle=3):
        Jl = lie.left_jacobian6(xi)
        for k in range(6):
            d = np.zeros(6)
            d[k] = 1e-6
            lhs = lie.log6(lie.exp6(xi + d) @ lie.inverse(lie.exp6(xi - d))) / 2e-6
            np.testing.assert_allclose(lhs, Jl[:, k], atol=1e-8)


def test_so3_jacobians():
    """Jl3, Jr3 and Jr3^-1 match pin.Jexp3 / pin.Jlog3 and invert each other."""
    for a in SPECIAL_ANGLES:
        for w in random_unit(5) * a:
            np.testing.assert_allclose(lie.right_jacobian3(w), pin.Jexp3(w), atol=1e-14)
            # pin.Jlog3 loses digits around 1e-3 rad and near pi; the identity below is exact.
            tol = 1e-7 if a > 3 else 1e-10
            np.testing.assert_allclose(lie.right_jacobian3_inv(w), pin.Jlog3(pin.exp3(w)), atol=tol)
            np.testing.assert_allclose(lie.right_jacobian3_inv(w) @ lie.right_jacobian3(w), np.eye(3), atol=1e-14)
            np.testing.assert_allclose(lie.left_jacobian3(w), lie.exp3(w) @ lie.right_jacobian3(w), atol=1e-14)


def test_batched_shapes_broadcast():
    """Leading dimensions are kept: (P, N, n, 6) -> (P, N, n, 4, 4) and back."""
    xi = RNG.normal(size=(2, 3, 4, 6))
    T = lie.exp6(xi)
    assert T.shape == (2, 3, 4, 4, 4)
    assert lie.log6(T).shape == (2, 3, 4, 6)
    assert lie.left_jacobian6(xi).shape == (2, 3, 4, 6, 6)
    assert lie.adjoint(T).shape == (2, 3, 4, 6, 6)
