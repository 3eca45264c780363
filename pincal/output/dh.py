r"""Denavit-Hartenberg tables of a calibrated chain: standard (DH) and modified (Craig's, with Hayati's beta).

Derived from the calibrated joint axes (the lines of the nearest URDF model's twists, positive
rotation about :math:`\hat\omega_i`), never from the nominal table:

- **standard** (Denavit & Hartenberg 1955; Spong et al., *Robot Modeling and Control*, sec. 3.2):
  frame i-1 has :math:`z_{i-1}` on axis i, :math:`x_i` on the common normal from axis i to
  axis i+1, and

  .. math:: A_i = R_z(\theta_i)\,T_z(d_i)\,T_x(a_i)\,R_x(\alpha_i),\qquad \theta_i = q_i + \theta^0_i;

- **modified** (Craig, *Introduction to Robotics*, sec. 3.4) with Hayati's :math:`\beta`
  (Hayati & Mirmirani 1985) for nearly parallel consecutive axes: frame i has :math:`z_i` on
  axis i, and

  .. math:: {}^{i-1}T_i = R_x(\alpha_{i-1})\,T_x(a_{i-1})\,R_y(\beta_{i-1})\,R_z(\theta_i)\,T_z(d_i),

  :math:`\beta = 0` except where axes i and i+1 are within :data:`HAYATI_ANGLE_RAD` of parallel:
  there :math:`x_i` points from frame i's origin to where axis i+1 crosses the plane normal to
  axis i, and :math:`\alpha, \beta` turn :math:`z_i` onto axis i+1 (their common normal, far
  away or undefined, is not used).

The tool pose is :math:`T(q) = B\,A_1(q_1)\cdots A_n(q_n)\,T_{tool}` with the base :math:`B`
(base frame {S} to table frame 0) and tool transforms in the file. Parallel axes (standard
table): the common normal through the previous origin (:math:`d_i = 0`); intersecting axes:
:math:`x_i = z_{i-1}\times z_i`; the last frame turns with the last joint (:math:`a_n = \alpha_n =
d_n = \theta^0_n = 0`). Standard tables of nearly parallel axes are exact but put frames far away
(huge :math:`d`): :attr:`DhTable.warnings` says so. Joint gains, pitches and compliance do not fit
a DH table; they are dropped and the residual against the calibrated model says what that costs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from pincal.exceptions import InputError
from pincal.identification.metrics import ErrorStats, error_stats
from pincal.kinematics import lie
from pincal.kinematics.compliance import with_compliance
from pincal.kinematics.lie import Array
from pincal.kinematics.nearest_urdf import nearest_urdf_model
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.output.models import models_of

#: The conventions: ``"dh"`` standard, ``"mdh"`` modified (Craig) with Hayati's beta.
CONVENTIONS = ("dh", "mdh")
#: Consecutive axes closer than this to parallel get Hayati's beta in the modified table [rad] (5 deg).
HAYATI_ANGLE_RAD = math.radians(5.0)
#: Axes whose directions' cross product is below this are parallel; points closer than this [m] coincide.
_PARALLEL, _COINCIDENT = 1e-12, 1e-12
#: A standard-table length beyond this many times the arm's size is flagged as ill-conditioned.
_FAR = 10.0

FORMULAS = {
    "dh": "A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i + theta_offset_i; T(q) = base A_1 ... A_n tool",
    "mdh": "T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Ry(beta_{i-1}) Rz(theta_i) Tz(d_i), theta_i = q_i + theta_offset_i; "
    "T(q) = base T_1 ... T_n tool (row i holds alpha_{i-1}, a_{i-1}, beta_{i-1}, theta_offset_i, d_i)",
}


@dataclass(frozen=True)
class DhRow:
    """One joint's row [m, rad]; in a modified table ``a``, ``alpha``, ``beta`` are those of the frame before.

    Values below 1e-15 (rounding left by the construction) are stored as 0.
    """

    joint: str
    a: float
    alpha: float
    d: float
    theta_offset: float
    beta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("a", "alpha", "d", "theta_offset", "beta"):
            value = float(getattr(self, name))
            object.__setattr__(self, name, 0.0 if abs(value) < 1e-15 else value)


@dataclass(frozen=True, eq=False)
class DhTable:
    """A DH table of a chain, its base and tool transforms, and how well it reproduces the calibrated model.

    Attributes:
        convention: ``"dh"`` or ``"mdh"``.
        rows: one :class:`DhRow` per joint, base to tool.
        base: frame 0 of the table in the base frame {S}.
        tool: the tool frame {H} in the table's last frame.
        residual: tool pose deviation of the table from the calibrated model on random
            configurations inside the limits (gains, pitches, compliance included), or None for
            a table read from a file.
        numeric: the same against the nearest URDF model (what the table holds: ~1e-12), or None.
        warnings: ill-conditioned rows (standard table, nearly parallel axes).
        dropped: what the table cannot hold, with its size (gains, pitches, compliance).
    """

    convention: str
    rows: tuple[DhRow, ...]
    base: pin.SE3
    tool: pin.SE3
    residual: ErrorStats | None = None
    numeric: ErrorStats | None = None
    warnings: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()

    def forward(self, Q: Array) -> Array:
        """``(N, 4, 4)`` tool poses in {S} of joint values ``(N, n)`` [rad], rebuilt from the table."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        T = np.broadcast_to(self.base.homogeneous, (len(Q), 4, 4)).copy()
        for k, row in enumerate(self.rows):
            theta = Q[:, k] + row.theta_offset
            if self.convention == "dh":
                T = T @ _rot("z", theta) @ _move(2, row.d) @ _move(0, row.a) @ _rot("x", row.alpha)
            else:
                fixed = _rot("x", row.alpha) @ _move(0, row.a) @ _rot("y", row.beta)
                T = T @ fixed @ _rot("z", theta) @ _move(2, row.d)
        return T @ self.tool.homogeneous

    def summary(self) -> str:
        """A few labelled lines for the terminal."""
        name = "standard DH" if self.convention == "dh" else "modified DH (Craig, Hayati's beta)"
        lines = [f"{name} table of {len(self.rows)} joints: {FORMULAS[self.convention]}"]
        if self.residual is not None:
            r = self.residual
            lines.append(
                f"the table vs the calibrated model, {r.n} random configurations inside the joint limits: mean "
                f"{r.acpe_mm:.4f} mm, {r.acae_deg or 0.0:.5f} deg; max {r.max_mm:.4f} mm, {r.max_deg or 0.0:.5f} deg"
            )
        if self.numeric is not None:
            lines.append(f"  of which the table's own arithmetic: max {self.numeric.max_mm * 1e-3:.2e} m")
        lines += [f"  it cannot hold {text}" for text in self.dropped]
        lines += [f"warning: {text}" for text in self.warnings]
        return "\n".join(lines)


