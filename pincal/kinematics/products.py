"""The product of exponentials, batched: tool poses of many configurations and parameter sets (eq. 1).

:func:`poe_forward` multiplies ``exp(theta_i xi_i)`` over the chain and the tool ``g_SH`` for
``(..., n, 6)`` twists and ``(..., N, n)`` joint values; :func:`poe_forward_soa` does the same on
structure-of-arrays poses for the optimisers' hot loop; :func:`screw_of` reads a twist's axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import ChainError, ShapeError
from pincal.kinematics.lie import Array


def poe_forward(twists: ArrayLike, tool: ArrayLike, Q: ArrayLike) -> Array:
    r"""Vectorised POE forward kinematics (eq. 1) for one or many parameter sets.

    Args:
        twists: ``(..., n, 6)`` base-frame joint twists ``(v, w)``; leading dimensions
            (e.g. ``P`` parameter sets of an optimizer) broadcast.
        tool: ``(..., 4, 4)`` tool transforms :math:`g_{SH}`, broadcasting like ``twists``.
        Q: ``(N, n)`` joint values [rad or m].

    Returns:
        ``(..., N, 4, 4)`` tool poses in the base frame.
    """
    R, p = poe_forward_soa(twists, tool, Q)
    T = np.zeros(R[0][0].shape + (4, 4))
    for a in range(3):
        for b in range(3):
            T[..., a, b] = R[a][b]
        T[..., a, 3] = p[a]
    T[..., 3, 3] = 1.0
    return T


def poe_forward_soa(twists: ArrayLike, tool: ArrayLike, Q: ArrayLike) -> tuple[list[list[Array]], list[Array]]:
    r"""POE forward kinematics in structure-of-arrays form, the kernel of every pose evaluation.

    Each joint's exponential is written out component by component,

    .. math:: R = \cos t\, I + \frac{\sin t}{t}[u]_\times + \frac{1-\cos t}{t^2} u u^T, \qquad
              p = \frac{\sin t}{t} x + \frac{1-\cos t}{t^2} u\times x
                  + \frac{1 - \sin t / t}{t^2} (u\cdot x)\, u,

    with :math:`(x, u) = \xi\theta` and :math:`t = |u|`, and the chain is multiplied out on
    ``(..., N)`` arrays, one per matrix entry: numpy then works on long contiguous vectors
    instead of many 4x4 matrices (about 6x faster for 30 parameter sets x 110 poses). The
    ``1 - cos`` and ``1 - sin t / t`` terms lose relative precision at small t but multiply
    :math:`t^2`-sized factors, so every entry keeps an absolute error of a few ulps.

    Args:
        twists: ``(..., n, 6)`` twists, Pinocchio order.
        tool: ``(..., 4, 4)`` tool transforms.
        Q: ``(N, n)`` joint values, or ``(..., N, n)`` (one set per parameter set, e.g. the
            effective angles of a compliance block).

    Returns:
        ``R[a][b]`` and ``p[a]``: nested lists of ``(..., N)`` arrays (rotation and position
        of the tool in the base frame).
    """
    twists = np.asarray(twists, dtype=float)
    tool = np.asarray(tool, dtype=float)
    Q = np.asarray(Q, dtype=float)
    n = twists.shape[-2]
    if Q.ndim < 2 or Q.shape[-1] != n:
        raise ShapeError("joint values Q", f"(N, {n})", Q.shape)
    if n == 0:
        shape = np.broadcast_shapes(twists.shape[:-2], tool.shape[:-2], Q.shape[:-1])
        R_acc = [[np.full(shape, float(a == b)) for b in range(3)] for a in range(3)]
        p_acc = [np.zeros(shape) for _ in range(3)]
    else:
        # Every joint's exponential in one pass ((..., n, N) components), then the chain product.
        R_all, p_all = joint_exponentials_soa(twists, np.swapaxes(Q, -1, -2))
        if R_all[0][0].size <= SMALL_BATCH * n:
            return _chain_stacked(R_all, p_all, tool)
        R_acc = [[R_all[a][b][..., 0, :] for b in range(3)] for a in range(3)]
        p_acc = [p_all[a][..., 0, :] for a in range(3)]
    for i in range(1, n):
        R = [[R_all[a][b][..., i, :] for b in range(3)] for a in range(3)]
        p = [p_all[a][..., i, :] for a in range(3)]
        p_acc = [p_acc[a] + R_acc[a][0] * p[0] + R_acc[a][1] * p[1] + R_acc[a][2] * p[2] for a in range(3)]
        R_acc = [
            [R_acc[a][0] * R[0][b] + R_acc[a][1] * R[1][b] + R_acc[a][2] * R[2][b] for b in range(3)] for a in range(3)
        ]
    Rt = [[tool[..., a, b, None] for b in range(3)] for a in range(3)]
    pt = [tool[..., a, 3, None] for a in range(3)]
    p_acc = [p_acc[a] + R_acc[a][0] * pt[0] + R_acc[a][1] * pt[1] + R_acc[a][2] * pt[2] for a in range(3)]
    R_acc = [
        [R_acc[a][0] * Rt[0][b] + R_acc[a][1] * Rt[1][b] + R_acc[a][2] * Rt[2][b] for b in range(3)] for a in range(3)
    ]
    return R_acc, p_acc


#: Up to this many poses per joint (parameter sets times configurations) the chain is multiplied
#: on stacked ``(3, 3, ...)`` arrays, two numpy calls per joint; above it entry by entry, whose
#: temporaries are 9 times smaller (:func:`poe_forward_soa`; measured on this project's 2-core
#: machine: 1.7x faster for 1 parameter set x 110 poses, 1.5x for 5 x 110, 1.4x slower for
#: 30 x 30 and 1.5x slower for 25 x 110).
SMALL_BATCH = 600


def _chain_stacked(R_all: list[list[Array]], p_all: list[Array], tool: Array) -> tuple[list[list[Array]], list[Array]]:
    """:func:`poe_forward_soa`'s chain product on stacked arrays: ``R`` ``(3, 3, ...)``, ``p`` ``(3, ...)``."""
    R_stack = np.array(R_all)  # (3, 3, ..., n, N)
    p_stack = np.array(p_all)  # (3, ..., n, N)
    R, p = R_stack[..., 0, :], p_stack[..., 0, :]
    for i in range(1, R_stack.shape[-2]):
        p = p + (R * p_stack[None, ..., i, :]).sum(axis=1)
        R = (R[:, :, None] * R_stack[None, ..., i, :]).sum(axis=1)
    lead_shape = np.broadcast_shapes(R.shape[2:-1], tool.shape[:-2])  # parameter sets of the chain and of the tool
    R = R.reshape(R.shape[:2] + (1,) * (len(lead_shape) - (R.ndim - 3)) + R.shape[2:])
    p = p.reshape(p.shape[:1] + (1,) * (len(lead_shape) - (p.ndim - 2)) + p.shape[1:])
    lead = len(lead_shape) - (tool.ndim - 2)  # leading axes of the poses the tool does not have
    Rt = np.moveaxis(tool[..., :3, :3], (-2, -1), (0, 1))
    Rt = Rt.reshape(Rt.shape[:2] + (1,) * lead + Rt.shape[2:] + (1,))  # (3, 3, ..., 1)
    pt = np.moveaxis(tool[..., :3, 3], -1, 0)
    pt = pt.reshape(pt.shape[:1] + (1,) * lead + pt.shape[1:] + (1,))
    p = p + (R * pt[None]).sum(axis=1)
    R = (R[:, :, None] * Rt[None]).sum(axis=1)
    return R, p  # indexed as the nested lists are


