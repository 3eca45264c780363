r"""Batched Lie-group helpers for SO(3) and SE(3).

Every function works on stacks: a twist array has shape ``(..., 6)``, a rotation
``(..., 3, 3)``, a homogeneous transform ``(..., 4, 4)``. Twists follow
Pinocchio's order, linear part first:

.. math:: \xi = (v, \omega), \qquad
          \hat\xi = \begin{pmatrix} [\omega]_\times & v \\ 0 & 0 \end{pmatrix}.

The results agree with ``pin.exp3``, ``pin.log3``, ``pin.exp6``, ``pin.log6``,
``pin.SE3.action`` and ``pin.Jexp6`` (tests/test_lie.py), including rotation
angles within 1e-9 of 0 and of pi. Coefficients that are 0/0 at angle 0 switch
to their Taylor series below :data:`SERIES_THRESHOLD`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: Below this rotation angle [rad] the 0/0 coefficients use Taylor series
#: (truncated after t**6: the first omitted term is below 1e-17).
SERIES_THRESHOLD = 1e-2

#: Above this angle [rad] ``log3`` reads the axis from the symmetric part of R,
#: where the skew part (of size sin t) has lost its relative precision.
_NEAR_PI_COS = -0.5

_JL_SERIES_THRESHOLD = 0.1


def _series_or(t: Array, series: Array, closed: Callable[[Array], Array], threshold: float = SERIES_THRESHOLD) -> Array:
    """Return ``series`` where ``t < threshold`` and ``closed(t)`` elsewhere."""
    small = t < threshold
    t_safe = np.where(small, 1.0, t)
    return np.where(small, series, closed(t_safe))


def _coeff_sin(t: Array) -> Array:
    """sin(t)/t."""
    t2 = t * t
    return _series_or(t, 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42)), lambda s: np.sin(s) / s)


def _coeff_cos(t: Array) -> Array:
    """(1 - cos t)/t^2, written 0.5 (sin(t/2)/(t/2))^2 so that nothing cancels."""
    return 0.5 * _coeff_sin(0.5 * t) ** 2


def _coeff_sin3(t: Array) -> Array:
    """(t - sin t)/t^3."""
    t2 = t * t
    return _series_or(t, 1 / 6 - t2 / 120 * (1 - t2 / 42 * (1 - t2 / 72)), lambda s: (s - np.sin(s)) / s**3)


def _coeff_log(t: Array) -> Array:
    """(1 - t sin t / (2 (1 - cos t))) / t^2, the V^{-1} coefficient of log6.

    With 1 - cos t = 2 sin^2(t/2) the only cancellation left is ``1 - x``, x = 1 - O(t^2).
    """
    t2 = t * t
    return _series_or(
        t,
        1 / 12 + t2 / 720 + t2 * t2 / 30240 + t2**3 / 1209600,
        lambda s: (1 - s * np.sin(s) / (4 * np.sin(0.5 * s) ** 2)) / s**2,
    )


def _scalar_coeffs(t: float) -> tuple[float, float, float]:
    """``sin t / t``, ``(1 - cos t) / t^2`` and ``(t - sin t) / t^3`` of one angle, as the batched coefficients."""
    if t < SERIES_THRESHOLD:
        t2 = t * t
        a = 1 - t2 / 6 * (1 - t2 / 20 * (1 - t2 / 42))
        h = 0.25 * t2  # (t/2)^2
        half = 1 - h / 6 * (1 - h / 20 * (1 - h / 42))
        return a, 0.5 * half * half, 1 / 6 - t2 / 120 * (1 - t2 / 42 * (1 - t2 / 72))
    sin_t = math.sin(t)
    half = math.sin(0.5 * t) / (0.5 * t) if 0.5 * t >= SERIES_THRESHOLD else _scalar_coeffs(0.5 * t)[0]
    return sin_t / t, 0.5 * half * half, (t - sin_t) / t**3


def _hat3_one(w: Array) -> Array:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def cross(a: ArrayLike, b: ArrayLike) -> Array:
    """Cross product of ``(..., 3)`` vectors (``np.cross`` without its overhead on small arrays)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def hat3(w: ArrayLike) -> Array:
    """Skew matrix ``[w]x`` of ``(..., 3)`` vectors, shape ``(..., 3, 3)``."""
    w = np.asarray(w, dtype=float)
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def vee3(W: ArrayLike) -> Array:
    """Inverse of :func:`hat3` (reads the skew part of ``W``)."""
    W = np.asarray(W, dtype=float)
    return 0.5 * np.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]], axis=-1
    )