def dh_table(result: Any, convention: str = "dh", n_samples: int = 1000, seed: int = 0) -> DhTable:
    """The DH table (``"dh"``) or modified table with Hayati's beta (``"mdh"``) of a calibrated chain.

    Args:
        result: an ``IdentificationResult``, a ``LoadedCalibration`` or a calibrated ``PoeModel``.
        convention: ``"dh"`` or ``"mdh"``.
        n_samples: random configurations for the residual.
        seed: their seed.

    Raises:
        InputError: a prismatic joint on the chain (not supported), or an unknown convention.
    """
    if convention not in CONVENTIONS:
        raise InputError(f"DH convention {convention!r}: expected one of {', '.join(CONVENTIONS)}")
    calibrated, _, _ = models_of(result)
    prismatic = [n for n, kind in zip(calibrated.joint_names, calibrated.joint_kinds, strict=True) if kind == PRISMATIC]
    if prismatic:
        raise InputError(
            f"a DH table of this chain: joint {prismatic[0]!r} is prismatic, and pincal writes DH tables of revolute "
            "chains only (export the URDF instead)"
        )
    urdf_poe, residues = nearest_urdf_model(calibrated)
    rigid = with_compliance(urdf_poe, None)
    points, directions = _axis_lines(rigid.twists)
    frames, rows, warnings = (_standard if convention == "dh" else _modified)(points, directions, calibrated)
    table = DhTable(convention, tuple(rows), pin.SE3(frames[0]), pin.SE3(np.linalg.inv(frames[-1]) @ rigid.tool_matrix))
    residual = _deviation(calibrated, table, n_samples, seed)
    return DhTable(
        convention,
        table.rows,
        table.base,
        table.tool,
        residual=residual,
        numeric=_deviation(rigid, table, n_samples, seed),
        warnings=tuple(warnings),
        dropped=tuple(_dropped(calibrated, residues)),
    )


def _deviation(model: PoeModel, table: DhTable, n_samples: int, seed: int) -> ErrorStats:
    """Tool pose deviation of the table from ``model`` on random configurations inside its limits."""
    Q = model.random_configurations(n_samples, rng=seed)
    Ta, Tb = model.forward(Q), table.forward(Q)
    dphi = lie.log3(Ta[:, :3, :3] @ np.swapaxes(Tb[:, :3, :3], -1, -2))
    return error_stats(Ta[:, :3, 3] - Tb[:, :3, 3], dphi)


