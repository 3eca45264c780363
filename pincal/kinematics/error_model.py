r"""Kinematic error models: a parameter vector -> the chain's twists and tool, with Jacobians.

Two parameterisations of the errors of a :class:`~pincal.kinematics.poe.PoeModel` are offered:

``"poe42"`` (the paper's, eqs. 2-7)
    All six coordinates of every joint twist are free, :math:`\xi_i = \xi_i^0 + \delta\xi_i`,
    plus six for the tool: ``6 n + 6`` parameters (42 for a 6R arm). Estimates may carry joint
    gains (:math:`|\omega_i| \ne 1`) and pitches (:math:`v_i\cdot\omega_i \ne 0`), which a URDF
    cannot hold.

``"revolute"``
    Every joint stays a pure revolute (unit axis, zero pitch) or prismatic joint: complete and
    minimal, 4 parameters per revolute joint (2 tilt the axis, 2 shift its line), 2 per
    prismatic joint (tilt), 6 for the tool: 30 for a 6R arm. Every estimate is exactly a URDF.

Both use the same tool error, a right perturbation :math:`g_{SH} = g_{SH}^0 \exp(\delta\xi_{SH})`
(method.md section 12), and the same parameter order: joint blocks base to tool, then the tool
block; within a twist block Pinocchio order, linear part first. The paper's table layout
(Table 2: rows :math:`\delta\omega` [rad] then :math:`\delta v` [mm], one column per twist) is
available through :meth:`ErrorModel.to_paper_table`.

The identification Jacobian of the chain (eq. 7) is assembled from the twist Jacobians of
:meth:`ErrorModel.twist_jacobians` by :func:`spatial_jacobian`:

.. math:: (\delta g\, g^{-1})^\vee = \sum_i \mathrm{Ad}\Big(\prod_{k<i} e^{\hat\xi_k\theta_k}\Big)
          A_i\, \delta\xi_i + \mathrm{Ad}(g)\, J_r(\delta\xi_{SH})\, d\delta\xi_{SH},
          \qquad A_i = \theta_i J_l(\theta_i \xi_i),

where :math:`A_i` is the paper's twist coefficient matrix (eq. 6), :math:`J_l` the left
Jacobian of SE(3) (``lie.left_jacobian6``; ``pin.Jexp6(-x)`` in Pinocchio).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from pincal.exceptions import InputError, ShapeError
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.kinematics.products import joint_exponentials_soa

ANGLE, LENGTH = "rad", "m"
_AXES = "xyz"


class ErrorModel(ABC):
    """A parameterisation of the kinematic errors of a nominal POE model.

    Subclasses define the joint blocks; the tool block (6 parameters, right perturbation of
    :math:`g_{SH}`) is common. Parameter vectors ``p`` have shape ``(B,)`` or ``(P, B)``.
    """

    name: ClassVar[str]
    #: How :meth:`describe` counts the parameters (e.g. ``6n + 6``).
    count_rule: ClassVar[str] = ""

    def __init__(self, nominal: PoeModel) -> None:
        self.nominal = nominal
        sizes = [self._joint_block_size(k) for k in range(nominal.n_joints)] + [6]
        starts = np.concatenate([[0], np.cumsum(sizes)])
        #: slices of each joint's block, then the tool's, in the parameter vector.
        self.blocks: tuple[slice, ...] = tuple(
            slice(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:], strict=True)
        )
        self.n_params: int = int(starts[-1])
        names, units = [], []
        for k, joint in enumerate(nominal.joint_names):
            for label, unit in self._joint_block_labels(k):
                names.append(f"{joint}.{label} [{unit}]")
                units.append(unit)
        for label, unit in _TWIST_LABELS:
            names.append(f"tool.{label} [{unit}]")
            units.append(unit)
        #: ``"joint.label [unit]"`` per parameter.
        self.param_names: tuple[str, ...] = tuple(names)
        #: ``"rad"`` or ``"m"`` per parameter (angles, lengths): the search box and scaling use it.
        self.param_units: tuple[str, ...] = tuple(units)

    # ------------------------------------------------------------------ per subclass
    @abstractmethod
    def _joint_block_size(self, k: int) -> int: ...

    @abstractmethod
    def _joint_block_labels(self, k: int) -> list[tuple[str, str]]: ...

    @abstractmethod
    def twists(self, p: ArrayLike) -> Array:
        """Joint twists ``(..., n, 6)`` of parameter vectors ``(..., B)``."""

    @abstractmethod
    def twist_jacobians(self, p: ArrayLike) -> list[Array]:
        """Per joint, ``d xi_k / d p_block_k`` as a ``(6, block size)`` array, at one ``p``."""

    def twist_jacobian_stack(self, p: ArrayLike) -> Array | None:
        """The twist Jacobians of every joint stacked ``(n, 6, w)``, zero-padded to the widest block.

        None when every block is the identity (the product with it is then skipped); the
        columns that belong to the parameters are :attr:`stack_columns`.
        """
        blocks = self.twist_jacobians(p)
        width = max((b.shape[1] for b in blocks), default=0)
        out = np.zeros((len(blocks), 6, width))
        for k, b in enumerate(blocks):
            out[k, :, : b.shape[1]] = b
        return out

    @property
    def stack_columns(self) -> Array:
        """Indices of the joint parameters in the flattened ``(n * w)`` columns of :meth:`twist_jacobian_stack`."""
        if not hasattr(self, "_stack_columns"):
            sizes = [b.stop - b.start for b in self.blocks[:-1]]
            width = max(sizes, default=0)
            self._stack_columns = np.concatenate(
                [k * width + np.arange(size) for k, size in enumerate(sizes)] or [np.zeros(0, dtype=int)]
            ).astype(int)
        return self._stack_columns

    @abstractmethod
    def joint_parameters(self, twists: ArrayLike) -> Array:
        """Inverse of :meth:`twists` for one set of twists: the joint part of ``p``.

        Raises:
            InputError: the twists are not representable in this model.
        """

    # ------------------------------------------------------------------ common
    def zero(self) -> Array:
        """The parameter vector of the nominal model."""
        return np.zeros(self.n_params)

    def describe(self) -> str:
        """``poe42 (6n + 6 = 48 parameters for 7 joints)``: the name and how its parameters add up."""
        n = self.nominal.n_joints
        rule = f"{self.count_rule} = " if self.count_rule else ""
        return f"{self.name} ({rule}{self.n_params} parameters for {n} joint{'s' if n != 1 else ''})"

    def _check(self, p: ArrayLike) -> Array:
        p = np.asarray(p, dtype=float)
        if p.shape[-1:] != (self.n_params,):
            raise ShapeError(f"{self.name} parameters", f"(..., {self.n_params})", p.shape)
        return p

    def tool(self, p: ArrayLike) -> Array:
        r"""Tool transforms ``(..., 4, 4)``: :math:`g_{SH}^0 \exp(p_{tool})`."""
        p = self._check(p)
        return self.nominal.tool_matrix @ lie.exp6(p[..., self.blocks[-1]])

    def tool_jacobian(self, p: ArrayLike) -> Array:
        """Right Jacobian ``(6, 6)`` of the tool block: body-frame change of :math:`g_{SH}` per parameter."""
        return lie.right_jacobian6(self._check(p)[self.blocks[-1]])

    def poe(self, p: ArrayLike) -> PoeModel:
        """The POE model of one parameter vector (the calibrated model)."""
        p = self._check(p)
        return self.nominal.replace_kinematics(self.twists(p), self.tool(p))

    def parameters_of(self, poe: PoeModel) -> Array:
        """Parameter vector that reproduces ``poe`` (same chain), the inverse of :meth:`poe`."""
        tool = lie.log6(self.nominal.tool.inverse().homogeneous @ poe.tool_matrix)
        return np.concatenate([self.joint_parameters(poe.twists), tool])

    def to_paper_table(self, p: ArrayLike) -> Array:
        r"""Twist errors in the paper's Table 2 layout, ``(6, n + 1)``.

        Rows :math:`\delta\omega_x, \delta\omega_y, \delta\omega_z` [rad] and
        :math:`\delta v_x, \delta v_y, \delta v_z` [mm]; columns :math:`\xi_1..\xi_n`, then
        :math:`\xi_{SH}` (whose column is the tool block, :math:`g_{SH} = g_{SH}^0 \exp(\delta\xi_{SH})`).
        """
        p = self._check(p)
        deltas = np.vstack([self.twists(p) - self.nominal.twists, p[self.blocks[-1]][None]])
        return np.vstack([deltas[:, 3:].T, deltas[:, :3].T * 1e3])

    def from_paper_table(self, table: ArrayLike) -> Array:
        """Parameter vector of twist errors given in the paper's layout (see :meth:`to_paper_table`)."""
        table = np.asarray(table, dtype=float)
        n = self.nominal.n_joints
        if table.shape != (6, n + 1):
            raise ShapeError("paper table", f"(6, {n + 1})", table.shape)
        deltas = np.hstack([table[3:].T * 1e-3, table[:3].T])  # (n + 1, 6), Pinocchio order, SI
        joints = self.joint_parameters(self.nominal.twists + deltas[:n])
        return np.concatenate([joints, deltas[n]])