def hat6(xi: ArrayLike) -> Array:
    """4x4 matrix of ``(..., 6)`` twists ``(v, w)``, shape ``(..., 4, 4)``."""
    xi = np.asarray(xi, dtype=float)
    X = np.zeros(xi.shape[:-1] + (4, 4))
    X[..., :3, :3] = hat3(xi[..., 3:])
    X[..., :3, 3] = xi[..., :3]
    return X


def vee6(X: ArrayLike) -> Array:
    """Inverse of :func:`hat6`: ``(..., 4, 4)`` -> ``(..., 6)`` as ``(v, w)``."""
    X = np.asarray(X, dtype=float)
    return np.concatenate([X[..., :3, 3], vee3(X[..., :3, :3])], axis=-1)


def exp3(w: ArrayLike) -> Array:
    r"""Rodrigues' formula :math:`R = I + \frac{\sin t}{t} W + \frac{1 - \cos t}{t^2} W^2`."""
    w = np.asarray(w, dtype=float)
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    W = hat3(w)
    return np.eye(3) + _coeff_sin(t) * W + _coeff_cos(t) * (W @ W)


def log3(R: ArrayLike) -> Array:
    """Rotation vector of ``(..., 3, 3)`` rotations, angle in [0, pi].

    The angle comes from ``atan2(|skew|, (tr R - 1)/2)``; near pi the axis is
    read from the symmetric part ``(R + R^T)/2 - cos(t) I = (1 - cos t) a a^T``
    and its sign from the skew part, so that the result keeps full precision
    within 1e-9 of pi.
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):  # one rotation away from pi: the generic branch in scalars
        s1 = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        sin1 = math.sqrt(float(s1 @ s1))
        cos1 = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
        if cos1 >= _NEAR_PI_COS:
            t1 = math.atan2(sin1, cos1)
            t2 = t1 * t1
            if t1 < SERIES_THRESHOLD:
                return (1 + t2 / 6 + 7 * t2 * t2 / 360 + 31 * t2**3 / 15120) * s1
            return (t1 / sin1) * s1
    s = vee3(R)  # sin(t) * axis
    sin_t = np.linalg.norm(s, axis=-1)
    cos_t = np.clip(0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    t = np.arctan2(sin_t, cos_t)

    # Generic branch: w = t / sin(t) * s, with the series t/sin t near 0.
    t2 = t * t
    small = t < SERIES_THRESHOLD
    sin_safe = np.where(small | (sin_t == 0), 1.0, sin_t)
    factor = np.where(small, 1 + t2 / 6 + 7 * t2 * t2 / 360 + 31 * t2**3 / 15120, t / sin_safe)
    w = factor[..., None] * s

    near_pi = cos_t < _NEAR_PI_COS
    if np.any(near_pi):
        Rp, cp, sp, tp = R[near_pi], cos_t[near_pi], s[near_pi], t[near_pi]
        B = 0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - cp[:, None, None] * np.eye(3)
        diag = np.diagonal(B, axis1=-2, axis2=-1)
        k = np.argmax(diag, axis=-1)
        rows = np.arange(len(k))
        axis = B[rows, :, k] / np.sqrt(diag[rows, k] * (1.0 - cp))[:, None]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.where(np.einsum("ij,ij->i", axis, sp) < 0, -1.0, 1.0)
        w[near_pi] = (sign * tp)[:, None] * axis
    return w


def left_jacobian3(w: ArrayLike) -> Array:
    """Left Jacobian of SO(3): ``exp3(w + d) = exp3(J_l d) exp3(w)`` to first order."""
    w = np.asarray(w, dtype=float)
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    W = hat3(w)
    return np.eye(3) + _coeff_cos(t) * W + _coeff_sin3(t) * (W @ W)


def right_jacobian3(w: ArrayLike) -> Array:
    """Right Jacobian of SO(3) (``pin.Jexp3``): ``exp3(w + d) = exp3(w) exp3(J_r d)``."""
    return left_jacobian3(-np.asarray(w, dtype=float))


def right_jacobian3_inv(w: ArrayLike) -> Array:
    """Inverse right Jacobian of SO(3), ``pin.Jlog3(exp3(w))``: ``log3(exp3(w) exp3(d)) = w + J d``."""
    w = np.asarray(w, dtype=float)
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    W = hat3(w)
    return np.eye(3) + 0.5 * W + _coeff_log(t) * (W @ W)


def exp6(xi: ArrayLike) -> Array:
    r"""Exponential of ``(..., 6)`` twists, ``(..., 4, 4)`` transforms.

    .. math:: \exp\hat\xi = \begin{pmatrix} \exp[\omega]_\times & V v \\ 0 & 1\end{pmatrix},
              \quad V = I + \frac{1-\cos t}{t^2} W + \frac{t - \sin t}{t^3} W^2.
    """
    xi = np.asarray(xi, dtype=float)
    if xi.shape == (6,):  # one twist: the same coefficients without the batched machinery
        W = _hat3_one(xi[3:])
        W2 = W @ W
        a1, b1, c1 = _scalar_coeffs(math.sqrt(float(xi[3:] @ xi[3:])))
        T = np.eye(4)
        T[:3, :3] += a1 * W + b1 * W2
        T[:3, 3] = xi[:3] + (b1 * W + c1 * W2) @ xi[:3]
        return T
    w, v = xi[..., 3:], xi[..., :3]
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    W = hat3(w)
    W2 = W @ W
    b, c = _coeff_cos(t), _coeff_sin3(t)
    T = np.zeros(xi.shape[:-1] + (4, 4))
    T[..., :3, :3] = np.eye(3) + _coeff_sin(t) * W + b * W2
    T[..., :3, 3] = np.einsum("...ij,...j->...i", np.eye(3) + b * W + c * W2, v)
    T[..., 3, 3] = 1.0
    return T


def log6(T: ArrayLike) -> Array:
    """Logarithm of ``(..., 4, 4)`` transforms, ``(..., 6)`` twists ``(v, w)``, angle in [0, pi]."""
    T = np.asarray(T, dtype=float)
    w = log3(T[..., :3, :3])
    if T.shape == (4, 4):  # one transform
        W = _hat3_one(w)
        t = math.sqrt(float(w @ w))
        if t < SERIES_THRESHOLD:
            t2 = t * t
            k = 1 / 12 + t2 / 720 + t2 * t2 / 30240 + t2**3 / 1209600
        else:
            k = (1 - t * math.sin(t) / (4 * math.sin(0.5 * t) ** 2)) / (t * t)
        return np.concatenate([(np.eye(3) - 0.5 * W + k * (W @ W)) @ T[:3, 3], w])
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    W = hat3(w)
    V_inv = np.eye(3) - 0.5 * W + _coeff_log(t) * (W @ W)
    v = np.einsum("...ij,...j->...i", V_inv, T[..., :3, 3])
    return np.concatenate([v, w], axis=-1)


def inverse(T: ArrayLike) -> Array:
    """Inverse of ``(..., 4, 4)`` rigid transforms."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def act(T: ArrayLike, points: ArrayLike) -> Array:
    """Apply ``(..., 4, 4)`` transforms to ``(..., 3)`` points (``pin.SE3.act`` on a point)."""
    T = np.asarray(T, dtype=float)
    points = np.asarray(points, dtype=float)
    return np.einsum("...ij,...j->...i", T[..., :3, :3], points) + T[..., :3, 3]


