r"""Joint compliance under gravity: the elastic part of a real arm's error that geometry cannot hold.

A joint i of finite stiffness stands at its effective angle

.. math:: \theta_i^{eff} = \theta_i + c_i\,\tau_i(\theta), \qquad
          \tau(\theta) = -g(\theta) = -Y(\theta)\,\pi \ \ [N\,m],  \tag{C1}

with :math:`c_i` its compliance [rad/(N m)] (positive for a joint that sags), :math:`g` the
generalised gravity of Pinocchio (``pin.computeGeneralizedGravity``, the torque the joint must
supply to hold the arm, so :math:`\tau` is the torque gravity applies to the joint) and
:math:`Y(\theta)` the static joint-torque regressor (``pin.computeJointTorqueRegressor`` at zero
velocity and acceleration), linear in the inertial parameters :math:`\pi`. Only the mass and the
first moment of each body (:math:`m, m c_x, m c_y, m c_z`, 4 of its 10 parameters) enter the static
torque. Every deflection is therefore

.. math:: \Delta\theta_i(\theta) = -Y_i(\theta)\, w_i, \qquad w_i = c_i\,\pi,  \tag{C2}

one weight vector per compliant joint (:class:`GravityDeflection`). A payload of mass :math:`m_p`
with centre of mass :math:`c_p` in the tool frame adds :math:`(m_p, m_p\, c)` to the body carrying
the tool frame, :math:`c` being :math:`c_p` in that body's joint frame.

The calibration identifies (C2) through a *basis* (:class:`ComplianceBasis`): deflections
:math:`\Delta\theta(\theta) = B(\theta)\, p_c` linear in the block's parameters :math:`p_c` [rad],

``"torque"``
    one parameter per joint, :math:`B_{ik} = \tau_i / \tau_{i,rms}` for its selected joint i, with
    the URDF's inertias (plus the payload); :math:`c_i = p_k / \tau_{i,rms}` [rad/(N m)].
``"regressor"`` (model-free, for URDFs without inertias)
    per selected joint the directions of :math:`w_i` that the data can see: the right singular
    vectors of the joint's regressor rows over the identification configurations, each scaled so
    that its deflection has an RMS of 1 rad per unit parameter over those configurations.

Both scale the parameters so that each is the RMS deflection it causes [rad] over the
identification data: the search box and the unit-column observability scan treat them like the
other angles. The torques are computed on the *nominal* model at the joint readings, not on the
calibrated one: a geometric error of a few mm changes a torque by ~1e-3 of itself (the test
``test_torque_of_the_true_geometry_changes_nothing`` measures it), far below the noise.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import REVOLUTE, PoeModel

#: Compliance bases (:class:`ComplianceBasis`); ``"auto"`` picks ``"torque"`` when the chain's
#: links carry mass in the URDF (or a payload is given), ``"regressor"`` otherwise.
BASES = ("auto", "torque", "regressor")
#: A payload heavier than this [kg] or with its centre of mass farther than this from the tool
#: frame [m] is refused: no robot carries it, and the torques would overflow.
MAX_PAYLOAD_KG = 1e4
MAX_PAYLOAD_COM_M = 10.0

#: Torque basis: a joint's gravity torque "varies over the data" when its standard deviation
#: exceeds this share of the largest one (joint 1 of an upright arm carries none, ~1e-15 N m; a
#: wrist torque of 0.3 % of the shoulder's would need a compliance 300 times larger to matter, and
#: its parameter only fits noise: on simulated UR10 and TX60 campaigns it moved validation by up
#: to 2.6 %). The regressor basis, which knows no masses, takes every joint whose regressor varies
#: (share :data:`RANK_TOL`).
VARIATION_TOL = 1e-2

#: Singular values of a joint's regressor rows below this share of the largest of any joint are not seen.
RANK_TOL = 1e-6

#: Inertial parameters per body that enter static torques: m, m c_x, m c_y, m c_z.
N_GRAVITY_PARAMS = 4


@dataclass(frozen=True)
class ComplianceSettings:
    """What the compliance block of :func:`pincal.calibrate` models.

    Attributes:
        joints: names of the compliant joints; None: every revolute chain joint whose gravity
            torque varies over the identification data.
        basis: ``"auto"``, ``"torque"`` (URDF inertias and payload, one compliance per joint) or
            ``"regressor"`` (model-free, no inertias needed; see the module docstring).
        payload_kg: payload mass [kg] (torque basis; the regressor basis sees it without being told).
        payload_com_m: the payload's centre of mass in the tool frame [m].
    """

    joints: tuple[str, ...] | None = None
    basis: str = "auto"
    payload_kg: float = 0.0
    payload_com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.basis not in BASES:
            raise InputError(f"unknown compliance basis {self.basis!r}; choose one of {', '.join(BASES)}")
        mass = self.payload_kg
        if isinstance(mass, bool) or not (isinstance(mass, numbers.Real) and 0 <= mass <= MAX_PAYLOAD_KG):
            raise InputError(f"payload_kg {self.payload_kg!r}: expected a mass from 0 to {MAX_PAYLOAD_KG:g} kg")
        com = np.asarray(self.payload_com_m, dtype=object).ravel()
        real = [isinstance(c, numbers.Real) and not isinstance(c, bool) and abs(c) <= MAX_PAYLOAD_COM_M for c in com]
        if com.shape != (3,) or not all(real):  # NaN fails too
            raise InputError(f"payload_com_m {self.payload_com_m!r}: expected 3 numbers within {MAX_PAYLOAD_COM_M:g} m")
        if self.joints is not None:
            joints = (self.joints,) if isinstance(self.joints, str) else tuple(self.joints)
            if not joints or not all(isinstance(j, str) and j.strip() for j in joints):
                raise InputError(f"compliance joints {self.joints!r}: expected joint names (None: every joint)")
            object.__setattr__(self, "joints", joints)


# ---------------------------------------------------------------------- torques
def _chain_velocity_indices(poe: PoeModel) -> list[int]:
    return [poe.model.idx_vs[j] for j in poe.joint_ids]


def gravity_regressor(poe: PoeModel, Q: ArrayLike) -> Array:
    r"""Static torque regressor of the chain joints, ``(N, n, 4 * nb)``, :math:`g_i = Y_i\,\pi` [N m].

    ``nb = model.njoints - 1`` bodies (Pinocchio's joint order), per body the columns of
    :math:`m, m c_x, m c_y, m c_z` (first moment in the body's joint frame). Evaluated on the
    source model of ``poe`` at the joint values (unit gains: pass the nominal model).
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    model = poe.model
    data = model.createData()
    zero = np.zeros(model.nv)
    iv = _chain_velocity_indices(poe)
    cols = (np.arange(model.njoints - 1)[:, None] * 10 + np.arange(N_GRAVITY_PARAMS)).reshape(-1)
    out = np.empty((len(Q), poe.n_joints, len(cols)))
    for r, q in enumerate(poe.to_q(Q)):
        out[r] = pin.computeJointTorqueRegressor(model, data, q, zero, zero)[np.ix_(np.array(iv), cols)]
    return out


def gravity_parameters(poe: PoeModel, payload_kg: float = 0.0, payload_com_m: ArrayLike = (0.0, 0.0, 0.0)) -> Array:
    """``(nb, 4)`` mass and first moment of every body of the source model, the payload included [kg, kg m]."""
    model = poe.model
    params = np.array([model.inertias[j].toDynamicParameters()[:N_GRAVITY_PARAMS] for j in range(1, model.njoints)])
    params = params.reshape(model.njoints - 1, N_GRAVITY_PARAMS)
    if payload_kg:
        frame = model.frames[model.getFrameId(poe.tool_frame)]
        com = frame.placement.act(np.asarray(payload_com_m, dtype=float))  # in the carrying joint's frame
        params[frame.parentJoint - 1] += payload_kg * np.concatenate([[1.0], com])
    return params


def gravity_torques(
    poe: PoeModel, Q: ArrayLike, payload_kg: float = 0.0, payload_com_m: ArrayLike = (0.0, 0.0, 0.0)
) -> Array:
    r"""``(N, n)`` torque gravity applies to each chain joint, :math:`\tau = -g(\theta)` [N m] (eq. C1)."""
    Y = gravity_regressor(poe, Q)
    return -Y @ gravity_parameters(poe, payload_kg, payload_com_m).reshape(-1)


# ---------------------------------------------------------------------- the model
@dataclass(frozen=True, eq=False)
class GravityDeflection:
    r"""The identified deflection under gravity of a calibrated arm (eq. C2): what the URDF cannot hold.

    Attributes:
        gravity_model: the nominal chain (unit gains) whose Pinocchio model computes :math:`Y(\theta)`.
        weights: ``(n, nb, 4)`` :math:`w_i` per chain joint (zeros for a stiff joint) [rad/(N m)
            times kg and kg m]: :math:`\Delta\theta_i = -Y_i(\theta)\, w_i`.
        basis: the basis it was identified in (``"torque"`` or ``"regressor"``).
        compliance_rad_per_nm: per chain joint, :math:`c_i` of the torque basis (NaN where the
            basis has no such number, 0 for a stiff joint).
        payload_kg: the payload of the torque basis [kg].
        payload_com_m: its centre of mass in the tool frame [m].
    """

    gravity_model: PoeModel
    weights: Array
    basis: str
    compliance_rad_per_nm: Array
    payload_kg: float = 0.0
    payload_com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def compliant_joints(self) -> tuple[str, ...]:
        """Names of the joints with a non-zero weight vector."""
        names = self.gravity_model.joint_names
        return tuple(names[i] for i in range(len(names)) if np.any(self.weights[i] != 0))

    def deflection(self, Q: ArrayLike) -> Array:
        """``(N, n)`` joint deflections [rad] at joint readings ``(N, n)`` (eq. C2)."""
        Y = gravity_regressor(self.gravity_model, Q)
        return -np.einsum("nib,ib->ni", Y, self.weights.reshape(len(self.weights), -1))

    def effective_joints(self, Q: ArrayLike) -> Array:
        r""":math:`\theta + \Delta\theta(\theta)` for ``(N, n)`` or ``(n,)`` joint readings."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim == 1:
            return Q + self.deflection(Q[None])[0]
        return Q + self.deflection(Q)

    def to_dict(self) -> dict[str, Any]:
        """The sidecar's ``"compliance"`` entry (docs/reference/sidecar.md)."""
        model = self.gravity_model.model
        return {
            "about": (
                "Joint deflection under gravity, which a URDF cannot hold: joint i stands at q_i + dq_i with "
                "dq_i = -sum_b Y_ib(q) . weights_ib, Y the static joint-torque regressor of this URDF "
                "(pin.computeJointTorqueRegressor at zero velocity and acceleration) restricted to each body's "
                "mass and first moment (m, m*c_x, m*c_y, m*c_z in the body's joint frame); for the torque basis "
                "weights_i = compliance_i * (inertial parameters + payload)."
            ),
            "basis": self.basis,
            "bodies": [model.names[j] for j in range(1, model.njoints)],
            "payload_kg": self.payload_kg,
            "payload_com_m": list(self.payload_com_m),
            "units": {
                "compliance_rad_per_nm": "rad/(N m)",
                "weights": "rad/(N m) times (kg, kg m, kg m, kg m) per body",
            },
            "joints": [
                {
                    "name": name,
                    "compliance_rad_per_nm": None
                    if not np.isfinite(self.compliance_rad_per_nm[i])
                    else float(self.compliance_rad_per_nm[i]),
                    "weights": self.weights[i].tolist(),
                }
                for i, name in enumerate(self.gravity_model.joint_names)
                if name in self.compliant_joints
            ],
        }

    @classmethod
    def from_dict(cls, data: Any, gravity_model: PoeModel, where: str) -> GravityDeflection:
        """Parse a sidecar's ``"compliance"`` entry for the chain of ``gravity_model``.

        Raises:
            InputError: the entry does not fit the URDF (other bodies, joints or shapes).
        """
        model = gravity_model.model
        try:
            bodies = [model.names[j] for j in range(1, model.njoints)]
            if list(data["bodies"]) != bodies:
                raise InputError(f"{where}: compliance bodies {list(data['bodies'])} are not the URDF's {bodies}")
            n = gravity_model.n_joints
            weights = np.zeros((n, len(bodies), N_GRAVITY_PARAMS))
            compliance = np.zeros(n)
            for entry in data["joints"]:
                name = entry["name"]
                if name not in gravity_model.joint_names:
                    raise InputError(
                        f"{where}: compliance joint {name!r} is not on the chain {gravity_model.joint_names}"
                    )
                i = gravity_model.joint_names.index(name)
                w = np.asarray(entry["weights"], dtype=float)
                if w.shape != weights.shape[1:] or not np.all(np.isfinite(w)):
                    raise InputError(
                        f"{where}: compliance weights of {name!r}: expected {weights.shape[1:]} finite numbers"
                    )
                weights[i] = w
                c = entry["compliance_rad_per_nm"]
                compliance[i] = np.nan if c is None else float(c)
            com = tuple(float(x) for x in data["payload_com_m"])
            return cls(gravity_model, weights, str(data["basis"]), compliance, float(data["payload_kg"]), com)  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(f"{where}: not a pincal compliance entry ({type(exc).__name__}: {exc})") from exc


def torque_compliance(
    nominal: PoeModel,
    compliance_rad_per_nm: ArrayLike,
    payload_kg: float = 0.0,
    payload_com_m: ArrayLike = (0.0, 0.0, 0.0),
) -> GravityDeflection:
    r"""The deflection of joints of given compliances under the URDF's inertias and a payload (eq. C1).

    Args:
        nominal: the chain whose source model holds the inertias (unit gains).
        compliance_rad_per_nm: :math:`c_i` [rad/(N m)], one per chain joint or one for all.
        payload_kg: payload mass [kg].
        payload_com_m: its centre of mass in the tool frame [m].
    """
    c = np.broadcast_to(np.asarray(compliance_rad_per_nm, dtype=float), (nominal.n_joints,)).copy()
    params = gravity_parameters(nominal, payload_kg, payload_com_m)
    com = tuple(float(x) for x in np.asarray(payload_com_m, dtype=float))
    return GravityDeflection(nominal, c[:, None, None] * params[None], "torque", c, float(payload_kg), com)  # type: ignore[arg-type]


def with_compliance(poe: PoeModel, compliance: GravityDeflection | None) -> PoeModel:
    """The same model with a deflection under gravity (its :meth:`PoeModel.forward` then applies it)."""
    return dataclasses.replace(poe, compliance=compliance)


# ---------------------------------------------------------------------- the basis
def _has_mass(poe: PoeModel) -> bool:
    """Some body moved by the chain carries mass in the URDF."""
    model = poe.model
    moved = {j for j in range(1, model.njoints) if any(c in poe.joint_ids for c in model.supports[j])}
    return any(model.inertias[j].mass > 0 for j in moved)


class ComplianceBasis:
    r"""The compliance block's columns: :math:`\Delta\theta(\theta) = B(\theta)\,p_c` (module docstring).

    Args:
        nominal: the nominal chain (the torques are computed on it).
        settings: joints, basis and payload.
        Q: ``(N, n)`` identification joint readings: they decide the default joints, the scale of
            every parameter and (regressor basis) the directions the data can see.
    """

    def __init__(self, nominal: PoeModel, settings: ComplianceSettings, Q: ArrayLike) -> None:
        if not isinstance(settings, ComplianceSettings):  # e.g. calibrate(..., compliance=True)
            raise InputError(
                f"compliance {settings!r} ({type(settings).__name__}): expected 'auto', None (a rigid robot) or a "
                "ComplianceSettings (e.g. ComplianceSettings() for every joint whose torque varies)"
            )
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        self.nominal = nominal
        self.settings = settings
        basis = settings.basis
        if basis == "auto":
            basis = "torque" if (settings.payload_kg > 0 or _has_mass(nominal)) else "regressor"
        self.basis = basis
        Y = gravity_regressor(nominal, Q)  # (N, n, nb * 4)
        self._regressor = (Q.copy(), Y)  # the identification rows' columns need it again
        self._params = gravity_parameters(nominal, settings.payload_kg, settings.payload_com_m).reshape(-1)
        if basis == "torque":
            if not np.any(self._params):
                raise InputError(
                    "compliance basis 'torque' needs link masses: the URDF's chain links have no <inertial> "
                    "and no payload is given; use basis 'regressor' (model-free) or add the masses to the URDF"
                )
            spread = np.std(-Y @ self._params, axis=0)
        else:
            spread = np.array([np.linalg.norm(Y[:, i] - Y[:, i].mean(axis=0)) for i in range(nominal.n_joints)])
        joints = self._select(settings.joints, spread, VARIATION_TOL if basis == "torque" else RANK_TOL)
        # Singular values below RANK_TOL of the largest of any joint are not seen (a vertical joint 1: ~1e-16).
        largest = max(float(np.linalg.norm(Y[:, i], 2)) for i in range(nominal.n_joints))
        # directions: (n_c, n, nb * 4); parameter k moves joint owner[k] by -Y_owner w_k.
        directions, owners, labels = [], [], []
        for i in joints:
            name = nominal.joint_names[i]
            if basis == "torque":
                rms = float(np.sqrt(np.mean((Y[:, i] @ self._params) ** 2)))
                if not rms > RANK_TOL * float(np.sqrt(np.mean((Y @ self._params) ** 2, axis=0)).max()):
                    raise InputError(f"compliance joint {name!r}: its gravity torque is zero on every row of the data")
                directions.append(self._params / rms)
                labels.append(f"compliance.{name} [rad]")
                owners.append(i)
                continue
            _, s, Vt = np.linalg.svd(Y[:, i], full_matrices=False)
            rank = int(np.sum(s > RANK_TOL * largest))
            if rank == 0:
                raise InputError(f"compliance joint {name!r}: no gravity torque reaches it on any row of the data")
            for k in range(rank):
                # |Y_i v_k| = s_k over N rows: v_k sqrt(N) / s_k has RMS deflection 1 per unit parameter.
                directions.append(Vt[k] * np.sqrt(len(Q)) / s[k])
                labels.append(f"compliance.{name}.g{k + 1} [rad]")
                owners.append(i)
        self._directions = np.array(directions).reshape(len(directions), -1)
        self._owners = np.array(owners, dtype=int)
        #: ``"compliance.<joint>[.g<k>] [rad]"`` per parameter.
        self.param_names: tuple[str, ...] = tuple(labels)
        #: ``"rad"`` per parameter (each is the RMS deflection it causes over the identification rows).
        self.param_units: tuple[str, ...] = ("rad",) * len(labels)
        self.n_params = len(labels)
        #: indices of the compliant chain joints.
        self.joints: tuple[int, ...] = tuple(joints)

    def _select(self, names: Sequence[str] | None, spread: Array, tolerance: float) -> list[int]:
        poe = self.nominal
        if names is None:
            largest = float(spread.max()) if spread.size else 0.0
            chosen = [
                i
                for i in range(poe.n_joints)
                if poe.joint_kinds[i] == REVOLUTE and largest > 0 and spread[i] > tolerance * largest
            ]
            if not chosen:
                raise InputError("compliance: no revolute joint's gravity torque varies over the data")
            return chosen
        chosen = []
        for name in names:
            if name not in poe.joint_names:
                raise InputError(
                    f"compliance joint {name!r} is not on the chain; choose from {', '.join(poe.joint_names)}"
                )
            i = poe.joint_names.index(name)
            if poe.joint_kinds[i] != REVOLUTE:
                raise InputError(f"compliance joint {name!r} is prismatic; only revolute joints take a compliance")
            chosen.append(i)
        return sorted(set(chosen))

    def columns(self, Q: ArrayLike) -> Array:
        r"""``(N, n, n_c)`` :math:`B(\theta)`: deflection of every joint per unit parameter [rad/rad].

        The last result is kept: the problems of one calibration (error models, folds) ask for
        the same rows again, and each evaluation of the regressor is one Pinocchio call per row.
        """
        Q = np.asarray(Q, dtype=float)
        cached = getattr(self, "_last", None)
        if cached is not None and cached[0].shape == Q.shape and np.array_equal(cached[0], Q):
            return cached[1]
        known_Q, Y = self._regressor
        if known_Q.shape != Q.shape or not np.array_equal(known_Q, Q):
            Y = gravity_regressor(self.nominal, Q)
        B = np.zeros(Y.shape[:2] + (self.n_params,))
        for k, (i, w) in enumerate(zip(self._owners, self._directions, strict=True)):
            B[:, i, k] = -Y[:, i] @ w
        B.setflags(write=False)
        self._last = (Q.copy(), B)
        return B

    def model(self, p: ArrayLike) -> GravityDeflection:
        """The deflection model of the block's parameters ``(n_c,)``."""
        p = np.asarray(p, dtype=float).reshape(self.n_params)
        n, nb = self.nominal.n_joints, len(self._params) // N_GRAVITY_PARAMS
        weights = np.zeros((n, nb * N_GRAVITY_PARAMS))
        np.add.at(weights, self._owners, p[:, None] * self._directions)
        compliance = np.zeros(n)
        if self.basis == "torque":
            # w_i = c_i pi: the direction is pi / tau_rms, so c_i = p_k / tau_rms.
            scale = self._directions[:, np.flatnonzero(self._params)[0]] / self._params[np.flatnonzero(self._params)[0]]
            compliance[self._owners] = p * scale
        else:
            compliance[list(self.joints)] = np.nan
        s = self.settings
        return GravityDeflection(
            self.nominal,
            weights.reshape(n, nb, N_GRAVITY_PARAMS),
            self.basis,
            compliance,
            s.payload_kg,
            s.payload_com_m,
        )