_TWIST_LABELS = [(f"dv{a}", LENGTH) for a in _AXES] + [(f"dw{a}", ANGLE) for a in _AXES]


class Poe42(ErrorModel):
    """The paper's model: all six twist coordinates of every joint free, plus the tool (6n + 6)."""

    name = "poe42"
    count_rule = "6n + 6"  # the paper's name counts its 6-joint arm: 42 = 6 * 6 + 6

    def _joint_block_size(self, k: int) -> int:
        return 6

    def _joint_block_labels(self, k: int) -> list[tuple[str, str]]:
        return _TWIST_LABELS

    def twists(self, p: ArrayLike) -> Array:
        r""":math:`\xi_i = \xi_i^0 + \delta\xi_i`."""
        p = self._check(p)
        n = self.nominal.n_joints
        return self.nominal.twists + p[..., : 6 * n].reshape(p.shape[:-1] + (n, 6))

    def twist_jacobians(self, p: ArrayLike) -> list[Array]:
        """Identity blocks."""
        return [np.eye(6)] * self.nominal.n_joints

    def twist_jacobian_stack(self, p: ArrayLike) -> Array | None:
        """None: every block is the identity."""
        return None

    def joint_parameters(self, twists: ArrayLike) -> Array:
        """Twist differences, flattened."""
        return (np.asarray(twists, dtype=float) - self.nominal.twists).reshape(-1)