def joint_exponentials_soa(xi: Array, theta: Array) -> tuple[list[list[Array]], list[Array]]:
    r"""``exp(xi theta)`` as structure-of-arrays components: ``R[a][b]`` and ``p[a]``.

    Args:
        xi: twists ``(..., 6)`` (Pinocchio order); e.g. ``(n, 6)``, one per joint.
        theta: joint values broadcasting against ``xi[..., :1]`` with one more trailing axis,
            e.g. ``(n, N)`` for ``(n, 6)`` twists: every joint's exponential at every
            configuration in one pass.

    Returns:
        The rotation entries and the translation of each exponential, arrays of the broadcast
        shape (the formula is :func:`poe_forward_soa`'s). Stacks of twists (an optimizer's
        parameter sets, ``xi`` of three or more dimensions) take :func:`_screw_exponentials_soa`,
        which computes per twist what does not depend on the joint value.
    """
    if np.ndim(xi) >= 3:
        return _screw_exponentials_soa(xi, theta)
    x = [xi[..., k, None] * theta for k in range(3)]
    u = [xi[..., 3 + k, None] * theta for k in range(3)]
    t2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    zero = t2 == 0.0
    t = np.sqrt(np.where(zero, 1.0, t2))
    s, c = np.sin(t), np.cos(t)
    A = np.where(zero, 1.0, s / t)
    B = np.where(zero, 0.5, (1.0 - c) / (t * t))
    C = np.where(zero, 1.0 / 6.0, (1.0 - A) / (t * t))
    c = np.where(zero, 1.0, c)
    Cux = C * (u[0] * x[0] + u[1] * x[1] + u[2] * x[2])
    p = [
        A * x[0] + B * (u[1] * x[2] - u[2] * x[1]) + Cux * u[0],
        A * x[1] + B * (u[2] * x[0] - u[0] * x[2]) + Cux * u[1],
        A * x[2] + B * (u[0] * x[1] - u[1] * x[0]) + Cux * u[2],
    ]
    Bu = [B * u[k] for k in range(3)]
    Au = [A * u[k] for k in range(3)]
    R = [
        [c + Bu[0] * u[0], Bu[0] * u[1] - Au[2], Bu[0] * u[2] + Au[1]],
        [Bu[1] * u[0] + Au[2], c + Bu[1] * u[1], Bu[1] * u[2] - Au[0]],
        [Bu[2] * u[0] - Au[1], Bu[2] * u[1] + Au[0], c + Bu[2] * u[2]],
    ]
    return R, p