def adjoint(T: ArrayLike) -> Array:
    r"""Adjoint of ``(..., 4, 4)`` transforms in Pinocchio order (``pin.SE3.action``).

    .. math:: \mathrm{Ad}_T = \begin{pmatrix} R & [p]_\times R \\ 0 & R \end{pmatrix}.
    """
    T = np.asarray(T, dtype=float)
    R, p = T[..., :3, :3], T[..., :3, 3]
    Ad = np.zeros(T.shape[:-2] + (6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., :3, 3:] = hat3(p) @ R
    return Ad


def ad(xi: ArrayLike) -> Array:
    r"""Small adjoint (Lie bracket matrix) of ``(..., 6)`` twists, Pinocchio order.

    .. math:: \mathrm{ad}_\xi = \begin{pmatrix} [\omega]_\times & [v]_\times \\ 0 & [\omega]_\times \end{pmatrix}.
    """
    xi = np.asarray(xi, dtype=float)
    W = hat3(xi[..., 3:])
    out = np.zeros(xi.shape[:-1] + (6, 6))
    out[..., :3, :3] = W
    out[..., 3:, 3:] = W
    out[..., :3, 3:] = hat3(xi[..., :3])
    return out


def left_jacobian6(xi: ArrayLike) -> Array:
    r"""Left Jacobian of SE(3), ``pin.Jexp6(-xi)``: ``exp(xi + d) = exp(J_l d) exp(xi)``.

    The closed form of Okamura and Park (docs/method.md, with :math:`\theta = 1`) is a polynomial in
    :math:`\Omega = \mathrm{ad}_\xi`, :math:`t = |\omega|`:

    .. math:: J_l = I + a_1\Omega + a_2\Omega^2 + a_3\Omega^3 + a_4\Omega^4,\quad
              a_1 = \tfrac{4 - t\sin t - 4\cos t}{2t^2},\ a_2 = \tfrac{4t - 5\sin t + t\cos t}{2t^3},\
              a_3 = \tfrac{2 - t\sin t - 2\cos t}{2t^4},\ a_4 = \tfrac{2t - 3\sin t + t\cos t}{2t^5}.

    It is evaluated block by block, without the 6x6 powers: with :math:`W = [\omega]_\times`,
    :math:`V = [v]_\times`, :math:`W^3 = -t^2 W` and the identities :math:`[a]_\times[b]_\times = b a^T - (a\cdot b) I`,
    :math:`[a]_\times[b]_\times[a]_\times = -(a\cdot b)[a]_\times`,

    .. math:: J_l = \begin{pmatrix} J_3 & Q \\ 0 & J_3 \end{pmatrix},\quad
              J_3 = I + b_1 W + b_2 W^2,\quad
              Q = b_1 V + b_2 (v\omega^T + \omega v^T - 2 (\omega\cdot v) I)
                  - 2 a_3 (\omega\cdot v) W - 2 a_4 (\omega\cdot v) W^2,

    with :math:`b_1 = a_1 - t^2 a_3 = (1 - \cos t)/t^2` and :math:`b_2 = a_2 - t^2 a_4 = (t - \sin t)/t^3`
    (:math:`J_3` is the left Jacobian of SO(3)). The paper's twist coefficient matrix (eq. 6) is
    ``A_i = theta_i * left_jacobian6(theta_i * xi_i)``.
    """
    xi = np.asarray(xi, dtype=float)
    v, w = xi[..., :3], xi[..., 3:]
    t2 = np.einsum("...i,...i->...", w, w)
    b1, b2, a3, a4 = _left_jacobian6_coefficients(np.sqrt(t2))
    wv = np.einsum("...i,...i->...", w, v)
    W, V = hat3(w), hat3(v)
    W2 = w[..., :, None] * w[..., None, :]
    diagonal = np.arange(3)
    W2[..., diagonal, diagonal] -= t2[..., None]
    vw = v[..., :, None] * w[..., None, :]
    out = np.empty(xi.shape[:-1] + (6, 6))
    J3 = b1[..., None, None] * W + b2[..., None, None] * W2
    J3[..., diagonal, diagonal] += 1.0
    out[..., :3, :3] = J3
    out[..., 3:, 3:] = J3
    out[..., 3:, :3] = 0.0
    Q = b1[..., None, None] * V + b2[..., None, None] * (vw + np.swapaxes(vw, -1, -2))
    Q -= (2 * a3 * wv)[..., None, None] * W + (2 * a4 * wv)[..., None, None] * W2
    Q[..., diagonal, diagonal] -= (2 * b2 * wv)[..., None]
    out[..., :3, 3:] = Q
    return out


def _left_jacobian6_coefficients(t: Array) -> tuple[Array, Array, Array, Array]:
    """``b1, b2, a3, a4`` of :func:`left_jacobian6` at angles ``t`` (one sine and cosine each)."""
    t2 = t * t
    t4 = t2 * t2
    t8 = t4 * t4
    # The closed forms cancel like t**k/t**k; their series (to t**8) take over below 0.1 rad,
    # where the first omitted term is below 1e-18.
    small = t < _JL_SERIES_THRESHOLD
    s_ = np.where(small, 1.0, t)
    sin, cos = np.sin(s_), np.cos(s_)
    b1 = np.where(small, 0.5 - t2 / 24 * (1 - t2 / 30 * (1 - t2 / 56)), (1 - cos) / (s_ * s_))
    b2 = np.where(small, 1 / 6 - t2 / 120 * (1 - t2 / 42 * (1 - t2 / 72)), (s_ - sin) / s_**3)
    a3 = np.where(
        small,
        1 / 24 - t2 / 360 + t4 / 13440 - t4 * t2 / 907200 + t8 / 95800320,
        (2 - s_ * sin - 2 * cos) / (2 * s_**4),
    )
    a4 = np.where(
        small,
        1 / 120 - t2 / 2520 + t4 / 120960 - t4 * t2 / 9979200 + t8 / 1245404160,
        (2 * s_ - 3 * sin + s_ * cos) / (2 * s_**5),
    )
    return b1, b2, a3, a4


def right_jacobian6(xi: ArrayLike) -> Array:
    """Right Jacobian of SE(3), ``pin.Jexp6(xi)``: ``exp(xi + d) = exp(xi) exp(J_r d)``."""
    return left_jacobian6(-np.asarray(xi, dtype=float))


#: A matrix is accepted as a rotation when :math:`|R^T R - I|_{max}` and :math:`|\det R - 1|` are below this.
ROTATION_TOL = 1e-6


def rotation_defect(R: ArrayLike) -> Array:
    r"""How far each ``(..., 3, 3)`` matrix is from a rotation: :math:`\max(|R^T R - I|_{max}, |\det R - 1|)`.

    0 for a rotation; about 1 for a reflection (det -1), a zero or a scaled matrix; NaN stays NaN.
    """
    R = np.asarray(R, dtype=float)
    gram = np.swapaxes(R, -1, -2) @ R - np.eye(3)
    return np.maximum(np.abs(gram).max(axis=(-2, -1)), np.abs(np.linalg.det(R) - 1.0))


def check_rotations(R: ArrayLike, what: str = "rotations") -> None:
    """Raise ``InputError`` naming the first of the ``(N, 3, 3)`` matrices that is not a rotation.

    Raises:
        InputError: a matrix is not orthonormal with determinant +1 within :data:`ROTATION_TOL`.
    """
    from pincal.exceptions import InputError

    defect = rotation_defect(R)
    bad = np.flatnonzero(~(defect.reshape(-1) <= ROTATION_TOL))
    if bad.size:
        k = int(bad[0])
        raise InputError(
            f"{what}: matrix {k} is not a rotation (orthonormal with det +1 within {ROTATION_TOL:g}; "
            f"its defect is {float(defect.reshape(-1)[k]):.3g}); {bad.size} of {defect.size} matrices fail"
        )