class RevoluteErrors(ErrorModel):
    r"""Errors that keep every joint a pure revolute or prismatic joint (4 r + 2 p + 6 parameters).

    Revolute joint k with nominal unit axis :math:`\omega^0` through the point :math:`q^0` (its
    joint frame's origin) and two unit vectors :math:`b, c \perp \omega^0` (from the joint
    frame's axes):

    .. math:: \omega = \frac{\omega^0 + \alpha b + \beta c}{|\omega^0 + \alpha b + \beta c|},
              \qquad q = q^0 + \gamma b + \eta c, \qquad \xi = (q\times\omega + h\,\omega,\ \omega),

    with :math:`\alpha, \beta` [rad] tilting the axis, :math:`\gamma, \eta` [m] shifting it and
    the nominal pitch :math:`h` (0 for a revolute joint) kept. A prismatic joint has only the
    tilt of its direction :math:`d = (d^0 + \alpha b + \beta c)/|\cdot|`, :math:`\xi = (d, 0)`.
    """

    name = "revolute"
    count_rule = "4 per revolute + 2 per prismatic joint + 6"

    def __init__(self, nominal: PoeModel) -> None:
        axes, points, bases, pitches = [], [], [], []
        for k in range(nominal.n_joints):
            xi = nominal.twists[k]
            frame = nominal.joint_frames[k]
            if nominal.joint_kinds[k] == PRISMATIC:
                axis = xi[:3] / np.linalg.norm(xi[:3])
                pitch = 0.0
            else:
                axis = xi[3:] / np.linalg.norm(xi[3:])
                pitch = float(axis @ xi[:3])
            # b: the joint frame axis least aligned with the joint axis, made perpendicular to it.
            R = frame[:3, :3]
            e = R[:, np.argmin(np.abs(R.T @ axis))]
            b = e - axis * (axis @ e)
            b /= np.linalg.norm(b)
            axes.append(axis)
            points.append(frame[:3, 3])
            bases.append((b, np.cross(axis, b)))
            pitches.append(pitch)
        self._axes = np.array(axes)
        self._points = np.array(points)
        self._b = np.array([b for b, _ in bases])
        self._c = np.array([c for _, c in bases])
        self._pitch = np.array(pitches)
        self._prismatic = np.array([kind == PRISMATIC for kind in nominal.joint_kinds])
        super().__init__(nominal)

    def _joint_block_size(self, k: int) -> int:
        return 2 if self.nominal.joint_kinds[k] == PRISMATIC else 4

    def _joint_block_labels(self, k: int) -> list[tuple[str, str]]:
        tilt = [("tilt_b", ANGLE), ("tilt_c", ANGLE)]
        return tilt if self.nominal.joint_kinds[k] == PRISMATIC else tilt + [("shift_b", LENGTH), ("shift_c", LENGTH)]

    def _blocks4(self, p: Array) -> Array:
        """``(..., n, 4)`` per-joint ``(alpha, beta, gamma, eta)`` (zeros where a prismatic joint has none)."""
        if not hasattr(self, "_gather"):
            gather = np.full((self.nominal.n_joints, 4), self.n_params)  # index of an appended zero
            for k, block in enumerate(self.blocks[:-1]):
                gather[k, : block.stop - block.start] = np.arange(block.start, block.stop)
            self._gather = gather
        padded = np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
        return padded[..., self._gather]

    def _axes_and_points(self, p: Array) -> tuple[Array, Array, Array, Array]:
        """Unnormalised direction u, its norm, unit axis and line point, each ``(..., n, 3)``."""
        blk = self._blocks4(p)
        u = self._axes + blk[..., 0:1] * self._b + blk[..., 1:2] * self._c
        norm = np.linalg.norm(u, axis=-1, keepdims=True)
        q = self._points + blk[..., 2:3] * self._b + blk[..., 3:4] * self._c
        return u, norm, u / norm, q

    def twists(self, p: ArrayLike) -> Array:
        """Unit-axis twists of the tilted and shifted joint axes (all joints at once)."""
        p = self._check(p)
        _, _, axis, q = self._axes_and_points(p)
        v = lie.cross(q, axis) + self._pitch[:, None] * axis
        prismatic = self._prismatic[:, None]
        return np.concatenate([np.where(prismatic, axis, v), np.where(prismatic, 0.0, axis)], axis=-1)

    def twist_jacobians(self, p: ArrayLike) -> list[Array]:
        """Analytic ``d xi / d (alpha, beta[, gamma, eta])`` per joint."""
        J = self.twist_jacobian_stack(p)
        return [J[k, :, :2] if self._prismatic[k] else J[k] for k in range(self.nominal.n_joints)]

    def twist_jacobian_stack(self, p: ArrayLike) -> Array:
        """``(n, 6, 4)`` for every joint at once; a prismatic joint's last two columns are zero."""
        p = self._check(p)
        _, norm, axis, q = self._axes_and_points(p)
        J = np.zeros((self.nominal.n_joints, 6, 4))
        for j, e in enumerate((self._b, self._c)):
            # d(u/|u|) = (e - axis (axis . e)) / |u| for u = axis0 + alpha b + beta c
            da = (e - axis * np.sum(axis * e, axis=-1, keepdims=True)) / norm
            J[:, :3, j] = np.where(self._prismatic[:, None], da, lie.cross(q, da) + self._pitch[:, None] * da)
            J[:, 3:, j] = np.where(self._prismatic[:, None], 0.0, da)
        J[:, :3, 2] = lie.cross(self._b, axis)
        J[:, :3, 3] = lie.cross(self._c, axis)
        J[self._prismatic, :, 2:] = 0.0  # a prismatic joint has no shift parameters
        return J

    def joint_parameters(self, twists: ArrayLike) -> Array:
        """Exact inverse for twists that are pure revolute (same pitch) or prismatic joints (all joints at once)."""
        twists = np.asarray(twists, dtype=float)
        v, w = twists[:, :3], twists[:, 3:]
        prismatic = self._prismatic
        names = self.nominal.joint_names
        rotating = prismatic & (np.linalg.norm(w, axis=1) > 1e-12)
        if rotating.any():
            raise InputError(f"joint {names[int(np.argmax(rotating))]!r}: a prismatic twist cannot rotate")
        direction = np.where(prismatic[:, None], v, w)
        gain = np.linalg.norm(direction, axis=1)
        off = np.abs(gain - 1) > 1e-9
        if off.any():
            k = int(np.argmax(off))
            raise InputError(f"joint {names[k]!r}: twist gain {gain[k]:.12g} != 1 has no revolute-model parameters")
        u = direction / np.einsum("ki,ki->k", direction, self._axes)[:, None]  # scaled so that u . axis0 = 1
        tilts = np.stack([np.einsum("ki,ki->k", u, self._b), np.einsum("ki,ki->k", u, self._c)], axis=1)
        unit = direction / gain[:, None]
        pitch = np.einsum("ki,ki->k", unit, v)
        wrong = ~prismatic & (np.abs(pitch - self._pitch) > 1e-9)
        if wrong.any():
            k = int(np.argmax(wrong))
            raise InputError(f"joint {names[k]!r}: twist pitch {pitch[k]:.3g} m/rad differs")
        point = lie.cross(unit, v)  # nearest point of each line to the origin
        # The line's point in the plane through q0 perpendicular to the nominal axis.
        s = np.einsum("ki,ki->k", self._points - point, self._axes) / np.einsum("ki,ki->k", unit, self._axes)
        q = point + s[:, None] * unit - self._points
        shifts = np.stack([np.einsum("ki,ki->k", q, self._b), np.einsum("ki,ki->k", q, self._c)], axis=1)
        blocks = [tilts[k] if prismatic[k] else np.concatenate([tilts[k], shifts[k]]) for k in range(len(twists))]
        return np.concatenate(blocks) if blocks else np.zeros(0)


