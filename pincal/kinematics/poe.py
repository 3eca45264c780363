r"""Product-of-exponentials (POE) kinematics of a serial chain taken from any Pinocchio model.

The forward kinematics of the paper's eq. 1:

.. math:: g(\theta) = \exp(\hat\xi_1\theta_1)\cdots\exp(\hat\xi_n\theta_n)\, g_{SH},

with the joint twists :math:`\xi_i = (v_i, \omega_i)` (Pinocchio order, SI) expressed in the
base frame {S} at the zero configuration, and :math:`g_{SH}` the tool frame {H} in {S} there.
From a Pinocchio model, joint i's frame at the zero configuration is
:math:`{}^SM_i = {}^oM_S^{-1}\,{}^oM_i(q_0)` and its twist is :math:`\xi_i = {}^SM_i \cdot S_i`
with :math:`S_i` the joint's motion subspace (method.md section 4).

A twist with :math:`|\omega| = 1` and :math:`v\cdot\omega = 0` is a revolute joint; with
:math:`\omega = 0`, :math:`|v| = 1` a prismatic one. Calibrated twists (the paper's 42-parameter
model) may carry a *gain* (:math:`|\omega| \ne 1`, it scales the joint value) and a *pitch*
(:math:`v\cdot\omega \ne 0`, a screw): :meth:`PoeModel.to_pinocchio` represents a pitch by a
helical joint and a gain through :meth:`PoeModel.to_q`, which multiplies the joint value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import ChainError, FrameNotFound, JointNotFound, ShapeError, UnsupportedJoint
from pincal.kinematics import lie
from pincal.kinematics.lie import Array
from pincal.kinematics.products import (
    poe_forward,
    screw_of,
)


class JointDeflection(Protocol):
    """What a chain needs of a joint deflection model (:class:`~pincal.kinematics.compliance.GravityDeflection`).

    A protocol, so that the chain does not import the compliance module built on it.
    """

    @property
    def compliant_joints(self) -> tuple[str, ...]:
        """Names of the joints that deflect."""
        ...

    def effective_joints(self, Q: ArrayLike) -> Array:
        """The joint readings plus their deflections, ``(N, n)`` or ``(n,)``."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (the sidecar's ``"compliance"`` entry)."""
        ...


#: Joint kinds a chain may hold.
REVOLUTE, PRISMATIC = "revolute", "prismatic"

#: A twist whose pitch |v.w|/|w|^2 is below this [m/rad] keeps its joint's own revolute type.
_PITCH_TOL = 1e-14


