"""Damped least-squares inverse kinematics of a POE model: what :func:`pincal.compensate` solves per target.

:func:`solve_ik` moves the joints until the model's tool reaches each target pose (position and
orientation), within the joint limits where it can; :func:`tool_jacobian` is the tool's spatial
Jacobian and :func:`pose_errors_to` the remaining error per target; :class:`CompensationSettings`
are their settings (re-exported by :mod:`pincal.output.compensation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pincal.kinematics import lie
from pincal.kinematics.error_model import chain_products
from pincal.kinematics.lie import Array
from pincal.kinematics.poe import PRISMATIC, PoeModel
from pincal.measurements.measurement_files import JOINT_LIMIT_TOL


@dataclass(frozen=True)
class CompensationSettings:
    r"""Settings of the damped least-squares solves.

    Attributes:
        position_tol_m: a target is reached when the tool position is this close [m].
        angle_tol_rad: ... and the tool orientation this close [rad].
        max_iterations: iterations per solve (each a batch over the targets still open).
        damping: initial :math:`\mu = \lambda^2` relative to the largest diagonal entry of
            :math:`J J^T`; it adapts per target (:func:`solve_ik`).
        n_seeds: starting configurations of the nominal inverse kinematics of pose targets
            without ``initial`` (or where ``initial`` fails): the middle of the joint ranges,
            then random configurations inside the limits.
        seed: seed of those random configurations.
        max_joint_change_rad: a compensated revolute joint may differ from the program by
            this much [rad] (default 5 deg); beyond it the target is not ``ok`` ("near a
            singularity": calibration errors of a tenth of a millimetre need corrections of
            hundredths of a degree, except where the arm is close to losing a degree of freedom).
        max_joint_change_m: the same for prismatic joints [m] (default 5 mm).
    """

    position_tol_m: float = 1e-10
    angle_tol_rad: float = 1e-10
    max_iterations: int = 100
    damping: float = 1e-6
    n_seeds: int = 16
    seed: int = 0
    max_joint_change_rad: float = float(np.radians(5.0))
    max_joint_change_m: float = 5e-3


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


def joint_limit_excess(poe: PoeModel, Q: Array) -> Array:
    """How far each joint value of ``Q`` lies outside the chain's limits (0 inside, beyond the tolerance) [rad or m]."""
    excess = np.maximum(poe.lower - Q, 0.0) + np.maximum(Q - poe.upper, 0.0)
    return np.where(_bounded(poe) & (excess > JOINT_LIMIT_TOL), excess, 0.0)


def nominal_ik(
    nominal: PoeModel, targets: Array, initial: ArrayLike | None, settings: CompensationSettings
) -> tuple[Array, np.ndarray]:
    """Nominal joints for each target, and whether the solve converged.

    From ``initial`` (``(n,)`` or ``(N, n)``) when given; for the targets where it does not
    converge inside the limits, and for all without ``initial``, from :func:`_default_starts`.
    Revolute joints are wrapped nearest the start they came from.
    """
    N, n = len(targets), nominal.n_joints
    defaults = _default_starts(nominal, settings)
    if initial is None:
        sol, _ = solve_ik_from_starts(nominal, targets, np.broadcast_to(defaults, (N, *defaults.shape)), settings, True)
        return sol.joints, sol.converged
    given = np.broadcast_to(np.asarray(initial, dtype=float), (N, n))[:, None, :]
    sol, rank = solve_ik_from_starts(nominal, targets, given, settings, wrap=True)
    Q, converged = sol.joints.copy(), sol.converged.copy()
    retry = np.flatnonzero(rank > 0)
    if retry.size:
        starts = np.broadcast_to(defaults, (len(retry), *defaults.shape))
        again, rank_again = solve_ik_from_starts(nominal, targets[retry], starts, settings, wrap=True)
        better = rank_again < rank[retry]
        Q[retry[better]], converged[retry[better]] = again.joints[better], again.converged[better]
    return Q, converged


def _default_starts(nominal: PoeModel, settings: CompensationSettings) -> Array:
    """``(S, n)`` starts of the inverse kinematics: the middle of the joint ranges, then random ones inside them."""
    lo = np.where(np.isfinite(nominal.lower), nominal.lower, -np.pi)
    hi = np.where(np.isfinite(nominal.upper), nominal.upper, np.pi)
    rng = np.random.default_rng(settings.seed)
    draws = rng.uniform(lo, hi, size=(max(settings.n_seeds, 1) - 1, nominal.n_joints))
    return np.vstack([(lo + hi) / 2, draws])


def solve_ik_from_starts(
    poe: PoeModel, targets: Array, starts: Array, settings: CompensationSettings, wrap: bool = False
) -> tuple[_Solution, np.ndarray]:
    r""":func:`solve_ik` of each target from each of its ``(N, S, n)`` starts, one solution kept per target.

    Per target the first start whose solve converged inside the limits wins (rank 0), else the
    first that converged (rank 1), else the one that came closest (rank 2). ``wrap`` moves
    revolute joints by whole turns nearest their start (only for unit joint speeds, as in a
    nominal model: a calibrated joint with a gain repeats after :math:`2\pi/g`, not :math:`2\pi`).

    Returns:
        The kept solutions and their ranks ``(N,)``.
    """
    N, S, n = starts.shape
    flat = starts.reshape(N * S, n)
    sol = solve_ik(poe, np.repeat(targets, S, axis=0), flat, settings)
    Q = sol.joints
    if wrap:
        revolute = np.array([kind != PRISMATIC for kind in poe.joint_kinds])
        Q = np.where(revolute, Q - 2 * np.pi * np.round((Q - flat) / (2 * np.pi)), Q)
    inside = ~np.any(joint_limit_excess(poe, Q) > 0, axis=1)
    rank = np.where(sol.converged & inside, 0, np.where(sol.converged, 1, 2))
    order = np.where(sol.converged, np.tile(np.arange(S), N), sol.position_error_m + sol.angle_error_rad)
    pick = np.lexsort((order, rank, np.repeat(np.arange(N), S))).reshape(N, S)[:, 0]
    kept = _Solution(Q[pick], sol.position_error_m[pick], sol.angle_error_rad[pick], sol.converged[pick],
                     sol.iterations[pick])  # fmt: skip
    return kept, rank[pick]
