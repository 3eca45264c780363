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
solution outside them, or a target the arm cannot reach, is reported per target.

A calibrated model with a joint compliance (:mod:`pincal.compliance`) is solved the same way:
its :meth:`~pincal.poe.PoeModel.forward` places the arm at the deflected angles, so the commands
found include the deflection at their targets; :math:`J` leaves out the deflection's own
derivative (about 1e-3 of :math:`J` for a 0.5 mm sag), which slows the convergence a little
but does not move the solution.

The CSV written by :meth:`Compensation.write_csv` is described in the README ("The calibrated
robot out"). The targets CSV and its reader ``read_targets`` (with ``Targets``) moved to
:mod:`pincal.measurement_files`, beside the measurement files whose rules it follows; they stay
importable from here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from . import lie
from .error_model import chain_products
from .exceptions import InputError, ShapeError
from .export import models_of
from .files import require_folder, write_files_atomically
from .lie import Array
from .measurement_files import ANGLE_UNITS, JOINT_LIMIT_TOL, LENGTH_UNITS, Targets, read_targets
from .poe import PRISMATIC, PoeModel

__all__ = [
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


@dataclass(frozen=True)
class CompensationSettings:
    r"""Settings of the damped least-squares solves.

    Attributes:
        position_tol_m: a target is reached when the tool position is this close [m].
        angle_tol_rad: ... and the tool orientation this close [rad].
        max_iterations: iterations per solve (each a batch over the targets still open).
        damping: initial :math:`\mu = \lambda^2` relative to the largest diagonal entry of
            :math:`J J^T`; it adapts per target (:func:`solve_ik`).
        n_seeds: starting configurations of the nominal inverse kinematics when neither
            joint targets nor ``initial`` are given: the middle of the joint ranges, then
            random configurations inside the limits.
        seed: seed of those random configurations.
    """

    position_tol_m: float = 1e-10
    angle_tol_rad: float = 1e-10
    max_iterations: int = 100
    damping: float = 1e-6
    n_seeds: int = 16
    seed: int = 0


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

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def within_limits(self) -> np.ndarray:
        """``(N,)`` every joint command lies inside its limits."""
        return ~np.any(self.limit_excess > 0, axis=1)

    @property
    def ok(self) -> np.ndarray:
        """``(N,)`` converged and within the joint limits: the command can be sent."""
        return self.converged & self.within_limits

    @property
    def corrections(self) -> Array:
        """``(N, n)`` joint corrections, ``joints - program`` [rad or m]."""
        return self.joints - self.program

    def summary(self) -> str:
        """A few labelled lines: how many targets were reached and the errors before and after."""
        N = len(self)
        dp, dphi = self.predicted_position_error_m * 1e3, np.degrees(self.predicted_angle_error_rad)
        lines = [
            f"{N} targets: {int(self.converged.sum())} reached by the calibrated model, "
            f"{int((~self.within_limits).sum())} outside the joint limits, {int((~self.ok).sum())} not usable",
            f"uncompensated program, calibrated model's predicted error: mean {dp.mean():.4f} mm "
            f"(max {dp.max():.4f}), mean {dphi.mean():.5f} deg (max {dphi.max():.5f})",
            f"compensated: max residual {self.position_error_m.max() * 1e6:.3g} um, "
            f"{self.angle_error_rad.max() * 1e6:.3g} urad",
        ]
        revolute = [k for k, kind in enumerate(self.joint_kinds) if kind != PRISMATIC]
        if revolute:
            largest = np.degrees(np.abs(self.corrections[:, revolute]).max())
            lines[-1] += f"; largest revolute correction {largest:.4f} deg"
        return "\n".join(lines)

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
        path = Path(path)
        if path.exists() and not overwrite:
            raise InputError(f"{path} exists; remove it or allow overwriting (--force)")
        require_folder(path)
        units = [length_unit if kind == PRISMATIC else joint_unit for kind in self.joint_kinds]
        scales = np.array([LENGTH_UNITS[u] if u in LENGTH_UNITS else ANGLE_UNITS[u] for u in units])
        labels = [f"q{i + 1}" for i in range(len(units))]
        header = [f"{label}[{unit}]" for label, unit in zip(labels, units, strict=True)]
        header += ["converged", "outside_limits", "residual_position[mm]", "residual_angle[deg]"]
        header += ["uncompensated_position_error[mm]", "uncompensated_angle_error[deg]"]
        lines = [f"# {line}".rstrip() for line in (comment or "").splitlines()]
        lines.append(",".join(header))
        for k in range(len(self)):
            cells = [repr(float(x)) for x in self.joints[k] / scales]
            cells.append(str(int(self.converged[k])))
            cells.append(" ".join(label for label, e in zip(labels, self.limit_excess[k], strict=True) if e > 0))
            cells += [repr(float(self.position_error_m[k] * 1e3)), repr(float(np.degrees(self.angle_error_rad[k])))]
            cells.append(repr(float(self.predicted_position_error_m[k] * 1e3)))
            cells.append(repr(float(np.degrees(self.predicted_angle_error_rad[k]))))
            lines.append(",".join(cells))
        write_files_atomically({path: ("\n".join(lines) + "\n").encode("utf-8")})
        return path


# ---------------------------------------------------------------------- the solver
def pose_errors_to(poe: PoeModel, targets: Array, Q: Array) -> tuple[Array, Array, Array]:
    r"""Tool poses ``T`` and the errors to the targets.

    :math:`e_p = p^* - p` [m] and :math:`e_\phi = \log(R^* R^T)^\vee` [rad], base frame, ``(N, 3)`` each.
    """
    T = poe.forward(Q)
    dp = targets[:, :3, 3] - T[:, :3, 3]
    dphi = lie.log3(targets[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2))
    return T, dp, dphi


def tool_jacobian(poe: PoeModel, Q: ArrayLike) -> Array:
    r"""``(N, 6, n)`` Jacobian of the tool point and orientation, :math:`(\dot p, \omega) = J\dot\theta`.

    Column i: the spatial twist :math:`(v_i, \omega_i) = \mathrm{Ad}(\prod_{k<i} e^{\hat\xi_k\theta_k})\xi_i`
    gives :math:`\dot p = v_i + \omega_i \times p` and :math:`\omega_i` (base frame).
    """
    Q = np.asarray(Q, dtype=float)
    prefix = chain_products(poe.twists, Q)
    columns = np.einsum("nkab,kb->nka", lie.adjoint(prefix[:, :-1]), poe.twists)  # (N, n, 6)
    p = (prefix[:, -1] @ poe.tool_matrix)[:, None, :3, 3]
    J = np.empty((len(Q), 6, poe.n_joints))
    J[:, :3] = np.swapaxes(columns[..., :3] + np.cross(columns[..., 3:], p), 1, 2)
    J[:, 3:] = np.swapaxes(columns[..., 3:], 1, 2)
    return J


@dataclass(frozen=True)
class _Solution:
    joints: Array
    position_error_m: Array
    angle_error_rad: Array
    converged: np.ndarray
    iterations: np.ndarray


def solve_ik(poe: PoeModel, targets: Array, initial: Array, settings: CompensationSettings) -> _Solution:
    r"""Levenberg-Marquardt inverse kinematics of ``poe`` for every target at once, from ``initial`` (N, n).

    Per target, the damping :math:`\mu = \lambda^2` starts at ``settings.damping`` times the
    largest diagonal entry of :math:`J J^T` and follows Nielsen's rule: a step that lowers the
    cost by a share :math:`\rho` of the predicted :math:`|e|^2 - |e - J\Delta\theta|^2` is kept
    and :math:`\mu` scaled by :math:`\max(1/3, 1 - (2\rho - 1)^3)`; a step that does not is
    undone and :math:`\mu` doubled, then quadrupled, ... A target stops when it is reached,
    after ``max_iterations`` or when :math:`\mu` has grown :math:`2^{40}`-fold in a row (no
    step lowers the cost: a target outside the workspace, e.g. beyond a stretched elbow).
    """
    Q = np.array(initial, dtype=float)
    N, n = Q.shape
    _, dp, dphi = pose_errors_to(poe, targets, Q)
    cost = np.sum(dp**2, axis=1) + np.sum(dphi**2, axis=1)
    mu = np.full(N, np.nan)
    nu = np.full(N, 2.0)
    iterations = np.zeros(N, dtype=int)

    def reached(dp: Array, dphi: Array) -> np.ndarray:
        return (np.linalg.norm(dp, axis=1) <= settings.position_tol_m) & (
            np.linalg.norm(dphi, axis=1) <= settings.angle_tol_rad
        )

    done = reached(dp, dphi)
    for _ in range(settings.max_iterations):
        open_ = np.flatnonzero(~done & (nu < 2.0**40))
        if open_.size == 0:
            break
        J = tool_jacobian(poe, Q[open_])
        Jt = np.swapaxes(J, 1, 2)
        JJt = J @ Jt
        first = np.isnan(mu[open_])
        mu[open_[first]] = settings.damping * np.diagonal(JJt[first], axis1=1, axis2=2).max(axis=1)
        e = np.concatenate([dp[open_], dphi[open_]], axis=1)[..., None]
        m = mu[open_, None, None]
        if n >= 6:
            step = Jt @ np.linalg.solve(JJt + m * np.eye(6), e)
        else:
            step = np.linalg.solve(Jt @ J + m * np.eye(n), Jt @ e)
        predicted = cost[open_] - np.sum((e - J @ step)[..., 0] ** 2, axis=1)
        Q_try = Q[open_] + step[..., 0]
        _, dp_try, dphi_try = pose_errors_to(poe, targets[open_], Q_try)
        cost_try = np.sum(dp_try**2, axis=1) + np.sum(dphi_try**2, axis=1)
        rho = (cost[open_] - cost_try) / np.where(predicted > 0, predicted, np.inf)
        better = (cost_try < cost[open_]) & (rho > 0)
        keep, reject = open_[better], open_[~better]
        Q[keep], dp[keep], dphi[keep], cost[keep] = Q_try[better], dp_try[better], dphi_try[better], cost_try[better]
        mu[keep] *= np.maximum(1 / 3, 1 - (2 * rho[better] - 1) ** 3)
        nu[keep] = 2.0
        mu[reject] *= nu[reject]
        nu[reject] *= 2
        iterations[open_] += 1
        done[keep] = reached(dp[keep], dphi[keep])
    return _Solution(Q, np.linalg.norm(dp, axis=1), np.linalg.norm(dphi, axis=1), done, iterations)


def _bounded(poe: PoeModel) -> np.ndarray:
    """Which chain joints have limits: all but continuous ones."""
    return np.array([poe.model.joints[j].nq == 1 for j in poe.joint_ids])


def _limit_excess(poe: PoeModel, Q: Array) -> Array:
    excess = np.maximum(poe.lower - Q, 0.0) + np.maximum(Q - poe.upper, 0.0)
    return np.where(_bounded(poe) & (excess > JOINT_LIMIT_TOL), excess, 0.0)


def _nominal_ik(
    nominal: PoeModel, targets: Array, initial: ArrayLike | None, settings: CompensationSettings
) -> tuple[Array, np.ndarray]:
    """Nominal joints for each target: from ``initial`` or multi-start; revolute joints wrapped nearest the seed."""
    N, n = len(targets), nominal.n_joints
    revolute = np.array([kind != PRISMATIC for kind in nominal.joint_kinds])
    if initial is not None:
        seeds = np.broadcast_to(np.asarray(initial, dtype=float), (N, n))[:, None, :]
    else:
        lo = np.where(np.isfinite(nominal.lower), nominal.lower, -np.pi)
        hi = np.where(np.isfinite(nominal.upper), nominal.upper, np.pi)
        rng = np.random.default_rng(settings.seed)
        draws = rng.uniform(lo, hi, size=(max(settings.n_seeds, 1) - 1, n))
        seeds = np.broadcast_to(np.vstack([(lo + hi) / 2, draws]), (N, len(draws) + 1, n))
    S = seeds.shape[1]
    sol = solve_ik(nominal, np.repeat(targets, S, axis=0), seeds.reshape(N * S, n), settings)
    flat_seeds = seeds.reshape(N * S, n)
    Q = np.where(revolute, sol.joints - 2 * np.pi * np.round((sol.joints - flat_seeds) / (2 * np.pi)), sol.joints)
    inside = ~np.any(_limit_excess(nominal, Q) > 0, axis=1)
    # Per target: the first start that converged inside the limits, else the first that
    # converged, else the one that came closest.
    rank = np.where(sol.converged & inside, 0, np.where(sol.converged, 1, 2))
    order = np.where(sol.converged, np.tile(np.arange(S), N), sol.position_error_m + sol.angle_error_rad)
    pick = np.lexsort((order, rank, np.repeat(np.arange(N), S))).reshape(N, S)[:, 0]
    return Q[pick], sol.converged[pick]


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
            ``(n,)`` for all targets or ``(N, n)``, e.g. the program's own joints (they pick
            the arm's branch: elbow up or down). Without it: several starts, the middle of
            the joint ranges first, then random ones (:class:`CompensationSettings`); the
            first start that converges inside the limits wins. Not allowed with joint targets.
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
        program, program_converged = _nominal_ik(nominal, poses, initial, s)
    sol = solve_ik(calibrated, poses, program, s)
    _, dp0, dphi0 = pose_errors_to(calibrated, poses, program)
    return Compensation(
        joints=sol.joints,
        program=program,
        targets=poses,
        converged=sol.converged,
        position_error_m=sol.position_error_m,
        angle_error_rad=sol.angle_error_rad,
        limit_excess=_limit_excess(calibrated, sol.joints),
        predicted_position_error_m=np.linalg.norm(dp0, axis=1),
        predicted_angle_error_rad=np.linalg.norm(dphi0, axis=1),
        program_converged=program_converged,
        iterations=sol.iterations,
        joint_names=calibrated.joint_names,
        joint_kinds=calibrated.joint_kinds,
    )


def _is_pose_list(targets: Any) -> bool:
    return isinstance(targets, Sequence) and len(targets) > 0 and all(isinstance(t, pin.SE3) for t in targets)