def _min_rotation(a: Array, b: Array) -> Array:
    """Smallest rotation taking unit vector ``a`` onto unit vector ``b``."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-300:
        if c > 0:
            return np.eye(3)
        # Opposite vectors: half turn about any axis perpendicular to a.
        perp = np.cross(a, np.eye(3)[np.argmin(np.abs(a))])
        return lie.exp3(np.pi * perp / np.linalg.norm(perp))
    return lie.exp3(axis / s * np.arctan2(s, c))


def _resolve_frame(model: pin.Model, name: str, role: str) -> int:
    if not model.existFrame(name):
        from pincal.kinematics.robots import frames_tool_first  # the likely tool frames lead the list

        raise FrameNotFound(name, frames_tool_first(model), role=role)
    kinds = [str(frame.type).rsplit(".", 1)[-1] for frame in model.frames if frame.name == name]
    if len(kinds) > 1:  # e.g. a fixed joint and its link of one name: Pinocchio refuses to choose
        raise ChainError(f"{role} {name!r} names {len(kinds)} frames ({', '.join(kinds)}); rename one in the URDF")
    return model.getFrameId(name)


@dataclass(frozen=True, eq=False)
class PoeModel:
    """POE model of the chain between a base frame and a tool frame of a Pinocchio model.

    Build it with :meth:`from_pinocchio`; derive calibrated variants with :meth:`replace_kinematics`.

    Attributes:
        twists: ``(n, 6)`` base-frame joint twists at the zero configuration, ``(v, w)``, SI.
        tool: :math:`g_{SH}`, the tool frame in the base frame at the zero configuration.
        joint_names: names of the chain's joints, base to tool.
        joint_kinds: ``"revolute"`` or ``"prismatic"`` per joint (of the source model).
        lower: ``(n,)`` lower joint limits [rad or m]; ``-pi`` for continuous joints.
        upper: ``(n,)`` upper joint limits [rad or m]; ``+pi`` for continuous joints.
        model: the source ``pin.Model``.
        base_frame: name of the base frame {S}.
        tool_frame: name of the tool frame {H}.
        joint_ids: Pinocchio joint indices of the chain.
        local_axes: ``(n, 6)`` motion subspace of each joint in its own frame.
        joint_frames: ``(n, 4, 4)`` each joint's frame in {S} at the zero configuration
            (of the source model: the reference a calibrated joint frame stays close to).
        locked_q: full Pinocchio configuration used for the joints off the chain.
        compliance: the joints' deflection under gravity
            (:class:`~pincal.kinematics.compliance.GravityDeflection`), or None for a rigid arm: with it,
            :meth:`forward` and :meth:`pose` place the arm at
            the effective angles of the joint readings (eq. C1 there).
    """

    twists: Array
    tool: pin.SE3
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    lower: Array
    upper: Array
    model: pin.Model
    base_frame: str
    tool_frame: str
    joint_ids: tuple[int, ...]
    local_axes: Array
    joint_frames: Array
    locked_q: Array
    compliance: JointDeflection | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_pinocchio(
        cls,
        model: pin.Model,
        tool_frame: str,
        base_frame: str | None = None,
        locked: ArrayLike | Mapping[str, float] | None = None,
    ) -> PoeModel:
        """POE model of the chain from ``base_frame`` to ``tool_frame``.

        Args:
            model: any Pinocchio model; the chain is the path of joints from the base
                frame's parent joint to the tool frame's parent joint.
            tool_frame: name of the tool frame {H}.
            base_frame: name of the base frame {S}; ``None`` means the model's root frame.
            locked: configuration of the joints off the chain (e.g. a gripper's fingers):
                a full ``model.nq`` vector, a ``{joint name: value}`` mapping (values in rad
                or m; unnamed joints stay neutral), or ``None`` for the neutral configuration.

        Raises:
            FrameNotFound: a frame name is not in the model (the message lists them).
            JointNotFound: ``locked`` names a joint the model does not have.
            ChainError: the base frame is not on the tool frame's path to the root, no joint
                lies between them, or ``locked`` names a chain joint.
            UnsupportedJoint: a chain joint has more than one degree of freedom.
        """
        tool_id = _resolve_frame(model, tool_frame, "tool frame")
        base_id = 0 if base_frame is None else _resolve_frame(model, base_frame, "base frame")
        base_joint = model.frames[base_id].parentJoint
        tool_joint = model.frames[tool_id].parentJoint
        support = list(model.supports[tool_joint])
        if base_joint not in support:
            raise ChainError(
                f"base frame {model.frames[base_id].name!r} is not on the path from the tool frame "
                f"{tool_frame!r} to the root; pick a base frame attached to one of "
                f"{[model.names[j] for j in support]}"
            )
        chain = support[support.index(base_joint) + 1 :]
        if not chain:
            raise ChainError(
                f"there is no joint between base frame {model.frames[base_id].name!r} and tool frame {tool_frame!r}"
            )
        q_locked = _locked_configuration(model, locked, chain)

        data = model.createData()
        pin.framesForwardKinematics(model, data, q_locked)
        oMb = data.oMf[base_id]
        bMo = oMb.inverse()

        twists, axes, frames, kinds, lower, upper = [], [], [], [], [], []
        for j in chain:
            joint = model.joints[j]
            name = model.names[j]
            if joint.nv != 1 or joint.shortname().startswith("JointModelMimic"):
                raise UnsupportedJoint(name, joint.shortname(), "only 1-DoF joints (revolute, prismatic) form a chain")
            S = np.array(data.joints[j].S).reshape(6)
            if not np.linalg.norm(S) > 1e-9:
                raise UnsupportedJoint(name, joint.shortname(), "its axis is zero (a URDF axis of 0 0 0)")
            if np.linalg.norm(S[3:]) > 0.5:
                kinds.append(REVOLUTE)
            else:
                kinds.append(PRISMATIC)
            bMi = bMo * data.oMi[j]
            frames.append(bMi.homogeneous)
            axes.append(S)
            twists.append(bMi.toActionMatrix() @ S)
            iq = model.idx_qs[j]
            if joint.nq == 2:  # continuous (unbounded) revolute: q = (cos, sin)
                lower.append(-np.pi)
                upper.append(np.pi)
            else:
                lower.append(float(model.lowerPositionLimit[iq]))
                upper.append(float(model.upperPositionLimit[iq]))

        return cls(
            twists=np.array(twists, dtype=float).reshape(len(chain), 6),
            tool=bMo * data.oMf[tool_id],
            joint_names=tuple(model.names[j] for j in chain),
            joint_kinds=tuple(kinds),
            lower=np.array(lower, dtype=float),
            upper=np.array(upper, dtype=float),
            model=model,
            base_frame=model.frames[base_id].name,
            tool_frame=tool_frame,
            joint_ids=tuple(chain),
            local_axes=np.array(axes, dtype=float).reshape(len(chain), 6),
            joint_frames=np.array(frames, dtype=float).reshape(len(chain), 4, 4),
            locked_q=np.array(q_locked, dtype=float),
        )

    def replace_kinematics(self, twists: ArrayLike, tool: pin.SE3 | ArrayLike) -> PoeModel:
        """The same chain with other twists and tool transform (a calibrated model)."""
        twists = np.array(twists, dtype=float)
        if twists.shape != self.twists.shape:
            raise ShapeError("twists", str(self.twists.shape), twists.shape)
        if not isinstance(tool, pin.SE3):
            tool = pin.SE3(np.asarray(tool, dtype=float))
        return dataclasses.replace(self, twists=twists, tool=tool)

    # ------------------------------------------------------------------ properties
    @property
    def n_joints(self) -> int:
        """Number of joints on the chain."""
        return len(self.joint_names)

    @property
    def tool_matrix(self) -> Array:
        """:math:`g_{SH}` as a 4x4 array."""
        return np.array(self.tool.homogeneous)

    @property
    def gains(self) -> Array:
        r"""``(n,)`` joint gains: :math:`|\omega_i|` (or :math:`|v_i|` for a pure translation); 1 nominally."""
        w = np.linalg.norm(self.twists[:, 3:], axis=1)
        return np.where(w > 0, w, np.linalg.norm(self.twists[:, :3], axis=1))

    # ------------------------------------------------------------------ kinematics
    def forward(self, Q: ArrayLike) -> Array:
        """Tool poses in the base frame (eq. 1), vectorised over configurations.

        With a :attr:`compliance`, at the effective angles of the readings (eq. C1 of
        :mod:`pincal.kinematics.compliance`).

        Args:
            Q: ``(N, n)`` joint values [rad or m], or one ``(n,)`` configuration.

        Returns:
            ``(N, 4, 4)`` transforms (``(4, 4)`` for a single configuration).
        """
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q2 = self.effective_joints(Q[None] if single else Q)
        T = poe_forward(self.twists, self.tool_matrix, Q2)
        return T[0] if single else T

    def effective_joints(self, Q: ArrayLike) -> Array:
        r"""Where the joints stand at readings ``Q``: :math:`\theta + \Delta\theta(\theta)` (``Q`` when rigid)."""
        Q = np.asarray(Q, dtype=float)
        return Q if self.compliance is None else self.compliance.effective_joints(Q)

    def pose(self, theta: ArrayLike) -> pin.SE3:
        """Tool pose of one configuration as a ``pin.SE3``."""
        return pin.SE3(self.forward(np.asarray(theta, dtype=float).reshape(self.n_joints)))

    def random_configurations(self, n_samples: int, rng: np.random.Generator | int | None = None) -> Array:
        """``(n_samples, n)`` joint values drawn uniformly inside the joint limits.

        Unbounded joints are drawn in [-pi, pi]; prismatic joints need finite limits.
        """
        rng = np.random.default_rng(rng)
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        for name, kind, a, b in zip(self.joint_names, self.joint_kinds, self.lower, self.upper, strict=True):
            if kind == PRISMATIC and not (np.isfinite(a) and np.isfinite(b)):
                raise ChainError(f"prismatic joint {name!r} has no finite limits to sample between")
        return rng.uniform(lo, hi, size=(n_samples, self.n_joints))

    # ------------------------------------------------------------------ Pinocchio bridge
    def to_q(self, Q: ArrayLike) -> Array:
        """Pinocchio configurations for chain joint values, for :meth:`to_pinocchio`'s model.

        Joints off the chain take :attr:`locked_q`; continuous joints become
        ``(cos, sin)``; joint values are multiplied by the twist's gain (1 nominally, so
        the result also drives the source model).

        Args:
            Q: ``(N, n)`` or ``(n,)`` joint values [rad or m].

        Returns:
            ``(N, nq)`` or ``(nq,)`` configurations.
        """
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q2 = np.atleast_2d(Q)
        if Q2.shape[1] != self.n_joints:
            raise ShapeError("joint values", f"(N, {self.n_joints})", Q.shape)
        out = np.tile(self.locked_q, (len(Q2), 1))
        angles = Q2 * self.gains
        for k, j in enumerate(self.joint_ids):
            iq = self.model.idx_qs[j]
            if self.model.joints[j].nq == 2:
                out[:, iq], out[:, iq + 1] = np.cos(angles[:, k]), np.sin(angles[:, k])
            else:
                out[:, iq] = angles[:, k]
        return out[0] if single else out

    def from_q(self, q: ArrayLike) -> Array:
        """Chain joint values of Pinocchio configurations (inverse of :meth:`to_q`)."""
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q2 = np.atleast_2d(q)
        if q2.shape[1] != self.model.nq:
            raise ShapeError("configurations", f"(N, {self.model.nq})", q.shape)
        out = np.empty((len(q2), self.n_joints))
        for k, j in enumerate(self.joint_ids):
            iq = self.model.idx_qs[j]
            if self.model.joints[j].nq == 2:
                out[:, k] = np.arctan2(q2[:, iq + 1], q2[:, iq])
            else:
                out[:, k] = q2[:, iq]
        out /= self.gains
        return out[0] if single else out

    def calibrated_joint_frames(self) -> Array:
        """``(n, 4, 4)`` joint frames in {S} that carry :attr:`twists`, each nearest its source frame.

        For joint i with source frame :math:`M_i^0` and local axis a: the rotation is the
        smallest one taking :math:`R_i^0 a` onto the twist's direction, applied to
        :math:`R_i^0`; the origin is the source origin projected onto the screw axis
        (kept for a prismatic joint, whose axis has no location). For nominal twists this
        returns the source frames.
        """
        frames = np.empty((self.n_joints, 4, 4))
        for k in range(self.n_joints):
            gain, direction, point, pitch = screw_of(self.twists[k])
            M0 = self.joint_frames[k]
            a = self.local_axes[k, 3:] if self.joint_kinds[k] == REVOLUTE else self.local_axes[k, :3]
            a = a / np.linalg.norm(a)
            R0 = M0[:3, :3]
            R = _min_rotation(R0 @ a, direction) @ R0
            p0 = M0[:3, 3]
            p = p0 if np.isinf(pitch) else point + direction * (direction @ (p0 - point))
            frames[k] = np.eye(4)
            frames[k, :3, :3], frames[k, :3, 3] = R, p
        return frames

    def to_pinocchio(self) -> pin.Model:
        """A copy of the source model whose chain and tool frame realise these twists exactly.

        Each chain joint's placement is rebuilt from :meth:`calibrated_joint_frames`; the
        tool frame's placement becomes :math:`M_n^{-1} g_{SH}`. Joints keep their type
        while their twist is a pure revolute/prismatic one; a twist with pitch becomes a
        ``JointModelHelicalUnaligned``. Gains are applied by :meth:`to_q`: evaluate the
        returned model at ``to_q(theta)``. Other frames, bodies and joints keep their
        placements relative to their parent joint.

        Raises:
            UnsupportedJoint: a continuous joint's twist acquired a pitch (no such
                Pinocchio joint with two configuration coordinates).
        """
        model = pin.Model(self.model)
        frames = self.calibrated_joint_frames()
        base = self.model.frames[self.model.getFrameId(self.base_frame)]
        parent = base.placement  # base frame in its parent joint = chain[0]'s parent joint
        for k, j in enumerate(self.joint_ids):
            M = pin.SE3(frames[k])
            model.jointPlacements[j] = parent * M
            parent = M.inverse()
            gain, direction, _, pitch = screw_of(self.twists[k])
            if self.joint_kinds[k] == REVOLUTE and abs(pitch) < _PITCH_TOL:
                continue
            if self.joint_kinds[k] == PRISMATIC and np.isinf(pitch):
                continue
            if model.joints[j].nq != 1:
                raise UnsupportedJoint(
                    self.joint_names[k], model.joints[j].shortname(), "a continuous joint cannot take a screw pitch"
                )
            axis = self.local_axes[k, 3:] if self.joint_kinds[k] == REVOLUTE else self.local_axes[k, :3]
            helical = pin.JointModelHelicalUnaligned(axis / np.linalg.norm(axis), pitch)
            helical.setIndexes(j, model.idx_qs[j], model.idx_vs[j])
            model.joints[j] = helical
        tool_id = model.getFrameId(self.tool_frame)
        model.frames[tool_id].placement = parent * self.tool
        return model


def _locked_configuration(
    model: pin.Model, locked: ArrayLike | Mapping[str, float] | None, chain: Sequence[int]
) -> Array:
    q = pin.neutral(model)
    if locked is None:
        return q
    if isinstance(locked, Mapping):
        for name, value in locked.items():
            if not model.existJointName(name):
                raise JointNotFound(name, list(model.names)[1:])
            j = model.getJointId(name)
            if j in chain:
                raise ChainError(f"joint {name!r} is on the chain and cannot be locked")
            joint, iq = model.joints[j], model.idx_qs[j]
            if joint.nq == 1:
                q[iq] = float(value)
            elif joint.nq == 2 and joint.nv == 1:
                q[iq], q[iq + 1] = np.cos(value), np.sin(value)
            else:
                raise UnsupportedJoint(name, joint.shortname(), "lock multi-DoF joints with a full configuration")
        return q
    locked = np.asarray(locked, dtype=float)
    if locked.shape != (model.nq,):
        raise ShapeError("locked configuration", f"({model.nq},)", locked.shape)
    return locked.copy()