def _dropped(calibrated: PoeModel, residues: Any) -> list[str]:
    gains = max(abs(r.gain - 1) for r in residues)
    pitches = max(abs(r.pitch_m_per_rad) for r in residues)
    out = []
    if max(gains, pitches) > 1e-12:
        out.append(f"joint gains (up to {gains:.2e} from 1) and pitches (up to {pitches * 1e3:.3g} mm/rad)")
    if calibrated.compliance is not None:
        out.append(f"the compliance of {', '.join(calibrated.compliance.compliant_joints)} (deflection under gravity)")
    return out


# ---------------------------------------------------------------------- geometry
def _axis_lines(twists: Array) -> tuple[Array, Array]:
    r"""Each revolute twist's axis line: the point :math:`\omega\times v/|\omega|^2` and :math:`\hat\omega`."""
    w, v = twists[:, 3:], twists[:, :3]
    norm2 = np.sum(w * w, axis=1, keepdims=True)
    return np.cross(w, v) / norm2, w / np.sqrt(norm2)


def _common_normal(p1: Array, u1: Array, p2: Array, u2: Array) -> tuple[Array, Array] | None:
    r"""Feet of the common normal of two lines (on line 1, on line 2), or None for parallel lines.

    :math:`t_1 = ((p_2-p_1)\times u_2)\cdot n / |n|^2`, :math:`n = u_1\times u_2`: cross
    products keep the precision for nearly parallel lines, where :math:`1-(u_1\cdot u_2)^2` does not.
    """
    n = np.cross(u1, u2)
    nn = float(n @ n)
    if math.sqrt(nn) < _PARALLEL:
        return None
    t1 = float(np.cross(p2 - p1, u2) @ n) / nn
    t2 = float(np.cross(p2 - p1, u1) @ n) / nn
    return p1 + t1 * u1, p2 + t2 * u2


def _perpendicular(v: Array, u: Array) -> Array:
    return v - (v @ u) * u


def _fallback_x(u: Array) -> Array:
    """A unit vector perpendicular to ``u``: {S}'s x axis made so, or its y axis if x is along ``u``."""
    for e in np.eye(3)[:2]:
        x = _perpendicular(e, u)
        if np.linalg.norm(x) > 1e-6:
            return x / np.linalg.norm(x)
    raise AssertionError("unreachable: x and y cannot both be along u")  # pragma: no cover


def _frame(origin: Array, x: Array, z: Array) -> Array:
    F = np.eye(4)
    x = x / np.linalg.norm(x)
    F[:3, 0], F[:3, 1], F[:3, 2], F[:3, 3] = x, np.cross(z, x), z, origin
    return F


def _standard(points: Array, dirs: Array, poe: PoeModel) -> tuple[list[Array], list[DhRow], list[str]]:
    """Frames 0..n of the standard table (each in {S}), its rows and the ill-conditioned ones."""
    n = len(dirs)
    frames: list[Array] = []
    origin = points[0] + dirs[0] * (dirs[0] @ (-points[0]))  # {S}'s origin projected onto axis 1
    x_prev = _fallback_x(dirs[0])
    for i in range(n - 1):  # frame i+1: z on axis i+2, x on the normal from axis i+1
        feet = _common_normal(points[i], dirs[i], points[i + 1], dirs[i + 1])
        if feet is None:  # parallel: the normal through the previous origin
            foot = origin
            across = _perpendicular(points[i + 1] - origin, dirs[i + 1])
            x = across / np.linalg.norm(across) if np.linalg.norm(across) > _COINCIDENT else x_prev
            nxt = origin + across
        else:
            foot, nxt = feet
            gap = nxt - foot
            x = gap / np.linalg.norm(gap) if np.linalg.norm(gap) > _COINCIDENT else np.cross(dirs[i], dirs[i + 1])
        if i == 0:
            frames.append(_frame(foot, x, dirs[0]))  # frame 0: d_1 = 0, theta_1 offset = 0
        frames.append(_frame(nxt, x, dirs[i + 1]))
        origin, x_prev = nxt, x
    if n == 1:
        frames.append(_frame(origin, x_prev, dirs[0]))
    frames.append(frames[-1].copy())  # frame n turns with joint n: a_n = alpha_n = d_n = 0
    rows = []
    for k in range(n):
        A = np.linalg.inv(frames[k]) @ frames[k + 1]
        theta = math.atan2(A[1, 0], A[0, 0])
        rest = _rot("z", np.array([theta]))[0].T @ A
        rows.append(
            DhRow(poe.joint_names[k], float(rest[0, 3]), math.atan2(rest[2, 1], rest[1, 1]), float(A[2, 3]), theta)
        )
    scale = max(1.0, float(np.abs(poe.joint_frames[:, :3, 3]).max()), float(np.linalg.norm(poe.tool.translation)))
    far = [k + 1 for k, r in enumerate(rows) if max(abs(r.d), abs(r.a)) > _FAR * scale]
    pairs = [
        f"{k + 1} and {k + 2} ({math.degrees(_angle(dirs[k], dirs[k + 1])):.3g} deg)"
        for k in range(n - 1)
        if _angle(dirs[k], dirs[k + 1]) < HAYATI_ANGLE_RAD
        and np.linalg.norm(np.cross(dirs[k], dirs[k + 1])) >= _PARALLEL
    ]
    warnings = []
    if far:
        largest = max(max(abs(rows[k - 1].d), abs(rows[k - 1].a)) for k in far)
        warnings.append(
            f"rows {', '.join(map(str, far))} have lengths up to {largest:.4g} m: axes {', '.join(pairs) or '?'} are "
            "nearly parallel, so their common normal lies far away; the table is exact, but a controller that rounds "
            "its numbers loses accuracy there: use --format mdh (Hayati's beta)"
        )
    return frames, rows, warnings