ERROR_MODELS: dict[str, type[ErrorModel]] = {"poe42": Poe42, "revolute": RevoluteErrors}


def make_error_model(name: str, nominal: PoeModel) -> ErrorModel:
    """The error model called ``name`` (``"poe42"`` or ``"revolute"``) of a nominal POE model."""
    if name not in ERROR_MODELS:
        raise InputError(f"unknown error model {name!r}; choose one of {', '.join(ERROR_MODELS)}")
    return ERROR_MODELS[name](nominal)


def joint_exponentials(twists: Array, Q: Array) -> Array:
    r"""Every joint's exponential :math:`\exp(\hat\xi_i\theta_i)` at every configuration, ``(N, n, 4, 4)``.

    Args:
        twists: ``(n, 6)`` joint twists (Pinocchio order).
        Q: ``(N, n)`` joint values.
    """
    N, n = Q.shape
    # All joints in one pass of the component-wise exponential (poe_forward_soa's kernel):
    # no Python loop over joints, equal to lie.exp6 within a few ulps.
    R, p = joint_exponentials_soa(twists, Q.T)  # components (n, N)
    E = np.empty((N, n, 4, 4))
    for a in range(3):
        for b in range(3):
            E[:, :, a, b] = R[a][b].T
        E[:, :, a, 3] = p[a].T
    E[:, :, 3, :3] = 0.0
    E[:, :, 3, 3] = 1.0
    return E