def _screw_exponentials_soa(xi: Array, theta: Array) -> tuple[list[list[Array]], list[Array]]:
    r""":func:`joint_exponentials_soa` in screw form, with per-twist factors computed once.

    With the gain :math:`g = |\omega|`, the unit axis :math:`e = \omega/g` and the angle
    :math:`\phi = g\theta`: :math:`R = \cos\phi\, I + \sin\phi\,[e]_\times + (1 - \cos\phi)\, e e^T`
    and :math:`p = (I - R)(e\times v)/g + e\,(e\cdot v/g)\,\phi` (Murray, Li and Sastry, eq. 2.36,
    for the unit twist :math:`(v/g, e)`); a prismatic twist (:math:`\omega = 0`) gives
    :math:`R = I`, :math:`p = v\theta`. Only :math:`\phi`, its sine and cosine are per joint value;
    :math:`e e^T`, :math:`e\times v/g` and :math:`e\cdot v/g` are per twist.
    """
    v, w = xi[..., :3], xi[..., 3:]
    g2 = np.einsum("...i,...i->...", w, w)
    prismatic = g2 == 0.0
    g = np.sqrt(np.where(prismatic, 1.0, g2))
    e = w / g[..., None]  # zero for a prismatic twist
    phi = g[..., None] * theta
    s = np.sin(phi)
    c = np.where(prismatic[..., None], 1.0, np.cos(phi))
    omc = 1.0 - c
    exv = np.cross(e, v) / g[..., None]
    ev = np.einsum("...i,...i->...", e, v) / g
    slide = np.where(prismatic[..., None], v, 0.0)  # p = v theta for a prismatic twist
    ee = e[..., :, None] * e[..., None, :]
    R: list[list[Array]] = [[c] * 3 for _ in range(3)]
    for a in range(3):
        for b in range(3):
            entry = omc * ee[..., a, b, None]
            if a == b:
                entry = entry + c
            else:
                k = 3 - a - b  # the skew part: +e_k for (2,1), (0,2), (1,0); -e_k for the others
                sign = 1.0 if (a, b) in ((2, 1), (0, 2), (1, 0)) else -1.0
                entry = entry + (sign * e[..., k, None]) * s
            R[a][b] = entry
    p = [
        exv[..., a, None]
        - (R[a][0] * exv[..., 0, None] + R[a][1] * exv[..., 1, None] + R[a][2] * exv[..., 2, None])
        + (e[..., a] * ev)[..., None] * phi
        + slide[..., a, None] * theta
        for a in range(3)
    ]
    return R, p


def screw_of(twist: ArrayLike) -> tuple[float, Array, Array, float]:
    r"""Decompose a twist into ``(gain, direction, point, pitch)``.

    For :math:`\omega \ne 0`: gain :math:`|\omega|`, unit direction :math:`\omega/|\omega|`, the
    point of the screw axis nearest the origin :math:`\omega\times v/|\omega|^2` and pitch
    :math:`\omega\cdot v/|\omega|^2` [m/rad]. For :math:`\omega = 0` (prismatic): gain
    :math:`|v|`, direction :math:`v/|v|`, point 0, pitch ``inf``.
    """
    twist = np.asarray(twist, dtype=float)
    v, w = twist[:3], twist[3:]
    w_norm = float(np.linalg.norm(w))
    if w_norm == 0.0:
        v_norm = float(np.linalg.norm(v))
        if v_norm == 0.0:
            raise ChainError("a zero twist is not a joint")
        return v_norm, v / v_norm, np.zeros(3), float("inf")
    return w_norm, w / w_norm, np.cross(w, v) / w_norm**2, float(w @ v) / w_norm**2