def _modified(points: Array, dirs: Array, poe: PoeModel) -> tuple[list[Array], list[DhRow], list[str]]:
    """Frames 0..n of the modified table (frame 0 = frame 1 at q = 0), its rows (with beta), no warnings."""
    n = len(dirs)
    landing = points[0] + dirs[0] * (dirs[0] @ (-points[0]))
    x_in = _fallback_x(dirs[0])
    frames: list[Array] = []
    rows: list[DhRow] = []
    fixed = (0.0, 0.0, 0.0)  # alpha, a, beta of the transform into frame i
    for i in range(n):
        u = dirs[i]
        beta_case = i < n - 1 and _angle(u, dirs[i + 1]) < HAYATI_ANGLE_RAD
        if i == n - 1:
            origin, x, next_landing = landing, x_in, None
        elif beta_case:  # Hayati: where axis i+2 crosses the plane normal to axis i+1 through the landing point
            origin = landing
            t = float((origin - points[i + 1]) @ u) / float(dirs[i + 1] @ u)
            next_landing = points[i + 1] + t * dirs[i + 1]
            across = next_landing - origin
            x = across / np.linalg.norm(across) if np.linalg.norm(across) > _COINCIDENT else x_in
        else:
            feet = _common_normal(points[i], u, points[i + 1], dirs[i + 1])
            assert feet is not None  # not nearly parallel
            origin, next_landing = feet
            gap = next_landing - origin
            x = gap / np.linalg.norm(gap) if np.linalg.norm(gap) > _COINCIDENT else np.cross(u, dirs[i + 1])
        x = _perpendicular(x, u)
        F = _frame(origin, x, u)
        theta = math.atan2(float(np.cross(x_in, x) @ u), float(x_in @ x))
        rows.append(DhRow(poe.joint_names[i], fixed[1], fixed[0], float((origin - landing) @ u), theta, fixed[2]))
        if i == 0:
            frames.append(F)  # frame 0 is frame 1 at q = 0: the first row is zeros
            rows[0] = DhRow(poe.joint_names[0], 0.0, 0.0, 0.0, 0.0, 0.0)
        frames.append(F)
        if next_landing is None:
            break
        z_next = F[:3, :3].T @ dirs[i + 1]
        beta = math.asin(max(-1.0, min(1.0, float(z_next[0])))) if beta_case else 0.0
        alpha = math.atan2(-float(z_next[1]), float(z_next[2]))
        a = float((next_landing - origin) @ x)
        fixed = (alpha, a, beta)
        turn = _rot("x", np.array([alpha]))[0] @ _move(0, np.array([a]))[0] @ _rot("y", np.array([beta]))[0]
        x_in, landing = (F @ turn)[:3, 0], next_landing
    return frames, rows, []


def _angle(u: Array, v: Array) -> float:
    """Angle between two axis lines [rad], 0 to pi/2 (direction ignored)."""
    return math.atan2(float(np.linalg.norm(np.cross(u, v))), abs(float(u @ v)))


def _rot(axis: str, angle: Any) -> Array:
    """``(N, 4, 4)`` rotations about a coordinate axis."""
    angle = np.atleast_1d(np.asarray(angle, dtype=float))
    vec = np.zeros((angle.size, 3))
    vec[:, "xyz".index(axis)] = angle
    T = np.tile(np.eye(4), (angle.size, 1, 1))
    T[:, :3, :3] = lie.exp3(vec)
    return T


def _move(index: int, length: Any) -> Array:
    """``(N, 4, 4)`` translations along coordinate axis ``index``."""
    length = np.atleast_1d(np.asarray(length, dtype=float))
    T = np.tile(np.eye(4), (length.size, 1, 1))
    T[:, index, 3] = length
    return T