def chain_products(twists: Array, Q: Array) -> Array:
    r"""Prefix products of the joint exponentials for one parameter set.

    Returns:
        ``(N, n + 1, 4, 4)`` with ``prefix[:, i]`` :math:`= \prod_{k<i} \exp(\hat\xi_k\theta_k)`
        (``prefix[:, 0] = I``, ``prefix[:, n]`` the chain without the tool).
    """
    N, n = Q.shape
    prefix = np.empty((N, n + 1, 4, 4))
    prefix[:, 0] = np.eye(4)
    E = joint_exponentials(twists, Q)
    for i in range(n):  # the product itself is sequential
        np.matmul(prefix[:, i], E[:, i], out=prefix[:, i + 1])
    return prefix


def spatial_jacobian(error_model: ErrorModel, p: ArrayLike, Q: ArrayLike) -> tuple[Array, Array]:
    r"""Tool poses and the spatial identification Jacobian of every configuration (eq. 7).

    Args:
        error_model: the parameterisation.
        p: ``(B,)`` parameter vector at which to linearise.
        Q: ``(N, n)`` joint values.

    Returns:
        ``T`` ``(N, 4, 4)`` tool poses and ``J`` ``(N, 6, B)`` with
        :math:`(\delta g\, g^{-1})^\vee = J\, \delta p` (spatial twist, Pinocchio order).
    """
    T, J, _ = chain_jacobian(error_model, p, Q)
    return T, J


