r"""Compensated joint targets: joint commands for which the calibrated model reaches given tool poses.

A robot program holds tool poses, or joint values computed on the nominal model. Sent as they
are, the real robot (the calibrated model's best estimate of it) misses each pose by the
nominal model's error. :func:`compensate` solves, for every target :math:`T^*`, the inverse
kinematics of the *calibrated* model by damped least squares (Levenberg-Marquardt), all
targets at once:

.. math:: \Delta\theta = J^T (J J^T + \lambda^2 I)^{-1} e, \qquad
          e = \big(p^* - p(\theta),\ \log(R^* R(\theta)^T)^\vee\big),

with the tool-point Jacobian :math:`J = [I, -\hat p;\ 0, I]\, J_s` built from the spatial
Jacobian of the POE chain, column :math:`i` of :math:`J_s` being
:math:`\mathrm{Ad}(\prod_{k<i} e^{\hat\xi_k\theta_k})\,\xi_i` (the calibrated twists carry their
gains and pitches). For fewer than 6 joints the equivalent
:math:`(J^T J + \lambda^2 I)^{-1} J^T e` is used. A step is kept when it lowers
:math:`|e_p|^2 + |e_\phi|^2` (m and rad, one metre weighing as one radian); :math:`\lambda`
adapts per target (Nielsen's rule, :func:`solve_ik`). Joint limits are not enforced: a
solution outside them, or a target the arm cannot reach, is reported per target. Nor is the
size of the correction: one above :attr:`CompensationSettings.max_joint_change_rad` (5 deg by
default; kinematic errors of a tenth of a millimetre need hundredths of a degree) means the
target lies near a singularity, where a small pose change needs a large joint motion, and the
target is reported as such (:attr:`Compensation.status`), not ``ok``.

A calibrated model with a joint compliance (:mod:`pincal.kinematics.compliance`) is solved the same way:
its :meth:`~pincal.kinematics.poe.PoeModel.forward` places the arm at the deflected angles, so the commands
found include the deflection at their targets; :math:`J` leaves out the deflection's own
derivative (about 1e-3 of :math:`J` for a 0.5 mm sag), which slows the convergence a little
but does not move the solution.

The CSV written by :meth:`Compensation.write_csv` is described in docs/reference/csv-formats.md
("Compensation output"). The targets CSV and its reader ``read_targets`` (with ``Targets``) moved to
:mod:`pincal.measurements.configurations` (one configurations format for every command); they stay
importable from here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pincal.exceptions import InputError, ShapeError
from pincal.files import check_output_file, write_files_atomically
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PRISMATIC
from pincal.measurements.configurations import Targets, read_targets
from pincal.measurements.measurement_files import ANGLE_UNITS, LENGTH_UNITS
from pincal.output.inverse_kinematics import (
    CompensationSettings,
    joint_limit_excess,
    nominal_ik,
    pose_errors_to,
    solve_ik,
    solve_ik_from_starts,
    tool_jacobian,
)
from pincal.output.models import models_of
from pincal.threads import numeric_threads

__all__ = [
    "STATUSES",
    "Compensation",
    "CompensationSettings",
    "Targets",
    "as_poses",
    "compensate",
    "pose_errors_to",
    "read_targets",
    "solve_ik",
    "tool_jacobian",
]


#: A target's status, from worst to best (:attr:`Compensation.status`): the calibrated model does
#: not reach it; reaches it outside the joint limits; reaches it with a joint change above
#: :attr:`CompensationSettings.max_joint_change_rad` (near a singularity); or ``ok``.
STATUSES = ("not reached", "outside the joint limits", "near a singularity", "ok")


@dataclass(frozen=True, eq=False)
class Compensation:
    """Compensated joint commands and, per target, how well they do.

    Attributes:
        joints: ``(N, n)`` joint commands for which the calibrated model reaches the targets [rad or m].
        program: ``(N, n)`` the uncompensated joints: those given, or the nominal inverse kinematics.
        targets: ``(N, 4, 4)`` target tool poses in the base frame.
        converged: ``(N,)`` the calibrated model reaches the target within the tolerances.
        position_error_m: ``(N,)`` remaining tool position error of ``joints`` [m].
        angle_error_rad: ``(N,)`` remaining tool orientation error of ``joints`` [rad].
        limit_excess: ``(N, n)`` how far each joint command lies outside its limits [rad or m]
            (0 inside; continuous joints are never outside).
        predicted_position_error_m: ``(N,)`` the calibrated model's position error at the
            uncompensated joints: what the program misses by without compensation [m].
        predicted_angle_error_rad: ``(N,)`` the same for the orientation [rad].
        program_converged: ``(N,)`` the nominal inverse kinematics reached the target (all True
            when joint targets were given).
        iterations: ``(N,)`` iterations of the calibrated solve.
        joint_names: the chain's joint names.
        joint_kinds: ``"revolute"``/``"prismatic"`` per joint.
        max_joint_change: ``(n,)`` the largest correction per joint that counts as ``ok`` [rad or m].
    """

    joints: Array
    program: Array
    targets: Array
    converged: np.ndarray
    position_error_m: Array
    angle_error_rad: Array
    limit_excess: Array
    predicted_position_error_m: Array
    predicted_angle_error_rad: Array
    program_converged: np.ndarray
    iterations: np.ndarray
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    max_joint_change: Array = field(default_factory=lambda: np.full(0, np.inf))

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def within_limits(self) -> np.ndarray:
        """``(N,)`` every joint command lies inside its limits."""
        return ~np.any(self.limit_excess > 0, axis=1)

    @property
    def small_change(self) -> np.ndarray:
        """``(N,)`` every joint correction within ``max_joint_change`` (else: near a singularity)."""
        if self.max_joint_change.size == 0:
            return np.ones(len(self), dtype=bool)
        return np.all(np.abs(self.corrections) <= self.max_joint_change, axis=1)

    @property
    def ok(self) -> np.ndarray:
        """``(N,)`` converged, within the joint limits and a small correction: the command can be sent."""
        return self.converged & self.within_limits & self.small_change

    @property
    def status(self) -> list[str]:
        """Per target, one of :data:`STATUSES`: the first of these that applies, else ``"ok"``."""
        out = []
        for reached, inside, small in zip(self.converged, self.within_limits, self.small_change, strict=True):
            out.append(STATUSES[0 if not reached else 1 if not inside else 2 if not small else 3])
        return out

    @property
    def corrections(self) -> Array:
        """``(N, n)`` joint corrections, ``joints - program`` [rad or m]."""
        return self.joints - self.program

    def summary(self) -> str:
        """A few labelled lines: how many targets are usable, why the others are not, the errors before and after.

        The counts add up to the number of targets (each target has one :attr:`status`);
        positions are in mm and angles in deg throughout.
        """
        N = len(self)
        status = self.status
        limit = self._change_limit_text()
        counts = []
        for name in reversed(STATUSES):
            if name == "ok" or name in status:
                why = f" (a joint change above {limit})" if name == STATUSES[2] and limit else ""
                counts.append(f"{status.count(name)} {name}{why}")
        dp, dphi = self.predicted_position_error_m * 1e3, np.degrees(self.predicted_angle_error_rad)
        ok = self.ok
        lines = [
            f"{_plural(N, 'target')}: " + ", ".join(counts),
            f"uncompensated program, calibrated model's predicted error: mean {dp.mean():.4f} mm "
            f"(max {dp.max():.4f} mm), mean {dphi.mean():.5f} deg (max {dphi.max():.5f} deg)",
        ]
        if ok.any():
            line = (
                f"compensated, ok targets: max residual {self.position_error_m[ok].max() * 1e3:.3g} mm, "
                f"{np.degrees(self.angle_error_rad[ok].max()):.3g} deg"
            )
            revolute = [k for k, kind in enumerate(self.joint_kinds) if kind != PRISMATIC]
            if revolute:
                largest = np.degrees(np.abs(self.corrections[ok][:, revolute]).max())
                line += f"; largest revolute correction {largest:.4f} deg"
            lines.append(line)
        return "\n".join(lines)

    def _change_limit_text(self) -> str:
        """``5 deg`` (and ``5 mm`` for prismatic joints): the joint change that counts as near a singularity."""
        if self.max_joint_change.size == 0:
            return ""
        prismatic = np.array([kind == PRISMATIC for kind in self.joint_kinds])
        parts = []
        if (~prismatic).any():
            parts.append(f"{np.degrees(self.max_joint_change[~prismatic].max()):g} deg")
        if prismatic.any():
            parts.append(f"{self.max_joint_change[prismatic].max() * 1e3:g} mm")
        return " or ".join(parts)

    def write_csv(
        self,
        path: str | os.PathLike[str],
        *,
        joint_unit: str = "deg",
        length_unit: str = "mm",
        comment: str | None = None,
        overwrite: bool = False,
    ) -> Path:
        """Write the joint commands as CSV, one row per target, written whole or not at all.

        Columns: ``q1..qn`` with their unit (``q1[deg]``; prismatic joints in ``length_unit``),
        ``converged`` (1/0), ``outside_limits`` (the joint labels outside their limits, space
        separated, empty when none), ``residual_position[mm]``, ``residual_angle[deg]``,
        ``uncompensated_position_error[mm]`` and ``uncompensated_angle_error[deg]`` (the
        calibrated model's error at the program's joints). Numbers use ``repr``.

        Args:
            path: the CSV file.
            joint_unit: ``"deg"`` or ``"rad"`` for revolute joints.
            length_unit: ``"mm"``, ``"m"`` or ``"um"`` for prismatic joints.
            comment: lines written first as ``#`` comments.
            overwrite: replace an existing file.

        Raises:
            InputError: an unknown unit, an existing file without ``overwrite``, or a file that
                cannot be written.
        """
        if joint_unit not in ANGLE_UNITS or length_unit not in LENGTH_UNITS:
            raise InputError(f"units {joint_unit!r}, {length_unit!r}: expected one of rad, deg and one of m, mm, um")
        path = check_output_file(path, overwrite, option="output")
        units = [length_unit if kind == PRISMATIC else joint_unit for kind in self.joint_kinds]
        scales = np.array([LENGTH_UNITS[u] if u in LENGTH_UNITS else ANGLE_UNITS[u] for u in units])
        labels = [f"q{i + 1}" for i in range(len(units))]
        header = [f"{label}[{unit}]" for label, unit in zip(labels, units, strict=True)]
        header += ["converged", "outside_limits", "residual_position[mm]", "residual_angle[deg]"]
        header += ["uncompensated_position_error[mm]", "uncompensated_angle_error[deg]", "status"]
        lines = [f"# {line}".rstrip() for line in (comment or "").splitlines()]
        lines.append(",".join(header))
        status = self.status
        for k in range(len(self)):
            cells = [repr(float(x)) for x in self.joints[k] / scales]
            cells.append(str(int(self.converged[k])))
            cells.append(" ".join(label for label, e in zip(labels, self.limit_excess[k], strict=True) if e > 0))
            cells += [repr(float(self.position_error_m[k] * 1e3)), repr(float(np.degrees(self.angle_error_rad[k])))]
            cells.append(repr(float(self.predicted_position_error_m[k] * 1e3)))
            cells.append(repr(float(np.degrees(self.predicted_angle_error_rad[k]))))
            cells.append(status[k])
            lines.append(",".join(cells))
        write_files_atomically({path: ("\n".join(lines) + "\n").encode("utf-8")})
        return path


def as_poses(targets: ArrayLike | Sequence[pin.SE3] | pin.SE3) -> Array:
    """``(N, 4, 4)`` poses from a ``pin.SE3``, a list of them or an array, checked to be rigid transforms."""
    if isinstance(targets, pin.SE3):
        T = np.array([targets.homogeneous])
    elif _is_pose_list(targets):
        T = np.array([t.homogeneous for t in targets])  # type: ignore[union-attr]
    else:
        T = np.asarray(targets, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ShapeError("target poses", "(N, 4, 4)", T.shape)
    bad = ~np.all(np.isfinite(T), axis=(1, 2))
    R = T[:, :3, :3]
    bad |= np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2)) > 1e-6
    bad |= np.linalg.det(R) < 0
    bad |= np.abs(T[:, 3] - [0, 0, 0, 1]).max(axis=1) > 0
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"target {k} is not a rigid transform (finite, rotation orthonormal within 1e-6, last row 0 0 0 1)"
        )
    return T


@numeric_threads
def compensate(
    result: Any,
    targets: ArrayLike | Sequence[pin.SE3] | pin.SE3,
    *,
    initial: ArrayLike | None = None,
    settings: CompensationSettings | None = None,
) -> Compensation:
    r"""Joint commands for which the calibrated model reaches each target.

    Args:
        result: an ``IdentificationResult``, a ``LoadedCalibration`` or a calibrated ``PoeModel``
            (whose nominal is its source model's chain).
        targets: tool poses in the base frame, ``(N, 4, 4)`` or ``pin.SE3`` objects; or ``(N, n)``
            joint values of a program computed on the nominal model, whose nominal tool poses
            become the targets and which are the uncompensated joints.
        initial: for pose targets, the starting joints of the nominal inverse kinematics,
            ``(n,)`` for all targets or ``(N, n)``, e.g. the joints the robot stood at when it
            reached the pose, or the program's own joints (they pick the arm's branch: elbow
            up or down). Where a target's start does not converge inside the limits, and for
            every target without ``initial``, the default starts are tried: the middle of the
            joint ranges first, then random ones (:class:`CompensationSettings`); the first
            start that converges inside the limits wins. The calibrated model's solve starts
            from that nominal solution and, where it does not converge inside the limits,
            from ``initial`` too (a pose the robot reached at ``initial``: the nominal model's
            solve may stray where the calibrated one does not). Not allowed with joint targets.
        settings: tolerances and solver settings.

    Returns:
        The commands and, per target, convergence, residual errors, limit violations and the
        predicted error of the uncompensated joints (:class:`Compensation`). Targets outside
        the workspace or the limits are reported there, never clipped.

    Raises:
        ShapeError: targets or initial joints of the wrong shape.
        InputError: poses that are not rigid transforms, non-finite joints.
    """
    calibrated, nominal, _ = models_of(result)
    s = settings or CompensationSettings()
    n = nominal.n_joints
    arr = None if isinstance(targets, pin.SE3) or _is_pose_list(targets) else np.asarray(targets, dtype=float)
    if arr is not None and arr.ndim == 2:
        if arr.shape[1] != n:
            raise ShapeError("joint targets", f"(N, {n})", arr.shape)
        if initial is not None:
            raise InputError("initial joints are for pose targets; joint targets are their own start")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"joint target {int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])} is not finite")
        program, poses = arr.copy(), nominal.forward(arr)
        program_converged = np.ones(len(arr), dtype=bool)
    else:
        poses = as_poses(targets if arr is None else arr)
        if initial is not None:
            initial = np.asarray(initial, dtype=float)
            if initial.shape not in ((n,), (len(poses), n)):
                raise ShapeError("initial joints", f"({n},) or ({len(poses)}, {n})", initial.shape)
            if not np.all(np.isfinite(initial)):
                raise InputError("initial joints must be finite")
        program, program_converged = nominal_ik(nominal, poses, initial, s)
    if initial is None:
        sol = solve_ik(calibrated, poses, program, s)
    else:  # from the program, else from the given start (where the nominal model's solve went astray)
        starts = np.stack([program, np.broadcast_to(initial, program.shape)], axis=1)
        sol, _ = solve_ik_from_starts(calibrated, poses, starts, s)
    _, dp0, dphi0 = pose_errors_to(calibrated, poses, program)
    return Compensation(
        joints=sol.joints,
        program=program,
        targets=poses,
        converged=sol.converged,
        position_error_m=sol.position_error_m,
        angle_error_rad=sol.angle_error_rad,
        limit_excess=joint_limit_excess(calibrated, sol.joints),
        predicted_position_error_m=np.linalg.norm(dp0, axis=1),
        predicted_angle_error_rad=np.linalg.norm(dphi0, axis=1),
        program_converged=program_converged,
        iterations=sol.iterations,
        joint_names=calibrated.joint_names,
        joint_kinds=calibrated.joint_kinds,
        max_joint_change=np.array(
            [s.max_joint_change_m if kind == PRISMATIC else s.max_joint_change_rad for kind in calibrated.joint_kinds]
        ),
    )


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _is_pose_list(targets: Any) -> bool:
    return isinstance(targets, Sequence) and len(targets) > 0 and all(isinstance(t, pin.SE3) for t in targets)