def chain_jacobian(error_model: ErrorModel, p: ArrayLike, Q: ArrayLike) -> tuple[Array, Array, Array]:
    r""":func:`spatial_jacobian` and the chain's joint columns, from one set of chain products.

    Returns:
        ``T`` ``(N, 4, 4)``, ``J`` ``(N, 6, B)`` (as :func:`spatial_jacobian`) and ``C``
        ``(N, 6, n)``: column i is the spatial twist of the tool per unit motion of joint i,
        :math:`\mathrm{Ad}(\prod_{k<i} e^{\hat\xi_k\theta_k})\,\xi_i` (what a compliance
        parameter moves, through the joints it deflects).
    """
    p = error_model._check(p)
    Q = np.asarray(Q, dtype=float)
    N, n = Q.shape
    twists = error_model.twists(p)
    prefix = chain_products(twists, Q)
    T = prefix[:, -1] @ error_model.tool(p)
    J = np.empty((N, 6, error_model.n_params))
    X = twists[None] * Q[:, :, None]  # (N, n, 6): xi_i theta_i
    A = lie.left_jacobian6(X)  # (N, n, 6, 6)
    A *= Q[:, :, None, None]  # eq. 6, in place
    Ad = lie.adjoint(prefix[:, :-1])  # (N, n, 6, 6)
    C = np.einsum("nkab,kb->nak", Ad, twists)
    AdA = Ad @ A
    D = error_model.twist_jacobian_stack(p)  # (n, 6, w) or None for identity blocks
    n_joint_params = error_model.blocks[-1].start
    if D is None:
        J[:, :, :n_joint_params] = AdA.transpose(0, 2, 1, 3).reshape(N, 6, 6 * n)
    else:
        blocks = (AdA @ D).transpose(0, 2, 1, 3).reshape(N, 6, -1)  # joint after joint, w columns each
        J[:, :, :n_joint_params] = blocks[:, :, error_model.stack_columns]
    J[:, :, error_model.blocks[-1]] = lie.adjoint(T) @ error_model.tool_jacobian(p)
    return T, J, C
